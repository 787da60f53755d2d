"""The robot half of the pipeline as Drake LeafSystems: the finished structure -> assembly order and grasps
-> IK key poses and optimised joint trajectories -> the FR3 station building it.

Each stage latches its result into abstract state the first period its input is there (see design.py).
They call the same functions, in the same order and with the same random stream, as
:meth:`stackitup_drake.robot.planner.Planner.plan` and :func:`stackitup_drake.robot.execute.simulate_plan`,
so the Diagram builds a structure exactly as `stackitup execute` does.

The station's MultibodyPlant holds one body per block of the structure, which the pipeline knows only once
the grounding loop is over; so :class:`FR3Station` builds the execution Diagram
(:class:`stackitup_drake.robot.execute.BuildRun`: the station with its named ports, driven by a
PlanFollower) when the plan arrives, and runs it in its own Simulator within one event, like
:class:`StabilityEvaluator` runs the blocks' plant.
"""

from __future__ import annotations


from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.systems.framework import EventStatus, LeafSystem

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.errors import StackitupError
from stackitup_drake.robot.execute import ExecutionResult, simulate_plan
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


class FR3Station(_Latch):
    """plan (Plan) -> execution (ExecutionResult: success, per-block errors, final stability, robot-block
    contacts): the simulated FR3 and hand building the structure from the supply area, judged as
    `stackitup execute` judges it. With ``meshcat`` the build is recorded there."""

    def __init__(self, scenario: Scenario, library: BlockLibrary | None, meshcat: Meshcat | None = None,
                 progress=None):
        super().__init__("plan")
        self._scenario, self._library, self._meshcat = scenario, library, meshcat
        self._say = progress or (lambda _msg: None)
        self._output("execution")
        self._output("success", lambda r: r.success)

    def compute(self, plan: Plan) -> ExecutionResult:
        duration = build_timeline(plan, self._scenario.hand_controller).duration
        self._say(f"simulating the FR3 building {len(plan.blocks)} blocks ({duration:.1f} s of robot time) ...")
        result, _station = simulate_plan(plan, self._scenario, self._library, meshcat=self._meshcat,
                                         progress=False)
        self._say(f"{'built' if result.success else 'FAILED to build'} in {result.wall_time_s:.1f} s "
                  f"({result.sim_time_s / max(result.wall_time_s, 1e-9):.2f}x real time)")
        return result
