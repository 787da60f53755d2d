"""``stackitup execute DIR``: plan, then simulate the FR3 building DIR/structure.json, and judge the result.

Success: every block within 5 mm and 3 degrees of its goal, the finished structure standing (no block
moves while it stands alone for timeline.SETTLE_TIME), and no collision (BuildSupervisor): no contact
between the robot and any block other than the one it is handling, nor between the carried block and
any other before it is set down. Writes DIR/execution.json, the exported plan (plan.json,
plan_trajectory.csv) and a self-contained Meshcat replay (replay.html).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from tqdm import tqdm

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.errors import StackitupError
from stackitup_drake.io import optional_output, read_json, staged_output, write_bytes_atomic, write_json_atomic
from stackitup_drake.robot.export import plan_to_dict, trajectory_csv
from stackitup_drake.robot.faults import Faults
from stackitup_drake.robot.order import BuildabilityError
from stackitup_drake.robot.pick_and_place import CONTROL_PERIOD, Course, PickAndPlace
from stackitup_drake.robot.planner import TRAVEL_HEIGHT, Plan, Planner
from stackitup_drake.robot.scenario import Scenario, load_scenario
from stackitup_drake.robot.station import IdleBlocks, PlanFollower, Station, build_station, execution_diagram
from stackitup_drake.robot.supervisor import (
    ANGLE_TOL_DEG,
    POSITION_TOL,
    BuildSupervisor,
    Collision,
    Event,
    SupervisorReport,
    goal_error,
    rotation_angle,
)
from stackitup_drake.robot.timeline import Phase, build_timeline
from stackitup_drake.stability.sim import DEFAULT_SETTINGS

_SETTING_DOWN = ("descent", "release", "retreat")  # phases that load the blocks under the handled one


@dataclass
class ExecutionResult:
    success: bool
    final_stability: float
    blocks: list[dict]
    sim_time_s: float
    wall_time_s: float
    planning_time_s: float
    planning_time_per_block_s: list[float]
    collisions: list[Collision] = field(default_factory=list)
    events: list[Event] = field(default_factory=list)  # the supervisor's: grasps and placements
    plan: Plan | None = None
    warnings: list[str] = field(default_factory=list)  # the optional outputs (the replay) not written
    replans: list[dict] = field(default_factory=list)  # the closed-loop controller's: time, block, reason
    failures: list[dict] = field(default_factory=list)  # the blocks it gave up on, with the reason
    closed_loop: bool = True
    faults: Faults | None = None

    def to_dict(self) -> dict:
        return {
            "success": self.success,
            "final_stability": self.final_stability,
            "blocks": self.blocks,
            "sim_time_s": round(self.sim_time_s, 3),
            "wall_time_s": round(self.wall_time_s, 3),
            "real_time_factor": round(self.sim_time_s / max(self.wall_time_s, 1e-9), 3),
            "planning_time_s": round(self.planning_time_s, 3),
            "planning_time_per_block_s": [round(t, 3) for t in self.planning_time_per_block_s],
            "order": self.plan.order if self.plan is not None else [],
            "collisions": [c.__dict__ for c in self.collisions[:20]],
            "n_collisions": len(self.collisions),
            "events": [e.to_dict() for e in self.events],
            "controller": "pick_and_place (closed loop)" if self.closed_loop else "plan_follower (open loop)",
            "replans": self.replans,
            "failures": self.failures,
            **({"faults": {**self.faults.to_dict(), "pushed_block": self.faults.pushed_block(self.plan)}}
               if self.faults is not None and self.faults.any and self.plan is not None else {}),
        }


class BuildRun:
    """One simulated build: the station (built for the plan's blocks, at their supply poses), a controller
    driving it (the closed-loop PickAndPlace, or with ``closed_loop=False`` the open-loop PlanFollower) and
    the BuildSupervisor watching it, in one execution Diagram and one Simulator. :meth:`advance_to` steps
    it phase by phase (the controller's ``phase``), and at the start of each holds still the blocks the
    phase does not handle (IdleBlocks: locking a body and filtering collisions change the plant's and the
    scene graph's context, which no system of the Diagram may do). ``faults`` disturbs the build
    (faults.py); ``prepare`` may change the station before its contexts exist (add a renderer)."""

    def __init__(self, plan: Plan, scenario: Scenario, library: BlockLibrary | None, *,
                 meshcat: Meshcat | None = None, prepare: Callable[[Station], None] | None = None,
                 closed_loop: bool = True, faults: Faults | None = None, seed: int = 0):
        self.plan = plan
        self.faults = faults or Faults()
        self.timeline = build_timeline(plan, scenario.hand_controller)
        start, yaws = self.faults.start_poses(plan)
        self.station = build_station(self.faults.scenario(scenario), plan.structure, start, library, meshcat=meshcat,
                                     start_yaws=yaws)
        if prepare is not None:
            prepare(self.station)
        self.supervisor = BuildSupervisor(self.station, plan)
        if closed_loop:
            planner = Planner(scenario, library, seed=seed)
            planner.travel_height = max(TRAVEL_HEIGHT, float(plan.structure.lo_hi()[1][:, 2].max()) + 0.15)
            self.controller = PickAndPlace(self.station, plan, self.timeline, planner, scenario.hand_controller)
        else:
            self.controller = PlanFollower(self.timeline)
        self._pusher = pusher = self.faults.pusher(self.station, plan)
        watchers = (self.supervisor,) if pusher is None else (self.supervisor, pusher)
        self.diagram = execution_diagram(self.station, self.controller, watchers)
        self.simulator = Simulator(self.diagram)
        self.root = self.simulator.get_mutable_context()
        self.standing_start: list | None = None  # the block poses when the finished structure is let go
        self._idle = IdleBlocks(self.station)
        self._phase = self.diagram.GetOutputPort("phase")
        self.simulator.Initialize()

    def phase(self) -> Phase:
        """The controller's phase now."""
        return self._phase.Eval(self.root)

    @property
    def finished(self) -> bool:
        if isinstance(self.controller, PickAndPlace):
            return self.course().finished
        return self.root.get_time() >= self.timeline.duration - 1e-9

    def course(self) -> Course | None:
        """The closed-loop controller's course (its re-plans and failures); None for the PlanFollower."""
        if not isinstance(self.controller, PickAndPlace):
            return None
        return self.controller.course(self.controller.GetMyContextFromRoot(self.root))

    def advance_to(self, t: float) -> None:
        while self.root.get_time() < t - 1e-12 and not (self.finished and self.root.get_time() > 0):
            now = self.root.get_time()
            phase = self.phase()
            play = in_play(self.plan, phase)
            if self._pusher is not None and play is not None:
                play = play | self._pusher.moves(phase)
            self._idle.hold(self.root, play)
            if phase.name == "settle" and self.standing_start is None:
                self.standing_start = self.poses()
            # to the phase's end; past it (the last phase, or a closed-loop check due), one control period on
            end = phase.t1 if phase.t1 > now + 1e-9 else now + CONTROL_PERIOD
            self.simulator.AdvanceTo(min(t, end))

    def report(self) -> SupervisorReport:
        return self.supervisor.report(self.supervisor.GetMyContextFromRoot(self.root))

    def poses(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(position, rotation matrix) of every block, in structure order."""
        plant = self.station.plant
        context = plant.GetMyContextFromRoot(self.root)
        out = []
        for block in self.plan.structure.blocks:
            X = plant.EvalBodyPoseInWorld(context, self.station.blocks[block.id])
            out.append((X.translation().copy(), X.rotation().matrix().copy()))
        return out


def simulate_plan(
    plan: Plan,
    scenario: Scenario,
    library: BlockLibrary | None,
    *,
    meshcat: Meshcat | None = None,
    progress: bool = True,
    say: Callable[[str], None] | None = None,
    closed_loop: bool = True,
    faults: Faults | None = None,
    seed: int = 0,
) -> tuple[ExecutionResult, Station]:
    """Simulate ``plan`` in the build station, driven by the closed-loop PickAndPlace (``closed_loop``;
    its re-plans seeded by ``seed``) or the open-loop PlanFollower; ``faults`` disturbs it. ``progress``
    shows a bar on stderr, ``say`` (instead) gets a line as each phase starts."""
    structure = plan.structure
    if meshcat is not None:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    run = BuildRun(plan, scenario, library, meshcat=meshcat, closed_loop=closed_loop, faults=faults, seed=seed)
    timeline = run.timeline
    start = time.perf_counter()
    with tqdm(total=round(timeline.duration, 1), unit="sim s", desc="simulating",
              disable=not progress or say is not None,
              bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]") as bar:
        while not run.finished:
            phase = run.phase()
            what = f"block {phase.block_id} {phase.name}" if phase.block_id is not None else phase.name
            if say is not None:
                say(f"robot {run.root.get_time():.1f} sim s: {what}")
            bar.set_postfix_str(what)
            run.advance_to(max(phase.t1, run.root.get_time() + CONTROL_PERIOD))
            bar.update(round(run.root.get_time(), 1) - bar.n)
    wall = time.perf_counter() - start
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()

    final, standing_start, report, simulator = run.poses(), run.standing_start, run.report(), run.simulator
    blocks = []
    within = []
    for k, block in enumerate(structure.blocks):
        p, R = final[k]
        error, angle = goal_error(p, R, plan.goals[k])
        blocks.append({"id": block.id, "position_error_m": round(error, 5), "angle_error_deg": round(angle, 3)})
        within.append(error <= POSITION_TOL and angle <= ANGLE_TOL_DEG)
    stayed = [
        np.linalg.norm(final[k][0] - standing_start[k][0]) < DEFAULT_SETTINGS.move_tol
        and rotation_angle(final[k][1], standing_start[k][1]) < DEFAULT_SETTINGS.turn_tol
        for k in range(len(structure))
    ]
    stability = float(np.mean(stayed))
    success = all(within) and stability == 1.0 and not report.collisions
    course = run.course()
    failures = [] if course is None else course.failures
    success = success and not failures
    result = ExecutionResult(
        success, stability, blocks, float(simulator.get_context().get_time()), wall, plan.planning_seconds,
        [b.planning_seconds for b in plan.blocks], report.collisions, report.events, plan,
        replans=[] if course is None else course.replans, failures=failures, closed_loop=course is not None,
        faults=run.faults,
    )
    return result, run.station


class _PlannedBlocks:
    """Planner.plan's progress counter where progress goes to ``say`` as lines instead of a bar."""

    def __init__(self, total: int, say: Callable[[str], None]):
        self.n, self.total, self.say = 0, total, say

    def update(self, n: int = 1) -> None:
        self.n += n
        self.say(f"planned {self.n} of {self.total} blocks")

    def close(self) -> None:
        pass


def in_play(plan: Plan, phase: Phase) -> set[int] | None:
    """The blocks that may move in ``phase``: the block it handles, and from its descent on the placed
    blocks it is set down on or lowered in between; None (every block) outside a block's cycle, as in the
    final settle that judges the finished structure."""
    if phase.block_id is None:
        return None
    if phase.name not in _SETTING_DOWN:
        return {phase.block_id}
    bp = next(b for b in plan.blocks if b.id == phase.block_id)
    return {phase.block_id, *bp.supports, *bp.slot_walls}


def execute_dir(
    directory: str | Path,
    library: BlockLibrary | None = None,
    scenario_path: str | Path | None = None,
    *,
    html: bool = True,
    progress: bool = True,
    seed: int = 0,
    say: Callable[[str], None] | None = None,
    closed_loop: bool = True,
    faults: Faults | None = None,
) -> ExecutionResult:
    """Plan and simulate the build of DIR/structure.json (closed loop: PickAndPlace; else open loop), with
    ``faults`` injected where given; write the outputs into DIR atomically. An
    unbuildable structure raises StackitupError with the reason and the blocks concerned. The library
    defaults to the one structure.json names (as `stackitup build` writes it), else the shipped one.
    ``progress`` shows bars on stderr; ``say``, where given, gets progress lines instead."""
    directory = Path(directory)
    path = directory / "structure.json"
    if not path.is_file():
        raise StackitupError(f"{path}: no such file (run `stackitup build` first, or write one)")
    if library is None:
        doc = read_json(path, StackitupError)
        embedded = doc.get("library") if isinstance(doc, dict) else None
        library = BlockLibrary.from_dict(embedded, source=f"{path}: library") if embedded else BlockLibrary.default()
    structure = Structure.load(path, library)
    scenario = load_scenario(scenario_path)
    planner = Planner(scenario, library, seed=seed)
    bar = (_PlannedBlocks(len(structure), say) if say is not None
           else tqdm(total=len(structure), unit="block", desc="planning", disable=not progress))
    try:
        plan = planner.plan(structure, progress=bar)
    except BuildabilityError as exc:
        raise StackitupError(str(exc)) from None
    finally:
        bar.close()
    meshcat = Meshcat() if html else None
    result, _ = simulate_plan(plan, scenario, library, meshcat=meshcat, progress=progress, say=say,
                              closed_loop=closed_loop, faults=faults, seed=seed)
    timeline = build_timeline(plan, scenario.hand_controller)
    with staged_output(directory) as stage:
        write_json_atomic(stage / "execution.json", result.to_dict())
        write_json_atomic(stage / "plan.json", plan_to_dict(plan, scenario, timeline))
        write_bytes_atomic(stage / "plan_trajectory.csv", trajectory_csv(timeline).encode("utf-8"))
        if meshcat is not None:
            with optional_output(stage / "replay.html", result.warnings):
                write_bytes_atomic(stage / "replay.html", meshcat.StaticHtml().encode("utf-8"))
    return result
