"""Planning for the FR3: scenario, supply, grasps, assembly order, IK key poses and KTO trajectories."""

from __future__ import annotations

from functools import cache

import numpy as np
import pytest

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.robot import fr3_model as fr3
from stackitup_drake.robot.grasps import MAX_GRASP_WIDTH, candidate_grasps, finger_boxes
from stackitup_drake.robot.order import BuildabilityError, assembly_order
from stackitup_drake.robot.placement import SLIDE_CLEARANCE, flanked, side_gaps, slide_offset, slot_walls
from stackitup_drake.robot.planner import Planner
from stackitup_drake.robot.planning_scene import build_planning_scene
from stackitup_drake.robot.scenario import load_scenario
from stackitup_drake.robot.supply import supply_positions
from stackitup_drake.robot.trajectories import chain, check_limits, plan_segment

LIB = BlockLibrary.default()


def block(i, kind, x, y, z):
    size = LIB[kind].size
    return Block(i, kind, size, [x, y, z + size[2] / 2])


BRIDGE = Structure([block(0, "column", -0.05, 0.0, 0.0), block(1, "column", 0.05, 0.0, 0.0),
                    block(2, "bar", 0.0, 0.0, 0.10)])
# Three 6 cm bricks side by side, touching.
ROW = Structure([block(0, "block", -0.06, 0.0, 0.0), block(1, "block", 0.0, 0.0, 0.0), block(2, "block", 0.06, 0.0, 0.0)])


@cache
def bridge_plan():
    return Planner(load_scenario(), LIB, seed=0).plan(BRIDGE)


def test_scenario_loads():
    scenario = load_scenario()
    assert scenario.plant_config.time_step == 1e-3
    assert scenario.plant_config.discrete_contact_approximation == "lagged"
    np.testing.assert_allclose(scenario.base_translation(), [0.0, 0.45, 0.0])


def test_supply_is_outside_the_site_and_spaced():
    scenario = load_scenario()
    p = supply_positions(BRIDGE, scenario)
    sizes = np.array([b.size for b in BRIDGE.blocks])
    np.testing.assert_allclose(p[:, 2], sizes[:, 2] / 2)
    lo, hi = p - sizes / 2, p + sizes / 2
    site_hi = np.array(scenario.build_site.hi[:2]) + scenario.supply.keep_out
    site_lo = np.array(scenario.build_site.lo[:2]) - scenario.supply.keep_out
    assert not ((lo[:, :2] < site_hi) & (hi[:, :2] > site_lo)).all(axis=1).any()
    for i in range(len(p)):
        for j in range(i):
            gap = np.maximum(lo[i, :2] - hi[j, :2], lo[j, :2] - hi[i, :2]).max()
            assert gap >= scenario.supply.spacing - 1e-9


def test_grasps_narrow_axis_first_and_fingers_clear_the_block():
    grasps = candidate_grasps(LIB["bar"].size, natural_yaw=-np.pi / 2)
    assert [g.axis for g in grasps] == [1]  # 12 cm along x is too wide for the hand
    g = grasps[0]
    assert g.width == pytest.approx(0.03) and g.opening <= fr3.HAND_MAX_OPENING
    f_lo, f_hi = finger_boxes(g, [0.0, 0.0, 0.015], top=1.0)
    assert (f_lo[:, 1] >= 0.015 - 1e-9).any() and (f_hi[:, 1] <= -0.015 + 1e-9).any()
    assert candidate_grasps([0.1, 0.1, 0.05], 0.0) == []  # wider than MAX_GRASP_WIDTH both ways
    assert MAX_GRASP_WIDTH < fr3.HAND_MAX_OPENING


def test_order_puts_supports_first():
    grasps = [candidate_grasps(b.size, -np.pi / 2) for b in BRIDGE.blocks]
    steps = assembly_order(BRIDGE, LIB, grasps, np.array([0.0, 0.45]))
    assert [s.index for s in steps][-1] == 2


def test_order_puts_no_block_into_a_slot():
    # Four tall blocks touching in a row (a generator structure): placing both ends first leaves a slot.
    row = Structure([block(i, "tall", x, 0.0, 0.0) for i, x in enumerate((-0.06, -0.02, 0.02, 0.06))])
    lo, hi = row.lo_hi()
    gaps = side_gaps(lo, hi)
    for structure in (ROW, row):
        grasps = [candidate_grasps(b.size, -np.pi / 2) for b in structure.blocks]
        order = [s.index for s in assembly_order(structure, LIB, grasps, np.array([0.0, 0.45]))]
        assert not any(flanked(side_gaps(*structure.lo_hi()), i, order[:k]) for k, i in enumerate(order)), order
    assert flanked(gaps, 1, [0, 2]) and not flanked(gaps, 1, [0, 3])


def test_a_block_comes_down_beside_its_touching_neighbours():
    lo, hi = ROW.lo_hi()
    gaps = side_gaps(lo, hi)
    np.testing.assert_allclose(gaps[1, 0, 0], [0.0, np.inf], atol=1e-9)  # brick 0 touches brick 1's low x face
    assert np.isinf(gaps[1, 0, 1]).all()  # nothing beside it along y
    grasp = candidate_grasps(ROW.blocks[1].size, -np.pi / 2)[0]  # across y: the fingers are clear of x
    np.testing.assert_allclose(slide_offset(gaps, lo, hi, 1, [0], grasp), [SLIDE_CLEARANCE, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(slide_offset(gaps, lo, hi, 1, [2], grasp), [-SLIDE_CLEARANCE, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(slide_offset(gaps, lo, hi, 1, [0, 2], grasp), 0.0, atol=1e-9)  # a slot: centred
    assert flanked(gaps, 1, [0, 2]) and not flanked(gaps, 1, [0]) and not flanked(gaps, 0, [1, 2])
    assert slot_walls(gaps, 1, [0, 2]) == [0, 2] and slot_walls(gaps, 1, [0]) == [] and slot_walls(gaps, 0, []) == []
    np.testing.assert_allclose(slide_offset(gaps, lo, hi, 0, [2], grasp), 0.0)  # not beside it


def test_plan_slides_a_block_in_against_its_neighbour():
    pair = Structure(ROW.blocks[:2])
    plan = Planner(load_scenario(), LIB, seed=0).plan(pair)
    first, second = plan.blocks
    assert [s.name for s in first.segments] == ["transit", "approach", "lift", "transport", "descent", "retreat"]
    assert [s.name for s in second.segments] == [
        "transit", "approach", "lift", "transport", "descent", "slide", "retreat"
    ]
    # It comes down SLIDE_CLEARANCE away from the first brick and slides in at the same height.
    away = np.sign(second.goal[0] - first.goal[0])
    step = second.poses["beside"].translation() - second.poses["place"].translation()
    np.testing.assert_allclose(step, [away * SLIDE_CLEARANCE, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(second.poses["pre_place"].translation()[:2], second.poses["beside"].translation()[:2])
    slide = second.segments[5].trajectory
    np.testing.assert_allclose(slide.value(slide.end_time()).ravel()[:7], second.q["place"][:7], atol=1e-6)


def test_chained_segments_follow_each_other_at_rest():
    scene = build_planning_scene(load_scenario(), [])
    q0 = np.concatenate([fr3.Q_READY, [0.04, 0.04]])
    q1, q2 = q0.copy(), q0.copy()
    q1[0] += 0.4
    q2[0] += 0.4
    q2[3] += 0.3
    a, b = plan_segment(scene, "transit", [q0, q1]), plan_segment(scene, "transit", [q1, q2])
    both = chain("transit", [a, b])
    traj = both.trajectory
    assert both.duration == pytest.approx(a.duration + b.duration)
    for t, q in ((0.0, q0), (a.duration, q1), (both.duration, q2)):
        np.testing.assert_allclose(traj.value(t).ravel(), q, atol=1e-6)
        np.testing.assert_allclose(traj.EvalDerivative(t, 1).ravel(), 0.0, atol=1e-6)
    v, acc = check_limits(traj)
    assert v <= 1.0 and acc <= 1.0


def test_no_stable_order_is_reported_with_blocks():
    # Two bars touching along y: the second can be grasped neither across y (the first is in the way of
    # the fingers) nor across x (12 cm).
    structure = Structure([block(0, "bar", 0.0, 0.0, 0.0), block(1, "bar", 0.0, 0.03, 0.0)])
    grasps = [candidate_grasps(b.size, -np.pi / 2) for b in structure.blocks]
    with pytest.raises(BuildabilityError) as info:
        assembly_order(structure, LIB, grasps, np.array([0.0, 0.45]))
    assert info.value.reason == "no_stable_order" and info.value.blocks


def test_out_of_reach_is_reported():
    far = Structure([block(0, "cube_l", 0.0, -0.9, 0.0)])
    with pytest.raises(BuildabilityError) as info:
        Planner(load_scenario(), LIB).plan(far)
    assert info.value.reason == "out_of_reach" and info.value.blocks == [0]
    assert "out of reach" in str(info.value)


def test_plan_key_poses_reach_their_targets():
    plan = bridge_plan()
    assert plan.order[-1] == 2
    from stackitup_drake.robot.planning_scene import build_planning_scene

    scene = build_planning_scene(load_scenario(), [])
    for bp in plan.blocks:
        assert set(bp.poses) == {"pre_grasp", "grasp", "lift", "pre_place", "place", "release", "retreat"}
        for name, X in bp.poses.items():
            scene.set_q(bp.q[name])
            X_actual = scene.plant.CalcRelativeTransform(scene.plant_context, scene.plant.world_frame(), scene.tcp)
            np.testing.assert_allclose(X_actual.translation(), X.translation(), atol=5e-4)
            assert X_actual.rotation().InvertAndCompose(X.rotation()).ToAngleAxis().angle() < 5e-3
            q = bp.q[name][:7]
            assert np.all(q >= fr3.FR3_POSITION_LOWER - 1e-6) and np.all(q <= fr3.FR3_POSITION_UPPER + 1e-6)
        # The goal pose is where the block rests in the structure; the TCP grasps it from above.
        np.testing.assert_allclose(bp.poses["place"].translation()[:2], bp.goal[:2], atol=1e-9)
        assert bp.poses["pre_place"].translation()[2] > bp.poses["place"].translation()[2]


def test_trajectories_are_continuous_and_within_limits():
    plan = bridge_plan()
    segments = [s for bp in plan.blocks for s in bp.segments] + [plan.home]
    for bp in plan.blocks:
        names = [s.name for s in bp.segments]
        assert names == ["transit", "approach", "lift", "transport", "descent", "retreat"]
        # Each segment ends where the next key pose is.
        np.testing.assert_allclose(bp.segments[1].trajectory.value(bp.segments[1].trajectory.end_time()).ravel()[:7],
                                   bp.q["grasp"][:7], atol=1e-6)
    for seg in segments:
        v, a = check_limits(seg.trajectory)
        assert v <= 1.0 + 1e-6 and a <= 1.0 + 1e-6, seg.name
        traj = seg.trajectory
        np.testing.assert_allclose(traj.EvalDerivative(traj.start_time(), 1).ravel()[:7], 0.0, atol=1e-6)
        np.testing.assert_allclose(traj.EvalDerivative(traj.end_time(), 1).ravel()[:7], 0.0, atol=1e-6)


def test_a_finger_passes_over_a_neighbour_only_as_high_as_the_ik_keeps_clear():
    """Two stacks of 14 mm cubes 1 cm apart (seed 104, sketch 057). A cube thinner than the pads is held
    with them ending 0.5 mm above its bottom: set down on the first stack with the fingers closing along x,
    one finger would pass 0.5 mm over the second stack, closer than the IK keeps any geometry (3 mm). The
    order takes the grasp closing along y there, and the planner plans it."""
    cubes = BlockLibrary.from_dict({"name": "cubes", "units": "m", "types": {
        "cube": {"size": [0.014, 0.014, 0.014], "color": "#ff0000", "mass": 0.005}}})
    s = 0.014

    def cube(i, x, level):
        return Block(i, "cube", [s, s, s], [x + s / 2, 0.0, level * s + s / 2])

    structure = Structure([cube(0, -0.019, 0), cube(1, 0.005, 0), cube(2, -0.019, 1), cube(3, 0.005, 1)])
    for step in assembly_order(structure, cubes):
        block_lo = structure.blocks[step.index].lo
        f_lo, f_hi = finger_boxes(step.grasp, structure.blocks[step.index].position, top=1.0)
        for j, other in enumerate(structure.blocks):  # no pad within 3 mm over a block it is not set down on
            if j != step.index and other.hi[2] <= block_lo[2] + 1e-9 and other.lo[0] != block_lo[0]:
                over = (f_lo[:, 0] < other.hi[0]) & (f_hi[:, 0] > other.lo[0]) & (f_lo[:, 1] < other.hi[1]) & (
                    f_hi[:, 1] > other.lo[1])
                assert not (over & (f_lo[:, 2] < other.hi[2] + 0.003)).any()
    plan = Planner(load_scenario(), cubes, seed=0).plan(structure)
    assert sorted(plan.order) == [0, 1, 2, 3]
