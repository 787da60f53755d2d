"""The robot half of the design Diagram as Drake LeafSystems: the finished structure -> assembly order and
grasps -> IK key poses and optimised joint trajectories (the plan the execution Diagram then follows).

Each stage latches its result into abstract state the first period its input is there (see design.py).
They call the same functions, in the same order and with the same random stream, as
:meth:`stackitup_drake.robot.planner.Planner.plan`, so the plan is the one `stackitup execute` makes. The FR3
station is not a stage: its MultibodyPlant holds one body per block, known only once this Diagram has run,
so the execution Diagram is built from the plan and simulated after it (systems/builder.py).
"""

from __future__ import annotations


from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.errors import StackitupError
from stackitup_drake.robot.order import BuildabilityError
from stackitup_drake.robot.planner import Assembly, Plan, Planner
from stackitup_drake.robot.scenario import Scenario
from stackitup_drake.robot.timeline import Timeline, build_timeline
from stackitup_drake.systems.design import STAGE_OFFSET, STAGE_PERIOD


def _abstract(model=None):
    return lambda: AbstractValue.Make(model)


class _Latch(LeafSystem):
    """A stage that computes its result once, the first period its input is there, into abstract state;
    its outputs read the state. A BuildabilityError becomes a StackitupError naming the reason and blocks."""

    def __init__(self, input_name: str):
        super().__init__()
        self._input = self.DeclareAbstractInputPort(input_name, AbstractValue.Make(None))
        self._state = self.DeclareAbstractState(AbstractValue.Make(None))
        self._from_state = {self.abstract_state_ticket(self._state)}
        self.DeclarePeriodicUnrestrictedUpdateEvent(STAGE_PERIOD, STAGE_OFFSET, self._latch)

    def _output(self, name: str, get=lambda value: value) -> None:
        self.DeclareAbstractOutputPort(
            name, _abstract(), lambda c, o: o.set_value(None if self.result(c) is None else get(self.result(c))),
            prerequisites_of_calc=self._from_state)

    def result(self, context):
        return context.get_abstract_state(self._state).get_value()

    def _latch(self, context, state) -> EventStatus:
        if self.result(context) is not None:
            return EventStatus.DidNothing()
        value = self._input.Eval(context)
        if value is None:
            return EventStatus.DidNothing()
        try:
            result = self.compute(value)
        except BuildabilityError as exc:
            raise StackitupError(str(exc)) from None
        state.get_mutable_abstract_state(self._state).set_value(result)
        return EventStatus.Succeeded()

    def compute(self, value):
        raise NotImplementedError


class AssemblyPlanner(_Latch):
    """structure (Structure) -> assembly (Assembly: supply layout, reachable grasps, order) and order
    (list of block ids)."""

    def __init__(self, scenario: Scenario, library: BlockLibrary | None, seed: int = 0):
        super().__init__("structure")
        self._scenario, self._library, self._seed = scenario, library, seed
        self._output("assembly")
        self._output("order", lambda a: a.order)

    def compute(self, structure: Structure) -> Assembly:
        return Planner(self._scenario, self._library, seed=self._seed).plan_assembly(structure)


class MotionPlanner(_Latch):
    """assembly (Assembly) -> plan (Plan: per block the TCP key poses, their inverse-kinematics solutions in
    the planning scene of that moment, and the KinematicTrajectoryOptimization segments between them) and
    timeline (Timeline: the whole build's arm and finger references)."""

    def __init__(self, scenario: Scenario, library: BlockLibrary | None, seed: int = 0, progress=None):
        super().__init__("assembly")
        self._scenario, self._library, self._seed = scenario, library, seed
        self._progress = progress
        self._output("plan", lambda r: r[0])
        self._output("timeline", lambda r: r[1])

    def compute(self, assembly: Assembly) -> tuple[Plan, Timeline]:
        def on_block(bp, k, n):
            if self._progress is not None:
                self._progress(f"planned block {bp.id} ({k}/{n}) in {bp.planning_seconds:.1f} s")

        plan = Planner(self._scenario, self._library, seed=self._seed).plan_motions(assembly, on_block)
        return plan, build_timeline(plan, self._scenario.hand_controller)
