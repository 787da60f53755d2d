"""Disturbances injected into a simulated build, to test the closed-loop controller (benchmarks/execute_faults.py):

- ``supply_offset`` (m) and ``supply_yaw_deg``: every block starts that far from where the plan picks it, in a
  seeded random direction, turned by that much either way;
- ``finger_friction``: the finger pads' friction coefficient scaled by this;
- ``push``: once the first block that stands on the table and can slide there is placed, as the arm sets off
  for the next one (the start of its transit), a horizontal shove for PUSH_DURATION at the bottom of that
  block, in a seeded random direction, of this many times its sliding friction on the table (mu m g). Below
  about 1.3 a block does not move; 2 slides a 5 cm cube 1-3 cm. A block narrower than mu times its height (a
  column, a tall block) cannot slide: stopping, friction tips it over, whatever the shove (a top-down grasp
  cannot stand it up again); a block on other blocks is shoved off them. Neither is the one shoved. (The run
  keeps the shoved block in play through that transit: BuildRun.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.multibody.math import SpatialForce
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import LeafSystem

from stackitup_drake.robot.planner import Plan
from stackitup_drake.robot.scenario import Scenario
from stackitup_drake.robot.station import Station
from stackitup_drake.robot.timeline import Phase
from stackitup_drake.stability.sim import DEFAULT_SETTINGS

PUSH_DURATION = 0.1  # s


@dataclass(frozen=True)
class Faults:
    supply_offset: float = 0.0
    supply_yaw_deg: float = 0.0
    finger_friction: float = 1.0
    push: float = 0.0
    seed: int = 0

    @property
    def any(self) -> bool:
        return bool(self.supply_offset or self.supply_yaw_deg or self.finger_friction != 1.0 or self.push)

    def to_dict(self) -> dict:
        return {"supply_offset_m": self.supply_offset, "supply_yaw_deg": self.supply_yaw_deg,
                "finger_friction_scale": self.finger_friction, "push_times_friction": self.push, "seed": self.seed}

    def start_poses(self, plan: Plan) -> tuple[np.ndarray, np.ndarray]:
        """Where the blocks really start: (N, 3) centres and (N,) yaws (rad), following structure.blocks."""
        rng = np.random.default_rng([self.seed, 26])
        n = len(plan.structure.blocks)
        angle = rng.uniform(0, 2 * np.pi, n)
        positions = plan.supply + self.supply_offset * np.column_stack([np.cos(angle), np.sin(angle), np.zeros(n)])
        yaws = np.radians(self.supply_yaw_deg) * rng.choice([-1.0, 1.0], n)
        return positions, yaws

    def scenario(self, scenario: Scenario) -> Scenario:
        """The scenario with the finger pads' friction scaled."""
        pad = replace(scenario.pad_contact, friction=scenario.pad_contact.friction * self.finger_friction)
        return replace(scenario, pad_contact=pad)

    def pusher(self, station: Station, plan: Plan) -> Pusher | None:
        target = self.pushed_block(plan)
        if target is None:
            return None
        angle = np.random.default_rng([self.seed, 27]).uniform(0, 2 * np.pi)
        size = next(b.size for b in plan.structure.blocks if b.id == target)
        after = plan.order[plan.order.index(target) + 1]
        force = self.push * DEFAULT_SETTINGS.friction * station.blocks[target].default_mass() * 9.81
        return Pusher(station, target, after, force * np.array([np.cos(angle), np.sin(angle), 0.0]),
                      bottom=-size[2] / 2 + 0.002)

    def pushed_block(self, plan: Plan) -> int | None:
        """The block the shove hits: the first in the order, but the last, that stands on the table and can
        slide there without tipping (at least mu times as wide as it is tall); None if there is none or no
        shove."""
        if not self.push:
            return None
        blocks = {b.id: (b, goal) for b, goal in zip(plan.structure.blocks, plan.goals)}
        for block_id in plan.order[:-1]:
            block, goal = blocks[block_id]
            w, l, h = block.size
            on_table = goal[2] - h / 2 < 1e-4
            if on_table and min(w, l) >= DEFAULT_SETTINGS.friction * h:
                return block_id
        return None


class Pusher(LeafSystem):
    """Shoves block ``target`` once, for PUSH_DURATION from the start of block ``after``'s transit (input
    ``phase``): the force ``force`` (N, world frame) at ``bottom`` (m below its centre). Output
    ``applied_spatial_force``, for the station's input of that name."""

    def __init__(self, station: Station, target: int, after: int, force: np.ndarray, bottom: float):
        super().__init__()
        self.set_name("pusher")
        self.target, self.after = target, after
        self._body = station.blocks[target].index()
        self._force, self._bottom = force, bottom
        self.DeclareAbstractInputPort("phase", AbstractValue.Make(Phase("home", None, 0.0, 0.0)))
        self._start = self.DeclareAbstractState(AbstractValue.Make(-1.0))  # when the shove began (-1: not yet)
        self.DeclarePeriodicUnrestrictedUpdateEvent(0.01, 0.0, self._watch)
        self.DeclareAbstractOutputPort(
            "applied_spatial_force", lambda: AbstractValue.Make([ExternallyAppliedSpatialForce()]), self._output,
            prerequisites_of_calc={self.abstract_state_ticket(self._start)})

    def moves(self, phase: Phase) -> set[int]:
        """The block it shoves in ``phase`` (to be in play there: an idle block is held still), else none."""
        return {self.target} if phase.name == "transit" and phase.block_id == self.after else set()

    def _watch(self, context, state) -> None:
        phase = self.get_input_port(0).Eval(context)
        if context.get_abstract_state(self._start).get_value() < 0 and phase.name == "transit" \
                and phase.block_id == self.after:
            state.get_mutable_abstract_state(self._start).set_value(float(context.get_time()))

    def _output(self, context, out) -> None:
        start = context.get_abstract_state(self._start).get_value()
        forces = []
        if start >= 0 and context.get_time() < start + PUSH_DURATION:
            push = ExternallyAppliedSpatialForce()
            push.body_index = self._body
            push.p_BoBq_B = np.array([0.0, 0.0, self._bottom])
            push.F_Bq_W = SpatialForce(np.zeros(3), self._force)
            forces.append(push)
        out.set_value(forces)
