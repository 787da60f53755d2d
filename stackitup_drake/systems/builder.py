"""The pipeline as two Drake Diagrams run back to back: the design Diagram, from the sketch to the planned
robot motions, and the execution Diagram built from its result, the FR3 station driven by the plan.

    pipeline = build_pipeline("my_sketch.png")            # the design Diagram of LeafSystems
    result = pipeline.run()                               # its Simulator, then the execution Diagram's
    result.write("out/my_sketch")                         # what `stackitup build` and `execute` write

The station's MultibodyPlant holds one body per block, which is known only once the design Diagram has run:
so the execution Diagram (robot.execute.BuildRun: the station with its named ports and the PlanFollower) is
built from the plan and simulated in a Simulator of its own, after the design Diagram's, not inside one of
its events.

Systems (named as in the diagram) and their ports::

    sketch_file            ConstantValueSource               -> sketch_path
    sketch_to_graph        sketch_path                       -> sketch, graph
    diffusion_grounding    request                           -> grounding, structure
    stability_evaluator    structure                         -> verdict
    hidden_support_update  graph0, grounding, verdict        -> request, iterations, run, done   (state: G_t)
    structure_finisher     sketch_path, sketch, graph0, run  -> build, structure                 (state)
    assembly_planner       structure                         -> assembly, order                  (state)
    motion_planner         assembly                          -> plan, timeline                   (state)

Exported outputs: iterations, build, order, plan (the last two with the robot only).

Time is pipeline time: the hidden-support update runs every STAGE_PERIOD (1 s, at t = 0.5, 1.5, ...) -
one forward-backward iteration per second, so ``AdvanceTo(k)`` has made k iterations - and each later stage
latches its result one period after its input appears. A monitor ends the run when the last stage is done.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import ConstantValueSource

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.defaults import CANDIDATES, MAX_ITERATIONS
from stackitup_drake.design.loop import Iteration
from stackitup_drake.design.pipeline import BuildResult, describe_iteration
from stackitup_drake.diffusion.sampler import RelationModels
from stackitup_drake.errors import StackitupError
from stackitup_drake.systems.design import (
    STAGE_PERIOD,
    DiffusionGrounding,
    HiddenSupportUpdate,
    SketchToGraph,
    StabilityEvaluator,
    StructureFinisher,
)

MAX_PIPELINE_TIME = 60.0  # s of pipeline time: far more than the stages ever need


@dataclass
class PipelineOptions:
    """The settings of `stackitup build` and `stackitup execute`."""

    seed: int = 0
    candidates: int = CANDIDATES
    max_iterations: int = MAX_ITERATIONS
    hidden_supports: bool = True
    robot: bool = True  # plan and simulate the FR3 build; False stops at the structure
    scenario: str | Path | None = None  # station scenario YAML (default: models/fr3/build_station.scenario.yaml)
    robot_seed: int = 0  # the IK random restarts' seed (`stackitup execute --seed`)
    weights: str | Path | None = None  # trained relation models (default: the package's)


@dataclass
class PipelineResult:
    build: BuildResult
    execution: object | None = None  # robot.execute.ExecutionResult
    plan: object | None = None  # robot.planner.Plan
    timeline: object | None = None  # robot.timeline.Timeline
    meshcat: Meshcat | None = None
    scenario: object | None = None  # robot.scenario.Scenario the station used
    pipeline_time: float = 0.0  # s of simulated pipeline time
    seconds: float = 0.0  # wall clock
    warnings: list[str] = field(default_factory=list)  # the optional outputs the last write() could not write

    def write(self, out_dir: str | Path, replay: bool = True) -> list[Path]:
        """Write what `stackitup build` writes, and with the robot what `stackitup execute` adds
        (execution.json, plan.json, plan_trajectory.csv, replay.html), into ``out_dir`` atomically. A
        picture or replay that fails is left out and named in ``warnings`` (BuildResult.write)."""
        from stackitup_drake.io import optional_output, staged_output, write_bytes_atomic, write_json_atomic
        from stackitup_drake.robot.export import plan_to_dict, trajectory_csv
        from stackitup_drake.robot.scenario import load_scenario

        out_dir = Path(out_dir)
        written = self.build.write(out_dir, replay=replay)
        self.warnings = list(self.build.warnings)
        if self.execution is None:
            return written
        scenario = self.scenario if self.scenario is not None else load_scenario(None)
        with staged_output(out_dir) as stage:
            write_json_atomic(stage / "execution.json", self.execution.to_dict())
            write_json_atomic(stage / "plan.json", plan_to_dict(self.plan, scenario, self.timeline))
            write_bytes_atomic(stage / "plan_trajectory.csv", trajectory_csv(self.timeline).encode("utf-8"))
            if replay and self.meshcat is not None:
                with optional_output(stage / "replay.html", self.warnings):
                    write_bytes_atomic(stage / "replay.html", self.meshcat.StaticHtml().encode("utf-8"))
            names = sorted(p.name for p in stage.iterdir())
        return sorted(set(written) | {out_dir / n for n in names})


@dataclass
class Pipeline:
    diagram: Diagram
    systems: dict[str, LeafSystem]
    options: PipelineOptions
    scenario: object | None = None  # robot.scenario.Scenario
    meshcat: Meshcat | None = None
    last_stage: str = "motion_planner"
    library: BlockLibrary | None = None
    say: Callable[[str], None] = field(default=lambda _msg: None, repr=False)
    _done: Callable | None = field(default=None, repr=False)

    def port(self, name: str):
        return self.diagram.GetOutputPort(name)

    def create_simulator(self) -> Simulator:
        """A Simulator of the diagram whose monitor stops it when the last stage is done."""
        simulator = Simulator(self.diagram)
        last = self.systems[self.last_stage]

        def monitor(root_context) -> EventStatus:
            if last.result(last.GetMyContextFromRoot(root_context)) is not None:
                return EventStatus.ReachedTermination(last, "the pipeline is done")
            return EventStatus.Succeeded()

        simulator.set_monitor(monitor)
        return simulator

    def run(self, simulator: Simulator | None = None) -> PipelineResult:
        """Run the design Diagram's Simulator from the sketch to the structure and, with the robot, its plan;
        then build the execution Diagram from the plan and simulate the FR3 building the structure."""
        start = time.perf_counter()
        simulator = simulator or self.create_simulator()
        if self.meshcat is not None:
            self.meshcat.Delete()
        simulator.AdvanceTo(MAX_PIPELINE_TIME)
        context = simulator.get_context()
        build = self.port("build").Eval(context)
        if build is None:
            raise StackitupError(f"the pipeline did not finish within {MAX_PIPELINE_TIME:.0f} s of pipeline time")
        result = PipelineResult(build, meshcat=self.meshcat, scenario=self.scenario, pipeline_time=context.get_time())
        if self.options.robot:
            from stackitup_drake.robot.execute import simulate_plan

            result.plan = self.port("plan").Eval(context)
            result.timeline = self.systems["motion_planner"].result(
                self.systems["motion_planner"].GetMyContextFromRoot(context))[1]
            plan = result.plan
            self.say(f"simulating the FR3 building {len(plan.blocks)} blocks ({result.timeline.duration:.1f} s of "
                     "robot time) in the execution Diagram ...")
            result.execution, _station = simulate_plan(plan, self.scenario, self.library, meshcat=self.meshcat,
                                                       progress=False)
            ex = result.execution
            self.say(f"{'built' if ex.success else 'FAILED to build'} in {ex.wall_time_s:.1f} s "
                     f"({ex.sim_time_s / max(ex.wall_time_s, 1e-9):.2f}x real time)")
        result.seconds = time.perf_counter() - start
        return result


def build_pipeline(
    sketch: str | Path | None = None,
    library: BlockLibrary | None = None,
    options: PipelineOptions | None = None,
    *,
    models: RelationModels | None = None,
    meshcat: Meshcat | None = None,
    progress: Callable[[str], None] | None = None,
) -> Pipeline:
    """The design Diagram from ``sketch`` (default: the shipped example) to its structure and, with the robot,
    the planned motions; :meth:`Pipeline.run` then simulates the FR3 building it."""
    from stackitup_drake.api import example_sketch_path

    options = options or PipelineOptions()
    library = library or BlockLibrary.default()
    path = example_sketch_path() if sketch is None else Path(sketch)
    models = models or RelationModels(options.weights)
    say = progress or (lambda _msg: None)

    def on_iteration(step: Iteration) -> None:
        say(describe_iteration(step))

    builder = DiagramBuilder()
    add = builder.AddNamedSystem
    source = add("sketch_file", ConstantValueSource(AbstractValue.Make(str(path))))
    to_graph = add("sketch_to_graph", SketchToGraph(library))
    grounding = add("diffusion_grounding", DiffusionGrounding(library, models, options.candidates))
    judge = add("stability_evaluator", StabilityEvaluator(library))
    update = add("hidden_support_update", HiddenSupportUpdate(
        library, models.available(), seed=options.seed, max_iterations=options.max_iterations,
        hidden_supports=options.hidden_supports, progress=on_iteration))
    finisher = add("structure_finisher", StructureFinisher(
        library, seed=options.seed, hidden_supports=options.hidden_supports, progress=say))
    connect = builder.Connect
    connect(source.get_output_port(), to_graph.GetInputPort("sketch_path"))
    connect(to_graph.GetOutputPort("graph"), update.GetInputPort("graph0"))
    connect(update.GetOutputPort("request"), grounding.GetInputPort("request"))
    connect(grounding.GetOutputPort("structure"), judge.GetInputPort("structure"))
    connect(grounding.GetOutputPort("grounding"), update.GetInputPort("grounding"))
    connect(judge.GetOutputPort("verdict"), update.GetInputPort("verdict"))
    connect(source.get_output_port(), finisher.GetInputPort("sketch_path"))
    connect(to_graph.GetOutputPort("sketch"), finisher.GetInputPort("sketch"))
    connect(to_graph.GetOutputPort("graph"), finisher.GetInputPort("graph0"))
    connect(update.GetOutputPort("run"), finisher.GetInputPort("run"))
    builder.ExportOutput(update.GetOutputPort("iterations"), "iterations")
    builder.ExportOutput(finisher.GetOutputPort("build"), "build")
    systems = {s.get_name(): s for s in (to_graph, grounding, judge, update, finisher)}

    scenario = None
    if options.robot:
        from stackitup_drake.robot.scenario import load_scenario
        from stackitup_drake.systems.robot import AssemblyPlanner, MotionPlanner

        scenario = load_scenario(options.scenario)
        assembly = add("assembly_planner", AssemblyPlanner(scenario, library, options.robot_seed))
        motion = add("motion_planner", MotionPlanner(scenario, library, options.robot_seed, progress=say))
        connect(finisher.GetOutputPort("structure"), assembly.GetInputPort("structure"))
        connect(assembly.GetOutputPort("assembly"), motion.GetInputPort("assembly"))
        builder.ExportOutput(assembly.GetOutputPort("order"), "order")
        builder.ExportOutput(motion.GetOutputPort("plan"), "plan")
        systems.update({s.get_name(): s for s in (assembly, motion)})

    diagram = builder.Build()
    diagram.set_name("stackitup_pipeline" if options.robot else "stackitup_design")
    return Pipeline(diagram, systems, options, scenario, meshcat,
                    "motion_planner" if options.robot else "structure_finisher", library, say)



__all__ = ["STAGE_PERIOD", "Pipeline", "PipelineOptions", "PipelineResult", "build_pipeline"]
