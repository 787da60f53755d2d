"""The robot half of the pipeline as Drake LeafSystems: the finished structure -> assembly order and grasps
-> IK key poses and optimised joint trajectories -> the FR3 station building it.

Each stage latches its result into abstract state the first period its input is there (see design.py).
They call the same functions, in the same order and with the same random stream, as
:meth:`stackitup_drake.robot.planner.Planner.plan` and :func:`stackitup_drake.robot.execute.simulate_plan`,
so the Diagram builds a structure exactly as `stackitup execute` does.

The station's MultibodyPlant holds one body per block of the structure, which the pipeline knows only once
the grounding loop is over; so :class:`FR3Station` builds the station Diagram
(:func:`stackitup_drake.robot.station.build_station`: plant, implicit-PD arm and hand, inverse-dynamics
feedforward, the plan's trajectories as references) when the plan arrives, and runs it in its own Simulator
within one event, like :class:`StabilityEvaluator` runs the blocks' plant.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.systems.framework import EventStatus, LeafSystem

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.errors import StackitupError
from stackitup_drake.robot import fr3_model as fr3
from stackitup_drake.robot.execute import ExecutionResult, simulate_plan
from stackitup_drake.robot.grasps import Grasp
from stackitup_drake.robot.ik import full_q
from stackitup_drake.robot.order import BuildabilityError, Step, assembly_order
from stackitup_drake.robot.planner import TRAVEL_HEIGHT, Plan, Planner
from stackitup_drake.robot.planning_scene import build_planning_scene
from stackitup_drake.robot.scenario import Scenario
from stackitup_drake.robot.supply import supply_positions
from stackitup_drake.robot.timeline import Timeline, build_timeline
from stackitup_drake.stability.geometry import TABLE, support_contacts, validate_structure
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.stability.sim import rest_positions
from stackitup_drake.systems.design import STAGE_OFFSET, STAGE_PERIOD


@dataclass(frozen=True)
class Assembly:
    """The assembly planner's result: where each block starts and ends, its reachable grasps, and the
    order (with the grasp chosen for each step)."""

    structure: Structure
    supply: np.ndarray  # (N, 3) start centres following structure.blocks
    goals: np.ndarray  # (N, 3) resting centres following structure.blocks
    grasps: list[list[Grasp]]  # per block, its grasps reachable at the supply and at the goal
    steps: list[Step]  # the order: block index and grasp
    travel_height: float  # m, for detours over the top
    rng_state: dict  # the planner's random stream after the grasp checks (the motion planner goes on from it)
    seconds: float

    @property
    def order(self) -> list[int]:
        return [self.structure.blocks[s.index].id for s in self.steps]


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
        start = time.perf_counter()
        planner = Planner(self._scenario, self._library, seed=self._seed)
        validate_structure(structure)
        if not structure.blocks:
            raise BuildabilityError("no_stable_order", [], "the structure has no blocks")
        judge = lp_stability(structure, self._library, validate=False)
        if not judge.stable:
            raise BuildabilityError("unstable", judge.falling,
                                    f"blocks {', '.join(map(str, judge.falling))} would fall (fast judge)")
        goals = rest_positions(structure)
        travel = max(TRAVEL_HEIGHT, float(structure.lo_hi()[1][:, 2].max()) + 0.15)
        supply = supply_positions(structure, self._scenario)
        grasps = planner.reachable_grasps(structure, supply, goals)
        steps = assembly_order(structure, self._library, grasps, planner.base_xy)
        return Assembly(structure, supply, goals, grasps, steps, travel, planner.rng.bit_generator.state,
                        time.perf_counter() - start)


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
        start = time.perf_counter()
        planner = Planner(self._scenario, self._library, seed=self._seed)
        planner.rng.bit_generator.state = assembly.rng_state
        planner.travel_height = assembly.travel_height
        structure, supply, goals = assembly.structure, assembly.supply, assembly.goals
        lo, hi = structure.lo_hi()
        contacts = support_contacts(lo, hi)
        placed: list[int] = []
        q_now = full_q(fr3.Q_READY, fr3.FINGER_POSITION_UPPER)
        plans = []
        for step in assembly.steps:
            t0 = time.perf_counter()
            supports = tuple(
                structure.blocks[j].id for j in contacts.lower[(contacts.upper == step.index) & (contacts.lower != TABLE)]
            )
            bp = planner._plan_block(structure, step, supply, goals, placed, supports, q_now)
            bp.planning_seconds = time.perf_counter() - t0
            plans.append(bp)
            placed.append(step.index)
            q_now = bp.q["retreat"]
            if self._progress is not None:
                self._progress(f"planned block {bp.id} ({len(plans)}/{len(assembly.steps)}) in "
                               f"{bp.planning_seconds:.1f} s")
        scene = build_planning_scene(self._scenario, planner._fixed(structure, supply, goals, placed, None))
        home = planner._segment(scene, "home", [q_now, full_q(fr3.Q_READY, q_now[7])], [])
        plan = Plan(structure, plans, supply, goals, home, assembly.seconds + time.perf_counter() - start)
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
