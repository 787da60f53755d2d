"""The pipeline as a Drake Diagram of LeafSystems: its ports, the loop through state, and runs by a Simulator
that reproduce `stackitup build` and `stackitup execute`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from pydrake.common.value import AbstractValue
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantValueSource

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.design.pipeline import build_from_sketch
from stackitup_drake.cli import main
from stackitup_drake.robot.planner import Planner
from stackitup_drake.robot.scenario import load_scenario
from stackitup_drake.systems import PipelineOptions, build_pipeline
from stackitup_drake.robot.execute import simulate_plan
from stackitup_drake.systems.robot import AssemblyPlanner, MotionPlanner

DATA = Path(__file__).resolve().parent / "data"
SKETCHES = DATA  # the suite's own sketches (../shared/sketches is a benchmark, not a fixture)
LINTEL = SKETCHES / "dev" / "loose_lintel--marker.jpg"  # falls as drawn: one hidden pillar
STACK2 = SKETCHES / "dev" / "stack2--marker.jpg"
QUICK = PipelineOptions(candidates=2, robot=False)


@pytest.fixture(scope="module", autouse=True)
def one_torch_thread():
    """The diffusion sampler is ~20x slower with two threads on a busy 2-core machine."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


@pytest.fixture(scope="module")
def library() -> BlockLibrary:
    return BlockLibrary.load(SKETCHES / "library.json")


def _without_seconds(log: dict) -> list[dict]:
    return [{k: v for k, v in it.items() if k != "seconds"} for it in log["iterations"]]


def test_diagram_has_the_stages_with_named_ports():
    pipeline = build_pipeline()  # the shipped example, with the robot
    d = pipeline.diagram
    names = {d.GetSubsystemByName(n).get_name() for n in (
        "sketch_file", "sketch_to_graph", "diffusion_grounding", "stability_evaluator", "hidden_support_update",
        "structure_finisher", "assembly_planner", "motion_planner")}
    assert len(names) == 8
    ports = {
        "sketch_to_graph": (["sketch_path"], ["sketch", "graph"]),
        "diffusion_grounding": (["request"], ["grounding", "structure"]),
        "stability_evaluator": (["structure"], ["verdict"]),
        "hidden_support_update": (["graph0", "grounding", "verdict"], ["request", "iterations", "run", "done"]),
        "structure_finisher": (["sketch_path", "sketch", "graph0", "run"], ["build", "structure"]),
        "assembly_planner": (["structure"], ["assembly", "order"]),
        "motion_planner": (["assembly"], ["plan", "timeline"]),
    }
    for name, (inputs, outputs) in ports.items():
        s = d.GetSubsystemByName(name)
        assert [s.get_input_port(k).get_name() for k in range(s.num_input_ports())] == inputs, name
        assert [s.get_output_port(k).get_name() for k in range(s.num_output_ports())] == outputs, name
    assert [d.get_output_port(k).get_name() for k in range(d.num_output_ports())] == [
        "iterations", "build", "order", "plan"]
    # The loop closes through state: the updater's request does not depend on its inputs at once, while
    # grounding and judging are direct feedthrough.
    update = d.GetSubsystemByName("hidden_support_update")
    request = update.GetOutputPort("request").get_index()
    assert not any(update.HasDirectFeedthrough(k, request) for k in range(update.num_input_ports()))
    assert update.num_abstract_states() == 1
    assert d.GetSubsystemByName("diffusion_grounding").HasDirectFeedthrough(0, 0)
    assert d.GetSubsystemByName("stability_evaluator").HasDirectFeedthrough(0, 0)


def test_simulator_steps_the_hidden_support_loop_and_matches_build(tmp_path, library):
    pipeline = build_pipeline(LINTEL, library, QUICK)
    simulator = Simulator(pipeline.diagram)
    simulator.Initialize()
    context = simulator.get_context()
    update = pipeline.systems["hidden_support_update"]
    request = update.GetOutputPort("request").Eval(update.GetMyContextFromRoot(context))
    assert request.iteration == 0 and not any(b.hidden for b in request.graph.blocks)  # G0 from the sketch

    simulator.AdvanceTo(1.0)  # iteration 0: the board falls, a hidden pillar goes into G_1
    loop = update.loop(update.GetMyContextFromRoot(context))
    (first,) = loop.iterations
    assert not first.stable and first.added and loop.run is None
    assert loop.request.iteration == 1 and any(b.hidden for b in loop.request.graph.blocks)
    assert loop.request.init_m is not None  # G_1 is grounded from the repaired layout

    result = pipeline.run(simulator)
    assert result.build.sim.stable and result.build.hidden_count >= 1
    reference = build_from_sketch(LINTEL, library, candidates=2)
    assert result.build.to_json() == reference.to_json()
    assert _without_seconds(result.build.log()) == _without_seconds(reference.log())

    written = {p.name for p in result.write(tmp_path, replay=False)}
    assert {"structure.json", "iterations.json", "front_view.png", "view3d.png", "sketch.json"} <= written
    doc = json.loads((tmp_path / "structure.json").read_text())
    assert doc["stable"] is True and any(b["hidden"] for b in doc["blocks"])



def test_ablation_without_hidden_supports_matches_build(library):
    options = PipelineOptions(candidates=2, max_iterations=2, hidden_supports=False, robot=False)
    result = build_pipeline(LINTEL, library, options).run()
    assert not any(b.hidden for b in result.build.structure.blocks)
    reference = build_from_sketch(LINTEL, library, candidates=2, max_iterations=2, hidden_supports=False)
    assert result.build.to_json() == reference.to_json()
    assert _without_seconds(result.build.log()) == _without_seconds(reference.log())

def test_robot_stages_plan_as_the_planner_and_build_one_block():
    lib = BlockLibrary.default()
    size = lib["cube_l"].size
    structure = Structure([Block(0, "cube_l", size, [0.05, -0.05, size[2] / 2])])
    scenario = load_scenario(None)
    builder = DiagramBuilder()
    source = builder.AddNamedSystem("structure", ConstantValueSource(AbstractValue.Make(structure)))
    assembly = builder.AddNamedSystem("assembly_planner", AssemblyPlanner(scenario, lib))
    motion = builder.AddNamedSystem("motion_planner", MotionPlanner(scenario, lib))
    builder.Connect(source.get_output_port(), assembly.get_input_port())
    builder.Connect(assembly.GetOutputPort("assembly"), motion.get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo(1.0)  # one stage per period
    context = simulator.get_context()
    assert assembly.GetOutputPort("order").Eval(assembly.GetMyContextFromRoot(context)) == [0]
    assert motion.GetOutputPort("plan").Eval(motion.GetMyContextFromRoot(context)) is None
    simulator.AdvanceTo(3.0)
    plan = motion.GetOutputPort("plan").Eval(motion.GetMyContextFromRoot(context))
    # The execution Diagram, built from the plan: the station driven by the PlanFollower.
    execution, _station = simulate_plan(plan, scenario, lib, progress=False)
    assert execution.success and execution.final_stability == 1.0 and not execution.collisions

    reference = Planner(scenario, lib, seed=0).plan(structure)
    assert plan.order == reference.order
    (bp,), (ref,) = plan.blocks, reference.blocks
    assert bp.grasp == ref.grasp and set(bp.q) == set(ref.q)
    for name in ref.q:
        np.testing.assert_allclose(bp.q[name], ref.q[name], err_msg=name)


def test_cli_simulate_writes_what_build_writes(tmp_path, library, capsys):
    out = tmp_path / "stack2"
    assert main(["simulate", str(STACK2), "--library", str(SKETCHES / "library.json"), "--out", str(out),
                 "--candidates", "2", "--no-robot", "--no-replay"]) == 0
    printed = capsys.readouterr()
    assert "stable" in printed.out and "stackitup_design" in printed.out and "iteration 0" in printed.err
    doc = json.loads((out / "structure.json").read_text())
    assert doc["stable"] is True and len(doc["blocks"]) == 2 and doc["library"] == library.to_dict()
    assert (out / "iterations.json").is_file() and (out / "graph.svg").is_file()


def test_cli_simulate_bad_sketch_is_one_line(tmp_path, capsys):
    assert main(["simulate", str(tmp_path / "missing.png"), "--out", str(tmp_path / "o"), "--no-robot"]) == 2
    err = capsys.readouterr().err
    assert err.strip().count("\n") == 0 and err.startswith("stackitup simulate: error:")
    assert not (tmp_path / "o" / "structure.json").exists()


def test_snapshot_camera_looks_at_the_build_site_and_strip_captions():
    from stackitup_drake.viz.snapshots import EYE, TARGET, camera_pose, strip

    X = camera_pose()
    forward = X.rotation().matrix()[:, 2]
    direction = np.subtract(TARGET, EYE) / np.linalg.norm(np.subtract(TARGET, EYE))
    np.testing.assert_allclose(forward, direction, atol=1e-12)
    assert X.rotation().matrix()[2, 1] < 0  # image rows go down: world z up
    tiles = [(f"block {k}", np.zeros((30, 40, 3), np.uint8)) for k in range(5)]
    out = strip(tiles, columns=4)
    assert out.shape == (60, 160, 3) and out[:30, :40].any()
