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
from stackitup_drake.robot.order import BuildabilityError
from stackitup_drake.robot.planner import Plan, Planner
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
        }


class BuildRun:
    """One simulated build: the station (built for the plan's blocks, at their supply poses), the
    PlanFollower driving it and the BuildSupervisor watching it, in one execution Diagram and one
    Simulator. :meth:`advance_to` steps it phase by phase, and at the start of each holds still the blocks
    the phase does not handle (IdleBlocks: locking a body and filtering collisions change the plant's and
    the scene graph's context, which no system of the Diagram may do). ``prepare`` may change the station
    before its contexts exist (add a renderer)."""

    def __init__(self, plan: Plan, scenario: Scenario, library: BlockLibrary | None, *,
                 meshcat: Meshcat | None = None, prepare: Callable[[Station], None] | None = None):
        self.plan = plan
        self.timeline = build_timeline(plan, scenario.hand_controller)
        self.station = build_station(scenario, plan.structure, plan.supply, library, meshcat=meshcat)
        if prepare is not None:
            prepare(self.station)
        self.supervisor = BuildSupervisor(self.station, plan, self.timeline)
        self.diagram = execution_diagram(self.station, PlanFollower(self.timeline.arm, self.timeline.finger),
                                         (self.supervisor,))
        self.simulator = Simulator(self.diagram)
        self.root = self.simulator.get_mutable_context()
        self.standing_start: list | None = None  # the block poses when the finished structure is let go
        self._idle = IdleBlocks(self.station)
        self.simulator.Initialize()

    def advance_to(self, t: float) -> None:
        phases = self.timeline.phases
        while self.root.get_time() < t:
            index = self.supervisor.phase_index(self.root.get_time())
            phase = phases[index]
            self._idle.hold(self.root, in_play(self.plan, phase))
            if phase.name == "settle" and self.standing_start is None:
                self.standing_start = self.poses()
            last = index + 1 == len(phases)
            self.simulator.AdvanceTo(t if last else min(t, phase.t1))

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
) -> tuple[ExecutionResult, Station]:
    """Simulate ``plan`` in the build station; ``progress`` shows a bar on stderr, ``say`` (instead) gets a
    line as each phase starts."""
    structure = plan.structure
    if meshcat is not None:
        meshcat.StartRecording(set_visualizations_while_recording=False)
    run = BuildRun(plan, scenario, library, meshcat=meshcat)
    timeline = run.timeline
    start = time.perf_counter()
    with tqdm(total=round(timeline.duration, 1), unit="sim s", desc="simulating",
              disable=not progress or say is not None,
              bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} sim s [{elapsed}<{remaining}]") as bar:
        for phase in timeline.phases:
            if say is not None:
                what = f"block {phase.block_id}: {phase.name}" if phase.block_id is not None else phase.name
                say(f"robot {phase.t0:.1f} / {timeline.duration:.1f} sim s: {what}")
            run.advance_to(phase.t1)
            bar.set_postfix_str(f"block {phase.block_id} {phase.name}" if phase.block_id is not None else phase.name)
            bar.update(round(phase.t1, 1) - bar.n)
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
    result = ExecutionResult(
        success, stability, blocks, float(simulator.get_context().get_time()), wall, plan.planning_seconds,
        [b.planning_seconds for b in plan.blocks], report.collisions, report.events, plan,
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
) -> ExecutionResult:
    """Plan and simulate the build of DIR/structure.json; write the outputs into DIR atomically. An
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
    result, _ = simulate_plan(plan, scenario, library, meshcat=meshcat, progress=progress, say=say)
    timeline = build_timeline(plan, scenario.hand_controller)
    with staged_output(directory) as stage:
        write_json_atomic(stage / "execution.json", result.to_dict())
        write_json_atomic(stage / "plan.json", plan_to_dict(plan, scenario, timeline))
        write_bytes_atomic(stage / "plan_trajectory.csv", trajectory_csv(timeline).encode("utf-8"))
        if meshcat is not None:
            with optional_output(stage / "replay.html", result.warnings):
                write_bytes_atomic(stage / "replay.html", meshcat.StaticHtml().encode("utf-8"))
    return result
