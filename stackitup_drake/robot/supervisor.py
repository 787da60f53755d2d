"""The build supervisor: a LeafSystem of the execution Diagram that watches the pick and place through the
station's output ports (contact_results, body_poses, hand.state_measured) every SUPERVISOR_PERIOD and
keeps, in its abstract state, what went wrong and what went right:

- collisions: a robot body touching a block other than the one being handled, and the carried block touching
  another block while it is lifted, carried or lowered (but its supports, and the placed blocks it goes in
  between flush, which it cannot help brushing), point and hydroelastic contact alike;
- events: at the end of each block's grasp, whether the fingers closed on the block (``grasped``, or
  ``missed_grasp`` when they closed past it), and at the end of its retreat, the block's pose against its
  goal (``placed``, or ``off_goal`` beyond POSITION_TOL / ANGLE_TOL_DEG).

It reads the phase from the controller's ``phase`` output (the PlanFollower's plan, or the PickAndPlace
controller's course). It commands nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import ContactResults
from pydrake.systems.framework import EventStatus, LeafSystem

from stackitup_drake.robot.planner import Plan
from stackitup_drake.robot.station import Station
from stackitup_drake.robot.timeline import Phase

SUPERVISOR_PERIOD = 0.01  # s between looks
POSITION_TOL = 0.005  # m: a placed block's centre from its goal
ANGLE_TOL_DEG = 3.0
GRASP_TOL = 0.002  # m per finger: closed this far past the block's half width, the fingers missed it

# Phases in which the handled block is in the hand and should touch nothing (in descent: but its supports,
# and the walls of a slot it goes into).
CARRYING = ("lift", "transport", "descent")


def rotation_angle(R: np.ndarray, R_ref: np.ndarray | None = None) -> float:
    """The angle (rad) of the rotation from ``R_ref`` (default: the identity) to ``R``."""
    relative = R if R_ref is None else R_ref.T @ R
    return float(np.arccos(np.clip((np.trace(relative) - 1) / 2, -1.0, 1.0)))


def goal_error(position: np.ndarray, R: np.ndarray, goal: np.ndarray) -> tuple[float, float]:
    """A placed block's distance (m) from its goal centre and its turn (degrees) from upright and aligned."""
    return float(np.linalg.norm(position - goal)), float(np.degrees(rotation_angle(R)))


@dataclass
class Collision:
    time: float
    body: str  # a robot link, or "carried block N"
    block_id: int  # the block it touched
    phase: str


@dataclass
class Event:
    time: float
    block_id: int
    kind: str  # grasped, missed_grasp, placed, off_goal
    detail: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"time": self.time, "block": self.block_id, "event": self.kind, **self.detail}


@dataclass
class SupervisorReport:
    collisions: list[Collision] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)
    last_phase: Phase | None = None  # the controller's phase at the previous look


class BuildSupervisor(LeafSystem):
    def __init__(self, station: Station, plan: Plan):
        super().__init__()
        self.set_name("build_supervisor")
        plant = station.plant
        self._size_of = {b.id: np.asarray(b.size, float) for b in plan.structure.blocks}
        self._goal_of = {b.id: plan.goals[k] for k, b in enumerate(plan.structure.blocks)}
        self._lowered_onto = {bp.id: {*bp.supports, *bp.slot_walls} for bp in plan.blocks}
        self._robot = {int(b.index()): b.name() for b in station.robot_bodies}
        self._block_of = {int(body.index()): bid for bid, body in station.blocks.items()}
        self._body_index = {bid: int(body.index()) for bid, body in station.blocks.items()}
        inspector = station.scene_graph.model_inspector()
        self._body_of_geometry = {
            gid: int(plant.GetBodyFromFrameId(inspector.GetFrameId(gid)).index())
            for gid in inspector.GetAllGeometryIds()
            if plant.GetBodyFromFrameId(inspector.GetFrameId(gid)) is not None
        }
        self.DeclareAbstractInputPort("contact_results", AbstractValue.Make(ContactResults()))
        self.DeclareAbstractInputPort("body_poses", plant.get_body_poses_output_port().Allocate())
        self.DeclareVectorInputPort("hand.state_measured", 4)
        self.DeclareAbstractInputPort("phase", AbstractValue.Make(Phase("home", None, 0.0, 0.0)))
        self._report = self.DeclareAbstractState(AbstractValue.Make(SupervisorReport()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(SUPERVISOR_PERIOD, 0.0, self._look)
        self.DeclareAbstractOutputPort(
            "report", lambda: AbstractValue.Make(SupervisorReport()),
            lambda c, out: out.set_value(c.get_abstract_state(self._report).get_value()),
            prerequisites_of_calc={self.abstract_state_ticket(self._report)})

    def report(self, context) -> SupervisorReport:
        return context.get_abstract_state(self._report).get_value()

    def _look(self, context, state) -> EventStatus:
        t = round(context.get_time(), 3)
        old = self.report(context)
        phase = self.get_input_port(3).Eval(context)
        collisions = self.unwanted_contacts(self.get_input_port(0).Eval(context), phase, t)
        events = []
        if old.last_phase is not None and phase != old.last_phase:
            events = self._phase_ended(context, old.last_phase, t)
        if collisions or events or phase != old.last_phase:
            state.get_mutable_abstract_state(self._report).set_value(replace(
                old, collisions=old.collisions + collisions, events=old.events + events, last_phase=phase))
        return EventStatus.Succeeded()

    def _phase_ended(self, context, phase: Phase, t: float) -> list[Event]:
        """What the end of ``phase`` tells: for a grasp, whether the fingers hold the block; for a retreat,
        where the block was left."""
        if phase.block_id is None:
            return []
        if phase.name == "close":
            finger = float(self.get_input_port(2).Eval(context)[0])
            # The narrower side: a re-planned pick (PickAndPlace) may grip the block across either side.
            half_width = min(self._size_of[phase.block_id][:2]) / 2
            held = finger > half_width - GRASP_TOL
            return [Event(t, phase.block_id, "grasped" if held else "missed_grasp",
                          {"finger_mm": round(finger * 1000, 2), "half_width_mm": round(half_width * 1000, 2)})]
        if phase.name == "retreat":
            X = self.get_input_port(1).Eval(context)[self._body_index[phase.block_id]]
            error, angle = goal_error(X.translation(), X.rotation().matrix(), self._goal_of[phase.block_id])
            ok = error <= POSITION_TOL and angle <= ANGLE_TOL_DEG
            return [Event(t, phase.block_id, "placed" if ok else "off_goal",
                          {"position_error_mm": round(error * 1000, 2), "angle_error_deg": round(angle, 3)})]
        return []

    def unwanted_contacts(self, results: ContactResults, phase: Phase, t: float) -> list[Collision]:
        """The contacts in ``results`` that ``phase`` should not have."""
        points = [results.point_pair_contact_info(k) for k in range(results.num_point_pair_contacts())]
        pairs = [(int(info.bodyA_index()), int(info.bodyB_index())) for info in points]
        for k in range(results.num_hydroelastic_contacts()):
            surface = results.hydroelastic_contact_info(k).contact_surface()
            pairs.append((self._body_of_geometry[surface.id_M()], self._body_of_geometry[surface.id_N()]))
        held = phase.block_id
        found = []
        for a, b in pairs:
            for mine, other in ((a, b), (b, a)):
                if other not in self._block_of or self._block_of[other] == held:
                    continue
                touched = self._block_of[other]
                if mine in self._robot:
                    found.append(Collision(t, self._robot[mine], touched, phase.name))
                elif (
                    self._block_of.get(mine) == held
                    and phase.name in CARRYING
                    and not (phase.name == "descent" and touched in self._lowered_onto[held])
                ):
                    found.append(Collision(t, f"carried block {held}", touched, phase.name))
        return found
