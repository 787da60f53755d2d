"""The build plan: supply layout, reachable grasps, assembly order, IK key poses and joint trajectories.

Per block, TCP key poses (grasps.Grasp gives the TCP in the block frame):
pre_grasp (above the block in the supply) -> grasp -> close -> lift -> pre_place (above its goal) ->
[beside (slid out from the goal, away from the placed blocks it touches: placement.py) ->]
place (PLACE_DROP above its resting pose) -> release (open) -> retreat (back up to the pre-place height).
Key poses are solved by IK with minimum-distance constraints in the planning scene of that moment
(planning_scene.py), the straight moves through IK via-points; every motion between them is a
KinematicTrajectoryOptimization segment (trajectories.py): transit, approach, lift, transport, descent,
[slide,] retreat.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from itertools import pairwise

import numpy as np
from pydrake.math import RigidTransform

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.contacts import TABLE, support_contacts
from stackitup_drake.robot import fr3_model as fr3
from stackitup_drake.robot.grasps import (
    MAX_GRASP_WIDTH, MIN_GRASP_HEIGHT, PLACE_DROP, Grasp, candidate_grasps, natural_yaw,
)
from stackitup_drake.robot.ik import full_q, solve_ik
from stackitup_drake.robot.order import BuildabilityError, Step, assembly_order
from stackitup_drake.robot.placement import side_gaps, slide_offset, slot_walls
from stackitup_drake.robot.planning_scene import HELD_SHRINK, FixedBox, HeldBox, PlanningScene, build_planning_scene
from stackitup_drake.robot.scenario import Scenario
from stackitup_drake.robot.supply import supply_positions
from stackitup_drake.robot.trajectories import Segment, TrajectoryError, chain, plan_segment
from stackitup_drake.stability.geometry import validate_structure
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.stability.sim import rest_positions

APPROACH = 0.08  # m the TCP comes straight down onto a supply block
CLEARANCE = 0.03  # m a carried block keeps above nearby blocks before it is lowered
MIN_DESCENT = 0.05  # m of straight descent onto the goal, at least
VIA_STEP = 0.02  # m between IK via-points of a straight move
TRAVEL_HEIGHT = 0.3  # m, at least, for the TCP of detours over the top (raised above the structure's top)
NEARBY = 0.12  # m: placed blocks this close (xy) to a goal set the pre-place height
SUPPLY_NEARBY = 0.25  # m: supply blocks this close (centre to centre) set the approach and lift heights
# Control points tried in turn for a straight segment: SNOPT now and then runs out of iterations on one
# number and not on the next (an 8 cm approach: 8 and 12 failed, 5-7, 9-11 not).
STRAIGHT_CONTROL_POINTS = (8, 6, 10)


@dataclass
class BlockPlan:
    id: int
    index: int  # position in structure.blocks
    grasp: Grasp
    supply: np.ndarray  # block centre at the start
    goal: np.ndarray  # block centre in the structure (resting pose)
    supports: tuple[int, ...] = ()  # ids of the blocks it is set down on
    slot_walls: tuple[int, ...] = ()  # ids of the placed blocks it goes in between flush (placement.py)
    start_yaw: float = 0.0  # rad the block is turned about z where it is picked (a closed-loop re-plan's)
    poses: dict[str, RigidTransform] = field(default_factory=dict)  # TCP key poses
    q: dict[str, np.ndarray] = field(default_factory=dict)  # their IK solutions (9: arm, fingers)
    segments: list[Segment] = field(default_factory=list)
    planning_seconds: float = 0.0


@dataclass
class Plan:
    structure: Structure
    blocks: list[BlockPlan]  # in assembly order
    supply: np.ndarray  # (N, 3) start centres following structure.blocks
    goals: np.ndarray  # (N, 3) goal centres following structure.blocks
    home: Segment  # from the last retreat back to the ready posture
    planning_seconds: float

    @property
    def order(self) -> list[int]:
        return [b.id for b in self.blocks]


@dataclass(frozen=True)
class Assembly:
    """The first half of a plan: where each block starts and ends, its reachable grasps, and the order
    (with the grasp chosen for each step)."""

    structure: Structure
    supply: np.ndarray  # (N, 3) start centres following structure.blocks
    goals: np.ndarray  # (N, 3) resting centres following structure.blocks
    grasps: list[list[Grasp]]  # per block, its grasps reachable at the supply and at the goal
    steps: list[Step]  # the order: block index and grasp
    travel_height: float  # m, for detours over the top
    rng_state: dict  # the planner's random stream after the grasp checks (the motion planning goes on from it)
    seconds: float

    @property
    def order(self) -> list[int]:
        return [self.structure.blocks[s.index].id for s in self.steps]


def _seed_towards(base_xy: np.ndarray, p: np.ndarray, grasp: Grasp) -> np.ndarray:
    """The ready posture turned towards ``p`` with the wrist at the grasp's yaw: a good IK start."""
    q = np.array(fr3.Q_READY)
    phi = natural_yaw(base_xy, p)
    q[0] = np.clip(np.angle(np.exp(1j * (phi + np.pi / 2))), fr3.FR3_POSITION_LOWER[0], fr3.FR3_POSITION_UPPER[0])
    q[6] = fr3.Q_READY[6] - np.angle(np.exp(1j * (grasp.yaw - phi)))
    return q


def _raised(X: RigidTransform, dz: float) -> RigidTransform:
    return RigidTransform(X.rotation(), X.translation() + [0.0, 0.0, dz])


class Planner:
    def __init__(self, scenario: Scenario, library: BlockLibrary | None = None, seed: int = 0):
        self.scenario = scenario
        self.library = library
        self.rng = np.random.default_rng(seed)
        self.base_xy = scenario.base_translation()[:2]
        self.travel_height = TRAVEL_HEIGHT

    # --- checks that need no motion planning -------------------------------------------------------

    def reachable_grasps(self, structure: Structure, supply: np.ndarray, goals: np.ndarray) -> list[list[Grasp]]:
        """Per block, its grasps whose TCP poses at the supply and at the goal have IK solutions (without
        collision constraints). Raises BuildabilityError for ungraspable or unreachable blocks."""
        empty = build_planning_scene(self.scenario, [])
        ungraspable, unreachable, result = [], [], []
        for block, start, goal in zip(structure.blocks, supply, goals):
            grasps = candidate_grasps(block.size, natural_yaw(self.base_xy, goal))
            if not grasps:
                ungraspable.append(block.id)
            ok = []
            for g in grasps:
                if all(
                    solve_ik(empty, X, g.finger_open, _seed_towards(self.base_xy, p, g), collision=False,
                             rng=self.rng) is not None
                    for p, X in ((goal, g.X_WT(goal)), (start, g.X_WT(start)), (goal, _raised(g.X_WT(goal), 0.05)))
                ):
                    ok.append(g)
            if grasps and not ok:
                unreachable.append(block.id)
            result.append(ok)
        if ungraspable:
            raise BuildabilityError(
                "ungraspable", ungraspable,
                f"blocks {_ids(ungraspable)} are wider than the hand opens ({MAX_GRASP_WIDTH * 1000:.0f} mm) both in x "
                f"and in y, or thinner than it can hold ({MIN_GRASP_HEIGHT * 1000:.0f} mm)",
            )
        if unreachable:
            raise BuildabilityError(
                "out_of_reach", unreachable, f"blocks {_ids(unreachable)}: no arm posture grasps them top-down "
                f"in the supply area or "
                f"at their goal (the FR3 base is at {np.round(self.scenario.base_translation(), 3).tolist()} m)",
            )
        return result

    # --- the plan -----------------------------------------------------------------------------------

    def plan(self, structure: Structure, progress=None) -> Plan:
        """The full plan; ``progress`` (a tqdm bar or None) advances by one per planned block."""
        on_block = None if progress is None else (lambda _bp, _k, _n: progress.update(1))
        return self.plan_motions(self.plan_assembly(structure), on_block)

    def plan_assembly(self, structure: Structure) -> Assembly:
        """Check the structure stands, lay out the supply, find the reachable grasps and the order."""
        start = time.perf_counter()
        validate_structure(structure)
        if not structure.blocks:
            raise BuildabilityError("no_stable_order", [], "the structure has no blocks")
        judge = lp_stability(structure, self.library, validate=False)
        if not judge.stable:
            raise BuildabilityError("unstable", judge.falling, f"blocks {_ids(judge.falling)} would fall (fast judge)")
        goals = rest_positions(structure)
        self.travel_height = max(TRAVEL_HEIGHT, float(structure.lo_hi()[1][:, 2].max()) + 0.15)
        supply = supply_positions(structure, self.scenario)
        grasps = self.reachable_grasps(structure, supply, goals)
        steps = assembly_order(structure, self.library, grasps, self.base_xy)
        return Assembly(structure, supply, goals, grasps, steps, self.travel_height, self.rng.bit_generator.state,
                        time.perf_counter() - start)

    def plan_motions(self, assembly: Assembly, on_block=None) -> Plan:
        """Key poses, IK and trajectories for every block of ``assembly`` in order, then home.
        ``on_block(block_plan, k, n)`` is called after each block."""
        start = time.perf_counter()
        self.rng.bit_generator.state = assembly.rng_state
        self.travel_height = assembly.travel_height
        structure, supply, goals = assembly.structure, assembly.supply, assembly.goals
        lo, hi = structure.lo_hi()
        contacts = support_contacts(lo, hi)
        gaps = side_gaps(lo, hi)
        placed: list[int] = []
        q_now = full_q(fr3.Q_READY, fr3.FINGER_POSITION_UPPER)
        plans = []
        for step in assembly.steps:
            t0 = time.perf_counter()
            supports = tuple(
                structure.blocks[j].id for j in contacts.lower[(contacts.upper == step.index) & (contacts.lower != TABLE)]
            )
            offset = slide_offset(gaps, lo, hi, step.index, placed, step.grasp)
            bp = self._plan_block(structure, step, supply, goals, placed, supports, offset, q_now)
            bp.slot_walls = tuple(structure.blocks[j].id for j in slot_walls(gaps, step.index, placed))
            bp.planning_seconds = time.perf_counter() - t0
            plans.append(bp)
            placed.append(step.index)
            q_now = bp.q["retreat"]
            if on_block is not None:
                on_block(bp, len(plans), len(assembly.steps))
        scene = build_planning_scene(self.scenario, self._fixed(structure, supply, goals, placed, None))
        home = self._segment(scene, "home", [q_now, full_q(fr3.Q_READY, q_now[7])], [])
        return Plan(structure, plans, supply, goals, home, assembly.seconds + time.perf_counter() - start)

    def _fixed(self, structure, supply, goals, placed: list[int], exclude: int | None) -> list[FixedBox]:
        """Blocks lying still: the placed ones at their goals, the others in the supply area."""
        done = set(placed)
        return [
            FixedBox(b.id, goals[i] if i in done else supply[i], b.size)
            for i, b in enumerate(structure.blocks)
            if i != exclude
        ]

    def replan_block(self, plan: Plan, block_id: int, world: np.ndarray, yaw: float, placed: list[int],
                     q_now: np.ndarray) -> BlockPlan:
        """A new cycle for block ``block_id`` of ``plan`` from the measured world: every block's centre now
        (``world``, (N, 3) following structure.blocks), the block's yaw (rad) about z where it lies, the
        indices of the blocks standing in the structure (``placed``) and the arm's posture ``q_now`` (9).
        The grasp turns with the block (the hand holds it as planned); the goal, supports and slide are
        the plan's. Raises BuildabilityError where no motion is found."""
        structure = plan.structure
        old = next(b for b in plan.blocks if b.id == block_id)
        lo, hi = structure.lo_hi()
        block = structure.blocks[old.index]
        # The planned grasp first; then the block's other grasps (a neighbour may now stand where a finger
        # would go down).
        others = [g for g in candidate_grasps(block.size, natural_yaw(self.base_xy, plan.goals[old.index]))
                  if g.axis != old.grasp.axis]
        error = None
        for grasp in [old.grasp, *others]:
            offset = slide_offset(side_gaps(lo, hi), lo, hi, old.index, placed, grasp)
            try:
                bp = self._plan_block(structure, Step(old.index, grasp), plan.supply, plan.goals, placed,
                                      old.supports, offset, q_now, start=np.asarray(world[old.index], float),
                                      start_yaw=yaw, world=world)
            except BuildabilityError as exc:
                error = exc
                continue
            bp.slot_walls = old.slot_walls
            return bp
        raise error

    def replan_transit(self, plan: Plan, bp: BlockPlan, world: np.ndarray, q_now: np.ndarray) -> BlockPlan:
        """``bp`` with its transit (to its pre-grasp) planned again from ``q_now``, the rest as it was."""
        scene = build_planning_scene(self.scenario, _boxes_at(plan.structure, world), pad_exempt=(bp.id,))
        transit = self._segment(scene, "transit", [q_now, full_q(bp.q["pre_grasp"], q_now[7])], [], bp.id)
        return replace(bp, segments=[transit, *bp.segments[1:]])

    def replan_home(self, plan: Plan, world: np.ndarray, q_now: np.ndarray) -> Segment:
        """The return to the ready posture from ``q_now`` among the blocks where they are now."""
        scene = build_planning_scene(self.scenario, _boxes_at(plan.structure, world))
        return self._segment(scene, "home", [q_now, full_q(fr3.Q_READY, q_now[7])], [])

    def _plan_block(self, structure, step: Step, supply, goals, placed, supports, offset, q_prev, *,
                    start: np.ndarray | None = None, start_yaw: float = 0.0,
                    world: np.ndarray | None = None) -> BlockPlan:
        """``offset``: where the block comes down relative to its goal before it slides in (zero: no slide).
        A re-plan (:meth:`replan_block`) gives where the block lies now (``start``, ``start_yaw``) and every
        block's centre (``world``); the first plan takes the supply and the goals of the placed blocks."""
        i, g = step.index, step.grasp
        block = structure.blocks[i]
        start = supply[i] if start is None else start
        pick_g = replace(g, yaw=g.yaw + start_yaw)  # the hand turns with a turned block; it carries it as planned
        bp = BlockPlan(block.id, i, g, np.array(start, float), goals[i], supports, start_yaw=start_yaw)
        if world is None:
            still = self._fixed(structure, supply, goals, placed, None)
        else:
            still = _boxes_at(structure, world)
        pick_scene = build_planning_scene(self.scenario, still, pad_exempt=(block.id,))
        others = [b for b in still if b.id != block.id]
        # Carried through the air the block keeps its true size; shrunk, it may leave the table and come
        # down onto its supports right beside the blocks it touches.
        carry_scene = build_planning_scene(self.scenario, others, HeldBox(block.id, block.size, g.X_BT()), supports)
        shrunk_scene = build_planning_scene(
            self.scenario, others, HeldBox(block.id, block.size, g.X_BT(), HELD_SHRINK), supports
        )
        if world is None:
            done = self._fixed(structure, supply, goals, [*placed, i], None)
        else:
            done = [FixedBox(b.id, goals[k] if k == i else world[k], b.size) for k, b in enumerate(structure.blocks)]
        release_scene = build_planning_scene(self.scenario, done, pad_exempt=(block.id, *supports))

        # Heights: come down onto and lift the block from above its supply neighbours (in a re-plan: every
        # block near where it lies); lower it onto its goal from above its nearby placed blocks.
        grasp_pose = pick_g.X_WT(start)
        if world is None:
            neighbours = [
                2 * supply[j][2]
                for j in range(len(supply))
                if j not in placed and np.linalg.norm(supply[j][:2] - supply[i][:2]) < SUPPLY_NEARBY
            ]
        else:
            neighbours = [
                world[j][2] + structure.blocks[j].size[2] / 2
                for j in range(len(world))
                if np.linalg.norm(world[j][:2] - start[:2]) < SUPPLY_NEARBY
            ]
        approach = max(APPROACH, max(neighbours) + CLEARANCE - grasp_pose.translation()[2])
        lift = max(approach, max(neighbours) + CLEARANCE - (start[2] - block.size[2] / 2))
        place_pose = g.X_WT(goals[i] + [0.0, 0.0, PLACE_DROP])
        beside_pose = g.X_WT(goals[i] + offset + [0.0, 0.0, PLACE_DROP])
        slides = bool(np.any(offset))
        bottom = goals[i][2] - block.size[2] / 2
        near_tops = [
            goals[j][2] + structure.blocks[j].size[2] / 2
            for j in placed
            if np.linalg.norm(goals[j][:2] - goals[i][:2]) < NEARBY + structure.blocks[j].size[:2].max() / 2
        ]
        descent = max(MIN_DESCENT, max(near_tops, default=0.0) + CLEARANCE - bottom)
        bp.poses = {
            "pre_grasp": _raised(grasp_pose, approach),
            "grasp": grasp_pose,
            "lift": _raised(grasp_pose, lift),
            "pre_place": _raised(beside_pose, descent),
            **({"beside": beside_pose} if slides else {}),
            "place": place_pose,
            "release": place_pose,
            "retreat": _raised(place_pose, descent),
        }
        opened, held = g.finger_open, g.width / 2
        seed = _seed_towards(self.base_xy, start, pick_g)
        q = bp.q
        q["pre_grasp"] = self._ik(pick_scene, bp, "pre_grasp", opened, seed)
        q["grasp"], approach_via = self._straight(pick_scene, bp, "pre_grasp", "grasp", opened)
        q["lift"], lift_via = self._straight(shrunk_scene, bp, "grasp", "lift", held, q_start=full_q(q["grasp"], held))
        q["pre_place"] = self._ik(carry_scene, bp, "pre_place", held, _seed_towards(self.base_xy, goals[i], g))
        lowered = "beside" if slides else "place"
        q[lowered], descent_via = self._straight(shrunk_scene, bp, "pre_place", lowered, held)
        if slides:
            q["place"], slide_via = self._straight(shrunk_scene, bp, "beside", "place", held)
        q["release"] = self._ik(release_scene, bp, "release", opened, q["place"])
        q["retreat"], retreat_via = self._straight(release_scene, bp, "release", "retreat", opened)

        # The transfer to the supply keeps the previous opening; the fingers change it above the block.
        transit_end = full_q(q["pre_grasp"], q_prev[7])
        bp.segments = [
            self._segment(pick_scene, "transit", [q_prev, transit_end], [], block.id),
            self._segment(pick_scene, "approach", approach_via, [bp.poses["pre_grasp"], bp.poses["grasp"]], block.id),
            self._segment(shrunk_scene, "lift", lift_via, [bp.poses["grasp"], bp.poses["lift"]], block.id),
            self._segment(carry_scene, "transport", [full_q(q["lift"], held), q["pre_place"]], [], block.id),
            self._segment(shrunk_scene, "descent", descent_via, [bp.poses["pre_place"], bp.poses[lowered]], block.id),
            *([self._segment(shrunk_scene, "slide", slide_via, [bp.poses["beside"], bp.poses["place"]], block.id)]
              if slides else []),
            self._segment(release_scene, "retreat", retreat_via, [bp.poses["release"], bp.poses["retreat"]], block.id),
        ]
        return bp

    def _ik(self, scene: PlanningScene, bp: BlockPlan, name: str, finger: float, seed) -> np.ndarray:
        q = solve_ik(scene, bp.poses[name], finger, seed, rng=self.rng)
        if q is None:
            raise BuildabilityError(
                "no_trajectory", [bp.id], f"block {bp.id}: no collision-free arm posture for its {name} pose"
            )
        return q

    def _straight(self, scene, bp: BlockPlan, start: str, end: str, finger: float, q_start=None):
        """IK via-points every VIA_STEP along the straight TCP move from pose ``start`` to ``end``."""
        X0, X1 = bp.poses[start], bp.poses[end]
        length = float(np.linalg.norm(X1.translation() - X0.translation()))
        via = [full_q(q_start if q_start is not None else bp.q[start], finger)]
        for s in np.linspace(0, 1, max(2, int(np.ceil(length / VIA_STEP)) + 1))[1:]:
            X = RigidTransform(X0.rotation(), (1 - s) * X0.translation() + s * X1.translation())
            q = solve_ik(scene, X, finger, via[-1], restarts=0, rng=self.rng)
            if q is None:
                raise BuildabilityError(
                    "no_trajectory", [bp.id], f"block {bp.id}: the straight move from {start} to {end} collides "
                    "or leaves the arm's reach",
                )
            via.append(q)
        return via[-1], via

    def _segment(self, scene, name: str, via, line: list[RigidTransform], block_id: int | None = None) -> Segment:
        try:
            if line:
                return _straight_segment(scene, name, via, line[0], line[1])
            return self._free_segment(scene, name, via[0], via[-1])
        except TrajectoryError as exc:
            who = f"block {block_id}" if block_id is not None else "the return home"
            raise BuildabilityError("no_trajectory", [] if block_id is None else [block_id], f"{who}: {exc}") from None

    def _free_segment(self, scene, name: str, q0: np.ndarray, q1: np.ndarray) -> Segment:
        """A transfer from ``q0`` to ``q1``, found by the optimiser in one go, else seeded over the top (IK
        via-points straight above both ends at the travel height), else one piece at a time through those
        via-points (then also through the ready posture), stopping at each: from a collision-free seed
        the optimiser still fails now and then (SNOPT: the point cannot be improved), but hardly ever on a
        short piece whose straight joint path is clear."""
        try:
            return plan_segment(scene, name, [q0, q1])
        except TrajectoryError as exc:
            error = exc
        over = self._over_the_top(scene, q0, q1)
        middle = len(over) // 2
        via_ready = [*over[:middle], full_q(fr3.Q_READY, q0[7]), *over[middle:]]
        attempts = [
            lambda: plan_segment(scene, name, over, control_points=16),
            lambda: _piecewise(scene, name, over),
            lambda: _piecewise(scene, name, via_ready),
        ]
        for attempt in attempts:
            try:
                return attempt()
            except TrajectoryError as exc:
                error = exc
        raise error

    def _over_the_top(self, scene: PlanningScene, q0: np.ndarray, q1: np.ndarray) -> list[np.ndarray]:
        plant, ctx = scene.plant, scene.plant_context
        via = [q0]
        for q in (q0, q1):
            scene.set_q(q)
            X = plant.CalcRelativeTransform(ctx, plant.world_frame(), scene.tcp)
            up = RigidTransform(X.rotation(), [*X.translation()[:2], max(X.translation()[2], self.travel_height)])
            q_up = solve_ik(scene, up, q[7], q, rng=self.rng)
            if q_up is not None:
                via.append(q_up)
        return [*via, q1]


def _straight_segment(scene: PlanningScene, name: str, via, X0: RigidTransform, X1: RigidTransform) -> Segment:
    """A straight TCP move from ``X0`` to ``X1`` through the IK via-points ``via``."""
    for n_ctrl in STRAIGHT_CONTROL_POINTS:
        try:
            return plan_segment(scene, name, via, straight=X0, straight_end=X1.translation(), control_points=n_ctrl)
        except TrajectoryError as exc:
            error = exc
    raise error


def _piecewise(scene: PlanningScene, name: str, points: list[np.ndarray]) -> Segment:
    """One segment through ``points``, stopping at each."""
    return chain(name, [plan_segment(scene, name, [a, b]) for a, b in pairwise(points)])


def _boxes_at(structure: Structure, world: np.ndarray) -> list[FixedBox]:
    """Every block of ``structure`` lying still at its centre in ``world`` (N, 3), as a re-plan measured it."""
    return [FixedBox(b.id, world[k], b.size) for k, b in enumerate(structure.blocks)]


def _ids(ids) -> str:
    return ", ".join(str(i) for i in ids)
