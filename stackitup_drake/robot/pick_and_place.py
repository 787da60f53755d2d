"""The closed-loop pick-and-place controller of the build station: a LeafSystem state machine over the plan.

It follows the planned motion phase by phase (transit, open, approach, close, lift, transport, descent,
[slide,] release, retreat; then home and settle), as the open-loop PlanFollower would, and looks at the
measured state (the station's body_poses, hand.state_measured) where a phase begins or ends:

- before each block's transit: where the block lies. Farther than REPLAN_POSITION or REPLAN_YAW_DEG from
  where the plan picks it up, its cycle is planned again from where it lies (the hand turns with it);
- before and after each transit and after each placement: whether a block already placed has been pushed
  off its goal (then it is placed again first, if nothing stands on it);
- at the end of the grasp: whether the fingers closed on the block (finger width, as the real hand's);
- at the end of the lift and the transport: whether the block still sits in the hand as it was grasped;
- at the end of the retreat: the block's pose against its goal (POSITION_TOL, ANGLE_TOL_DEG).

Where a check fails it plans again from the measured state (IK and trajectory optimisation from where the
arm is: Planner.replan_block) and retries, up to MAX_ATTEMPTS per block; then it reports the block as
failed, with the reason, and goes home. Its ``course`` output holds the re-plans and the failures; ``phase``
is the phase it is in (the BuildSupervisor and the idle-block holding read it).
"""

from __future__ import annotations

import copy
from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, EventStatus, LeafSystem

from stackitup_drake.robot.order import BuildabilityError
from stackitup_drake.robot.planner import BlockPlan, Plan, Planner
from stackitup_drake.robot.scenario import HandControllerConfig
from stackitup_drake.robot.station import Station
from stackitup_drake.robot.supervisor import ANGLE_TOL_DEG, GRASP_TOL, POSITION_TOL, goal_error
from stackitup_drake.robot.timeline import Phase, Timeline, timeline_of

CONTROL_PERIOD = 0.01  # s between looks at the measured state
REPLAN_POSITION = 0.001  # m: a block lying this far from where the plan picks it is picked where it lies
REPLAN_YAW_DEG = 1.0  # degrees, likewise for its turn about z
MAX_ATTEMPTS = 3  # cycles per block, the first included
TILT_LIMIT_DEG = 10.0  # a block tilted more than this cannot be picked top-down
SLIP = 0.01  # m the block may move in the hand between the grasp and the descent


@dataclass
class Course:
    """What the controller is doing: the motion it follows and the cycles still in it."""

    timeline: Timeline
    blocks: list[BlockPlan]  # the cycles in ``timeline``, in order; the first is the current or next block's
    index: int = 0  # the phase of ``timeline`` it is in
    entered: int = -1  # the last phase whose start has been checked
    placed: list[int] = field(default_factory=list)  # structure indices of the blocks standing at their goals
    attempts: dict[int, int] = field(default_factory=dict)  # per block id, the cycles started
    replans: list[dict] = field(default_factory=list)
    failures: list[dict] = field(default_factory=list)
    X_FB: RigidTransform | None = None  # the held block in the left finger's frame, at the grasp
    finished: bool = False

    @property
    def phase(self) -> Phase:
        return self.timeline.phases[self.index]

    def __deepcopy__(self, memo) -> Course:
        # Drake copies the state at every update (deepcopy of a Python value): the timeline and the block
        # plans are never changed in place, so they are shared; the bookkeeping is copied.
        return replace(self, blocks=list(self.blocks), placed=list(self.placed), attempts=dict(self.attempts),
                       replans=list(self.replans), failures=list(self.failures))


class PickAndPlace(LeafSystem):
    """Outputs the station's inputs (fr3.desired_state, fr3.desired_acceleration, hand.desired_state) and
    ``phase`` and ``course``; inputs the station's body_poses and hand.state_measured."""

    def __init__(self, station: Station, plan: Plan, timeline: Timeline, planner: Planner,
                 hand: HandControllerConfig):
        super().__init__()
        self.set_name("pick_and_place")
        self._plan, self._planner, self._hand = plan, planner, hand
        plant = station.plant
        self._body_index = {bid: int(body.index()) for bid, body in station.blocks.items()}
        self._finger_index = int(plant.GetBodyByName("fr3_leftfinger", station.hand).index())
        self._ids = [b.id for b in plan.structure.blocks]
        self._index_of = {b.id: k for k, b in enumerate(plan.structure.blocks)}
        self._goal_of = {b.id: plan.goals[k] for k, b in enumerate(plan.structure.blocks)}
        lo, hi = plan.structure.lo_hi()
        self._lo, self._hi = lo, hi
        self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self.DeclareVectorInputPort("hand.state_measured", 4)
        self._course = self.DeclareAbstractState(AbstractValue.Make(Course(timeline, list(plan.blocks))))
        self.DeclarePeriodicUnrestrictedUpdateEvent(CONTROL_PERIOD, 0.0, self._look)
        # The references follow the clock as well as the course: without the time ticket Drake would keep an
        # output from one look to the next (a 100 Hz staircase for the arm's 1 kHz controller).
        course_ticket = {self.time_ticket(), self.abstract_state_ticket(self._course)}
        self.DeclareVectorOutputPort("fr3.desired_state", 14, self._arm_state, prerequisites_of_calc=course_ticket)
        self.DeclareVectorOutputPort("fr3.desired_acceleration", 7, self._arm_acceleration,
                                     prerequisites_of_calc=course_ticket)
        self.DeclareVectorOutputPort("hand.desired_state", 2, self._finger_state, prerequisites_of_calc=course_ticket)
        # The phase by the clock (as the PlanFollower's), so that the blocks held idle change exactly at the
        # phase boundaries; the checks run at the next look.
        self.DeclareAbstractOutputPort("phase", lambda: AbstractValue.Make(timeline.phases[0]),
                                       lambda c, out: out.set_value(self.course(c).timeline.phase_at(c.get_time())),
                                       prerequisites_of_calc=course_ticket)
        self.DeclareAbstractOutputPort("course", lambda: AbstractValue.Make(Course(timeline, [])),
                                       lambda c, out: out.set_value(self.course(c)),
                                       prerequisites_of_calc=course_ticket)

    def course(self, context) -> Course:
        return context.get_abstract_state(self._course).get_value()

    # --- the references: the course's motion, held still beyond its ends -------------------------------------
    @staticmethod
    def _sample(trajectory, t: float, derivative: int) -> np.ndarray:
        t0, t1 = trajectory.start_time(), trajectory.end_time()
        if derivative and not t0 <= t <= t1:
            return np.zeros(trajectory.rows())
        tc = min(max(t, t0), t1)
        return (trajectory.value(tc) if derivative == 0 else trajectory.EvalDerivative(tc, derivative)).ravel()

    def _arm_state(self, context, out: BasicVector) -> None:
        arm, t = self.course(context).timeline.arm, context.get_time()
        out.SetFromVector(np.concatenate([self._sample(arm, t, 0), self._sample(arm, t, 1)]))

    def _arm_acceleration(self, context, out: BasicVector) -> None:
        out.SetFromVector(self._sample(self.course(context).timeline.arm, context.get_time(), 2))

    def _finger_state(self, context, out: BasicVector) -> None:
        finger, t = self.course(context).timeline.finger, context.get_time()
        out.SetFromVector(np.concatenate([self._sample(finger, t, 0), self._sample(finger, t, 1)]))

    # --- the state machine -----------------------------------------------------------------------------------
    def _look(self, context, state) -> EventStatus:
        old = self.course(context)
        if old.finished:
            return EventStatus.Succeeded()
        t = context.get_time()
        course = copy.deepcopy(old)
        if course.entered < course.index:
            course, _ = self._enter(context, course, t)
        while not course.finished and t >= course.phase.t1 - 1e-9:  # the phase is over: check it, go on
            if course.index + 1 == len(course.timeline.phases):
                course.finished = True
                break
            course, replanned = self._on_end(context, course, course.phase, t)
            if not replanned:
                course.index += 1
                course, _ = self._enter(context, course, t)
        state.get_mutable_abstract_state(self._course).set_value(course)
        return EventStatus.Succeeded()

    def _enter(self, context, course: Course, t: float) -> tuple[Course, bool]:
        """The checks where a phase begins (only a block's transit has any)."""
        course.entered = course.index
        phase = course.phase
        if phase.name != "transit" or not course.blocks:
            return course, False
        course, replanned = self._check_placed(context, course, t)
        if replanned:
            return course, True
        world, rotations = self._measure(context)
        bp = course.blocks[0]
        k = self._index_of[bp.id]
        offset = float(np.linalg.norm(world[k] - bp.supply))
        yaw = abs(np.degrees(_yaw(rotations[k]) - bp.start_yaw))
        if offset > REPLAN_POSITION or yaw > REPLAN_YAW_DEG:  # not a failure: the plan's picture was out of date
            return self._recover(context, course, bp.id, t, f"lies {offset * 1000:.1f} mm and {yaw:.1f} deg from "
                                                            "where the plan picks it", reopen=False,
                                 failed=False), True
        return course, False

    def _on_end(self, context, course: Course, phase: Phase, t: float) -> tuple[Course, bool]:
        """The checks where a phase ends; True where the course was planned again."""
        if phase.block_id is None or not course.blocks or course.blocks[0].id != phase.block_id:
            return course, False
        bp = course.blocks[0]
        poses = self.get_input_port(0).Eval(context)
        X_WB, X_WF = poses[self._body_index[bp.id]], poses[self._finger_index]
        if phase.name == "transit":  # above the block to pick, away from the structure: look at it
            return self._check_placed(context, course, t)
        if phase.name == "close":
            finger = float(self.get_input_port(1).Eval(context)[0])
            if finger <= bp.grasp.width / 2 - GRASP_TOL:
                return self._recover(context, course, bp.id, t, f"missed grasp (the fingers closed to "
                                                                f"{2000 * finger:.1f} mm)", reopen=True), True
            course.X_FB = X_WF.inverse() @ X_WB
        elif phase.name in ("lift", "transport") and course.X_FB is not None:
            moved = float(np.linalg.norm((X_WF.inverse() @ X_WB).translation() - course.X_FB.translation()))
            if moved > SLIP:
                return self._recover(context, course, bp.id, t, f"slipped in the hand during the {phase.name} "
                                                                f"({moved * 1000:.0f} mm)", reopen=True), True
        elif phase.name == "retreat":
            error, angle = goal_error(X_WB.translation(), X_WB.rotation().matrix(), self._goal_of[bp.id])
            if error > POSITION_TOL or angle > ANGLE_TOL_DEG:
                return self._recover(context, course, bp.id, t, f"placed {error * 1000:.1f} mm and {angle:.1f} deg "
                                                                "from its goal", reopen=False), True
            course.placed.append(self._index_of[bp.id])
            course.blocks = course.blocks[1:]
            course.X_FB = None
            return self._check_placed(context, course, t)
        return course, False

    def _check_placed(self, context, course: Course, t: float) -> tuple[Course, bool]:
        """A placed block pushed off its goal is placed again, if nothing stands on it (after each placement
        and before each pick)."""
        world, rotations = self._measure(context)
        for k in course.placed:
            block_id = self._ids[k]
            error, angle = goal_error(world[k], rotations[k], self._goal_of[block_id])
            if (error > POSITION_TOL or angle > ANGLE_TOL_DEG) and not self._carries(k, course.placed):
                course.placed.remove(k)
                course.blocks.insert(0, next(b for b in self._plan.blocks if b.id == block_id))
                return self._recover(context, course, block_id, t, f"pushed off its goal ({error * 1000:.1f} mm, "
                                                                   f"{angle:.1f} deg)", reopen=False), True
        return course, False

    def _recover(self, context, course: Course, block_id: int, t: float, reason: str, *, reopen: bool,
                 failed: bool = True) -> Course:
        """Plan ``block_id``'s cycle (the first of ``course.blocks``) again from the measured state, from now.
        ``failed``: a check failed (it counts: after MAX_ATTEMPTS failed cycles the block is reported failed
        and the robot goes home); else the block only lies elsewhere than the plan thought."""
        attempt = course.attempts.get(block_id, 0) + (1 if failed else 0)
        world, rotations = self._measure(context)
        k = self._index_of[block_id]
        q_now = np.concatenate([self._sample(course.timeline.arm, t, 0)[:7], [0.0, 0.0]])
        finger_now = float(self._sample(course.timeline.finger, t, 0)[0])
        q_now[7:] = finger_now
        bp_old = course.blocks[0]
        opened = bp_old.grasp.finger_open
        course.X_FB = None
        problem = None
        tilt = float(np.degrees(np.arccos(np.clip(rotations[k][2, 2], -1.0, 1.0))))  # its z axis from upright
        if attempt >= MAX_ATTEMPTS:
            problem = f"{reason}; gave up after {MAX_ATTEMPTS} failed attempts"
        elif tilt > TILT_LIMIT_DEG:
            problem = f"{reason}; it lies tilted by {tilt:.0f} deg and cannot be picked top-down"
        else:
            try:
                placed_now = list(course.placed)
                fresh = self._planner.replan_block(self._plan, block_id, world, _yaw(rotations[k]), placed_now,
                                                   q_now if not reopen else np.concatenate([q_now[:7], [opened] * 2]))
                after = self._world_with(world, k)
                rest = course.blocks[1:]
                if rest:
                    rest = [self._planner.replan_transit(self._plan, rest[0], after, fresh.q["retreat"]), *rest[1:]]
                    home = self._plan.home
                else:
                    home = self._planner.replan_home(self._plan, after, fresh.q["retreat"])
            except BuildabilityError as exc:
                problem = f"{reason}; no motion to pick it again ({exc.detail})"
        if problem is not None:
            course.failures.append({"time": round(t, 3), "block": block_id, "reason": problem})
            try:
                home = self._planner.replan_home(self._plan, world, q_now)
            except BuildabilityError:
                home = None  # no safe way home found: stay where it is
            not_built = [b.id for b in course.blocks if b.id != block_id]
            if not_built:
                course.failures.append({"time": round(t, 3), "blocks": not_built,
                                        "reason": f"not built: block {block_id} failed before them"})
            course.blocks = []
            course.timeline = timeline_of([], home, self._hand, t, q_now, finger_now,
                                          reopen=opened if reopen else None)
        else:
            course.attempts[block_id] = attempt
            course.replans.append({"time": round(t, 3), "block": block_id, "failed_attempts": attempt,
                                   "reason": reason})
            course.blocks = [fresh, *rest]
            course.timeline = timeline_of(course.blocks, home, self._hand, t, q_now, finger_now,
                                          reopen=opened if reopen else None)
        course.index, course.entered = 0, 0  # the new course's first phase begins now
        return course

    # --- the measured state ----------------------------------------------------------------------------------
    def _measure(self, context) -> tuple[np.ndarray, list[np.ndarray]]:
        """Every block's centre (N, 3) and rotation matrix, in structure order."""
        poses = self.get_input_port(0).Eval(context)
        Xs = [poses[self._body_index[bid]] for bid in self._ids]
        return np.array([X.translation() for X in Xs]), [X.rotation().matrix() for X in Xs]

    def _world_with(self, world: np.ndarray, k: int) -> np.ndarray:
        """``world`` with block ``k`` at its goal (where it will be once placed)."""
        out = world.copy()
        out[k] = self._plan.goals[k]
        return out

    def _carries(self, k: int, placed: list[int]) -> bool:
        """Whether a placed block rests on block ``k``."""
        lo, hi = self._lo, self._hi
        for j in placed:
            if j != k and abs(lo[j, 2] - hi[k, 2]) < 1e-4 and (lo[j, :2] < hi[k, :2]).all() and (hi[j, :2] > lo[k, :2]).all():
                return True
        return False


def _yaw(R: np.ndarray) -> float:
    """The block's turn about z (rad), folded into [-90, 90) degrees: the hand grips a box the same way
    turned by half a turn."""
    yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    return float((yaw + np.pi / 2) % np.pi - np.pi / 2)


__all__ = ["CONTROL_PERIOD", "MAX_ATTEMPTS", "Course", "PickAndPlace"]
