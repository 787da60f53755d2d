"""End to end: `stackitup execute DIR` plans and simulates the FR3 building a one-block structure."""

from __future__ import annotations

import json

import pytest
from pydrake.math import RigidTransform

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.cli import main
from stackitup_drake.robot import fr3_model as fr3
from stackitup_drake.robot.execute import BuildRun, in_play
from stackitup_drake.robot.planner import Planner
from stackitup_drake.robot.scenario import load_scenario
from stackitup_drake.robot.station import IdleBlocks
from stackitup_drake.robot.supervisor import BuildSupervisor
from stackitup_drake.robot.timeline import Phase

LIB = BlockLibrary.default()


def write_structure(folder, blocks):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "structure.json").write_text(json.dumps(Structure(blocks).to_dict()))


def test_execute_one_block(tmp_path, capsys):
    size = LIB["cube_l"].size
    write_structure(tmp_path, [Block(0, "cube_l", size, [0.05, -0.05, size[2] / 2])])
    assert main(["execute", str(tmp_path)]) == 0
    assert "built 1 blocks" in capsys.readouterr().out
    result = json.loads((tmp_path / "execution.json").read_text())
    assert result["success"] is True and result["final_stability"] == 1.0
    assert set(result) >= {"success", "final_stability", "blocks", "sim_time_s", "wall_time_s"}
    (b,) = result["blocks"]
    assert b["id"] == 0 and b["position_error_m"] < 0.005 and b["angle_error_deg"] < 3.0
    assert result["sim_time_s"] > 5.0 and result["n_collisions"] == 0
    # The supervisor saw the fingers close on the block, then the block left on its goal.
    assert [e["event"] for e in result["events"]] == ["grasped", "placed"]
    grasped, placed = result["events"]
    assert grasped["block"] == placed["block"] == 0 and grasped["time"] < placed["time"]
    assert abs(grasped["finger_mm"] - grasped["half_width_mm"]) < 2.0 and placed["position_error_mm"] < 5.0

    plan = json.loads((tmp_path / "plan.json").read_text())
    (entry,) = plan["blocks"]
    goal = entry["goal_pose"]
    assert [row[:3] for row in goal[:3]] == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    assert goal[0][3] == pytest.approx(0.05) and goal[2][3] == pytest.approx(0.025)
    assert set(entry["tcp_poses"]) == set(entry["joint_positions"])
    rows = (tmp_path / "plan_trajectory.csv").read_text().splitlines()
    assert rows[0].split(",")[:2] == ["t", "q1"] and len(rows) > 100
    html = (tmp_path / "replay.html").read_text()
    assert "<html" in html.lower() and len(html) > 10_000


def test_unbuildable_structure_is_a_clear_error(tmp_path, capsys):
    size = LIB["cube_l"].size
    write_structure(tmp_path, [Block(0, "cube_l", size, [0.0, -0.9, size[2] / 2])])
    assert main(["execute", str(tmp_path), "--no-html"]) == 2
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]  # after the progress bar
    assert last.startswith("stackitup execute: error:") and "out of reach" in last and "blocks 0" in last
    assert not (tmp_path / "execution.json").exists()


def test_missing_structure_is_a_clear_error(tmp_path, capsys):
    assert main(["execute", str(tmp_path / "nothing")]) == 2
    assert "structure.json" in capsys.readouterr().err


def test_supervisor_catches_the_arm_and_the_carried_block():
    def block(i, kind, x, z):
        size = LIB[kind].size
        return Block(i, kind, size, [x, 0.0, z + size[2] / 2])

    bridge = Structure([block(0, "column", -0.05, 0.0), block(1, "column", 0.05, 0.0), block(2, "bar", 0.0, 0.10)])
    scenario = load_scenario()
    plan = Planner(scenario, LIB, seed=0).plan(bridge)
    run = BuildRun(plan, scenario, LIB)
    station, simulator, root = run.station, run.simulator, run.root
    supervisor = run.supervisor
    plant = station.plant
    context = plant.GetMyMutableContextFromRoot(root)
    plant.SetPositions(context, station.arm, fr3.Q_READY)

    def put(block_id, position):
        plant.SetFreeBodyPose(context, station.blocks[block_id], RigidTransform(position))

    def found(phase):
        # The plant's contact results are those of its last step (sampled output ports): take one.
        simulator.AdvanceTo(root.get_time() + plant.time_step())
        results = station.diagram.GetOutputPort("contact_results").Eval(station.diagram.GetMyContextFromRoot(root))
        return {(c.body, c.block_id) for c in supervisor.unwanted_contacts(results, phase, root.get_time())}

    # Column 0 in the hand: a collision unless column 0 is the block being handled.
    tcp = plant.CalcRelativeTransform(context, plant.world_frame(), plant.GetFrameByName(fr3.TCP_FRAME)).translation()
    put(0, tcp + [0.0, 0.0, 0.03])
    hits = found(Phase("transit", 1, 0.0, 1.0))
    assert hits and {block_id for _, block_id in hits} == {0} and all(body.startswith("fr3_") for body, _ in hits)
    put(0, tcp + [0.0, 0.0, 0.03])
    assert not found(Phase("approach", 0, 0.0, 1.0))

    # The bar (block 2, on both columns) pressed into column 1 in the air; set down onto it, it may touch it.
    put(0, plan.supply[0])

    def bar_into_column():
        put(2, [0.3, 0.0, 0.2])
        put(1, [0.3, 0.0, 0.2 - 0.03 / 2 - 0.1 / 2 + 0.002])

    for phase, expected in (("transport", {("carried block 2", 1)}), ("descent", set()), ("retreat", set())):
        bar_into_column()
        assert found(Phase(phase, 2, 0.0, 1.0)) == expected, phase
    bar_into_column()
    assert found(Phase("transport", 0, 0.0, 1.0)) == set()  # neither block is in the hand

    # Column 0 lowered against column 1: a collision, unless it goes into a slot walled by column 1.
    def columns_pressed():
        put(2, plan.supply[2])
        put(0, [0.3, 0.0, 0.2])
        put(1, [0.3 + 0.03 - 0.002, 0.0, 0.2])

    columns_pressed()
    assert found(Phase("descent", 0, 0.0, 1.0)) == {("carried block 0", 1)}
    next(bp for bp in plan.blocks if bp.id == 0).slot_walls = (1,)
    supervisor = BuildSupervisor(station, plan)
    columns_pressed()
    assert found(Phase("descent", 0, 0.0, 1.0)) == set()


def test_idle_blocks_hold_still_until_in_play():
    """A block held idle in mid-air stays there, contacts among idle blocks and the table are not computed,
    and released into play it falls."""
    blocks = [Block(i, "cube_l", LIB["cube_l"].size, [x, -0.05, 0.025]) for i, x in enumerate((-0.1, 0.1))]
    structure = Structure(blocks)
    scenario = load_scenario()
    plan = Planner(scenario, LIB, seed=0).plan(structure)
    run = BuildRun(plan, scenario, LIB)
    station, simulator, root = run.station, run.simulator, run.root
    plant = station.plant
    context = plant.GetMyMutableContextFromRoot(root)
    plant.SetFreeBodyPose(context, station.blocks[1], RigidTransform([0.3, -0.3, 0.2]))
    idle = IdleBlocks(station)

    def height(block_id):
        return plant.EvalBodyPoseInWorld(context, station.blocks[block_id]).translation()[2]

    def contact_pairs():
        results = plant.get_contact_results_output_port().Eval(context)
        return results.num_hydroelastic_contacts() + results.num_point_pair_contacts()

    idle.hold(root, {0})
    simulator.AdvanceTo(0.2)
    assert height(1) == pytest.approx(0.2, abs=1e-9)  # idle: held where it is
    assert contact_pairs() == 1  # block 0 on the table; block 1 in the air
    idle.hold(root, set())
    simulator.AdvanceTo(0.3)
    assert contact_pairs() == 0  # both idle: not even block 0 on the table is computed
    idle.hold(root, None)
    simulator.AdvanceTo(0.5)
    assert height(1) < 0.2 - 0.05  # in play: it falls
    assert height(0) == pytest.approx(0.025, abs=5e-4) and contact_pairs() >= 1


def test_only_the_handled_block_is_in_play_until_it_is_set_down():
    bridge = Structure([Block(0, "column", LIB["column"].size, [-0.05, 0.0, 0.05]),
                        Block(1, "column", LIB["column"].size, [0.05, 0.0, 0.05]),
                        Block(2, "bar", LIB["bar"].size, [0.0, 0.0, 0.1 + LIB["bar"].size[2] / 2])])
    plan = Planner(load_scenario(), LIB, seed=0).plan(bridge)
    assert in_play(plan, Phase("transport", 2, 0.0, 1.0)) == {2}
    assert in_play(plan, Phase("descent", 2, 0.0, 1.0)) == {0, 1, 2}
    assert in_play(plan, Phase("settle", None, 0.0, 1.0)) is None


def test_supervisor_reports_a_missed_grasp_and_a_block_off_its_goal():
    """The block is not where the plan picks it up: the fingers close on nothing, and the block is
    reported off its goal when the arm retreats."""
    size = LIB["cube_l"].size
    structure = Structure([Block(0, "cube_l", size, [0.05, -0.05, size[2] / 2])])
    scenario = load_scenario()
    plan = Planner(scenario, LIB, seed=0).plan(structure)
    run = BuildRun(plan, scenario, LIB, closed_loop=False)  # open loop: nothing finds the block
    context = run.station.plant.GetMyMutableContextFromRoot(run.root)
    run.station.plant.SetFreeBodyPose(context, run.station.blocks[0], RigidTransform([0.0, -0.6, size[2] / 2]))
    run.advance_to(run.timeline.duration)
    events = run.report().events
    assert [e.kind for e in events] == ["missed_grasp", "off_goal"], events
    assert events[0].detail["finger_mm"] < events[0].detail["half_width_mm"] - 2.0
    assert events[1].detail["position_error_mm"] > 500


def test_pick_and_place_picks_a_block_where_it_lies_and_recovers_a_pushed_one():
    """Both blocks start 5 mm off and turned 5 degrees from where the plan picks them, and once the first
    stands it is shoved (twice its sliding friction for 0.1 s): the closed-loop controller plans each pick
    again from where the block lies, sees the shoved block off its goal at the end of the next transit
    and places it again; everything ends within tolerance. The open-loop follower, on the same disturbances, leaves the
    shoved block where the shove left it."""
    from stackitup_drake.robot.execute import simulate_plan
    from stackitup_drake.robot.faults import Faults

    size = LIB["cube_l"].size
    structure = Structure([Block(0, "cube_l", size, [-0.04, -0.05, size[2] / 2]),
                           Block(1, "cube_l", size, [0.04, -0.05, size[2] / 2])])
    scenario = load_scenario()
    plan = Planner(scenario, LIB, seed=0).plan(structure)
    faults = Faults(supply_offset=0.005, supply_yaw_deg=5.0, push=2.0, seed=3)
    result, _ = simulate_plan(plan, scenario, LIB, progress=False, faults=faults)
    reasons = [r["reason"] for r in result.replans]
    assert sum(r.startswith("lies 5.0 mm and 5.0 deg") for r in reasons) == 2, reasons
    again = [r for r in result.replans if r["reason"].startswith("pushed off its goal")]
    assert len(again) == 1 and again[0]["block"] == plan.order[0] and again[0]["failed_attempts"] == 1, reasons
    assert result.success and not result.failures, (result.blocks, result.failures)
    assert all(b["position_error_m"] < 0.005 and b["angle_error_deg"] < 3.0 for b in result.blocks)
    assert result.to_dict()["faults"]["push_times_friction"] == 2.0 and result.to_dict()["replans"] == result.replans

    open_loop, _ = simulate_plan(plan, scenario, LIB, progress=False, faults=faults, closed_loop=False)
    first = next(b for b in open_loop.blocks if b["id"] == plan.order[0])
    assert not open_loop.success and first["position_error_m"] > 0.005 and not open_loop.replans


def test_pick_and_place_gives_up_on_a_block_it_cannot_pick_and_says_why():
    """A block lies on its side, out of its supply slot: the controller cannot pick it top-down and
    reports it failed, with the reason, instead of grasping at air."""
    size = LIB["column"].size
    structure = Structure([Block(0, "column", size, [0.05, -0.05, size[2] / 2])])
    scenario = load_scenario()
    plan = Planner(scenario, LIB, seed=0).plan(structure)
    run = BuildRun(plan, scenario, LIB)
    context = run.station.plant.GetMyMutableContextFromRoot(run.root)
    from pydrake.math import RotationMatrix

    lying = RigidTransform(RotationMatrix.MakeXRotation(1.5708), [*plan.supply[0][:2], size[1] / 2])
    run.station.plant.SetFreeBodyPose(context, run.station.blocks[0], lying)
    while not run.finished:
        run.advance_to(run.root.get_time() + 1.0)
    course = run.course()
    assert len(course.failures) == 1 and course.failures[0]["block"] == 0
    assert "tilted" in course.failures[0]["reason"] and "picked top-down" in course.failures[0]["reason"]
    assert run.report().events == [] and run.root.get_time() < 6.0  # no grasp tried: straight home


def test_blocks_thinner_than_the_pads_are_held_low_and_built(tmp_path):
    """An 11 mm cube on a 12 mm slab: blocks thinner than the finger pads (18.5 mm) are held with the pads
    ending just above what lies under them, and the arm builds the stack within tolerance."""
    from stackitup_drake.robot.execute import execute_dir
    from stackitup_drake.robot.grasps import MIN_GRASP_HEIGHT, PAD_FLOOR_CLEARANCE, PAD_HEIGHT, candidate_grasps

    thin = BlockLibrary.from_dict({"name": "thin", "units": "m", "types": {
        "slab": {"size": [0.06, 0.04, 0.012], "color": "#ff0000", "mass": 0.03},
        "cube": {"size": [0.011, 0.011, 0.011], "color": "#0000ff", "mass": 0.002}}})
    for name in ("slab", "cube"):
        size = thin[name].size
        (grasp, *_) = candidate_grasps(size, 0.0)
        pad_bottom = grasp.tcp_height - PAD_HEIGHT / 2  # relative to the block's centre
        assert pad_bottom == pytest.approx(PAD_FLOOR_CLEARANCE - size[2] / 2)
    assert candidate_grasps([0.03, 0.03, MIN_GRASP_HEIGHT - 0.001], 0.0) == []
    assert candidate_grasps(LIB["board"].size, 0.0)[0].tcp_height == 0.0  # 20 mm: held at mid-height, as before
    slab, cube = thin["slab"].size, thin["cube"].size
    (tmp_path / "structure.json").write_text(json.dumps({"library": thin.to_dict(), **Structure([
        Block(0, "slab", slab, [0.0, -0.05, slab[2] / 2]),
        Block(1, "cube", cube, [0.01, -0.05, slab[2] + cube[2] / 2])]).to_dict()}))
    result = execute_dir(tmp_path, html=False, progress=False)
    assert result.success and result.final_stability == 1.0 and not result.collisions
    assert max(b["position_error_m"] for b in result.blocks) < 0.005
