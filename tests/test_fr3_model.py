"""The FR3 + Franka Hand model against the numbers of shared/reference/fr3.md, computed with pydrake."""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import PrismaticJoint, RevoluteJoint
from pydrake.systems.framework import DiagramBuilder

from stackitup_drake.robot import fr3_model as fr3

# Literal values of fr3.md, so that the model and the constants are both checked against the reference.
POSITION_LOWER = [-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159]
POSITION_UPPER = [2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159]
VELOCITY = [2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26]
EFFORT = [87, 87, 87, 87, 12, 12, 12]
LINK_MASSES = [2.3966, 2.9275, 2.9355, 2.2449, 2.6156, 2.3271, 1.8170, 0.6271]
# (body, number of collision shapes, shape type) as listed in fr3.md.
COLLISION_SHAPES = [(f"fr3_link{i}", 2 if i in (5, 7) else 1, Capsule) for i in range(8)] + [
    ("fr3_hand", 1, Capsule),
    ("fr3_leftfinger", 1, Box),
    ("fr3_rightfinger", 1, Box),
]


@cache
def build(filter_table: bool = True):
    """The arm with the hand on a 5 cm table slab whose top is the base's mounting plane z = 0."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=1e-3)
    instances = fr3.add_fr3_with_hand(plant)
    table = plant.AddRigidBody("table", plant.AddModelInstance("table"))
    plant.WeldFrames(plant.world_frame(), table.body_frame(), RigidTransform([0.0, 0.0, -0.025]))
    plant.RegisterCollisionGeometry(table, RigidTransform(), Box(1.0, 1.0, 0.05), "table", CoulombFriction(1, 1))
    plant.Finalize()
    if filter_table:
        fr3.filter_table_collisions(plant, scene_graph, instances.arm, [table])
    diagram = builder.Build()
    return diagram, plant, instances


def context_at(q_arm, finger=0.0, filter_table: bool = True):
    diagram, plant, instances = build(filter_table)
    context = plant.GetMyMutableContextFromRoot(diagram.CreateDefaultContext())
    plant.SetPositions(context, instances.arm, q_arm)
    plant.SetPositions(context, instances.hand, [finger, finger])
    return plant, instances, context


def pose(plant, context, frame_name, instance):
    return plant.CalcRelativeTransform(context, plant.world_frame(), plant.GetFrameByName(frame_name, instance))


def colliding_bodies(plant, context):
    query = plant.get_geometry_query_input_port().Eval(context)
    inspector = query.inspector()
    return {
        tuple(sorted(plant.GetBodyFromFrameId(inspector.GetFrameId(g)).name() for g in (pair.id_A, pair.id_B)))
        for pair in query.ComputePointPairPenetration()
    }


def test_model_dir_is_the_checkout_package():
    assert fr3.FR3_MODEL_DIR == Path(__file__).resolve().parents[1] / "models" / "fr3"
    assert (fr3.FR3_MODEL_DIR / "package.xml").is_file()
    assert (fr3.FR3_MODEL_DIR / "NOTICE").is_file()


def test_loads_through_package_xml():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=1e-3)
    parser = Parser(plant)
    parser.package_map().AddPackageXml(str(fr3.FR3_MODEL_DIR / "package.xml"))
    assert [plant.GetModelInstanceName(m) for m in parser.AddModels(url=fr3.FR3_WITH_HAND_URL)] == [
        "fr3",
        "franka_hand",
    ]


def test_joints_and_actuators():
    _, plant, instances = build()
    assert plant.num_positions() == 9 and plant.num_actuators() == 9
    for name in fr3.ARM_JOINT_NAMES:
        assert isinstance(plant.GetJointByName(name, instances.arm), RevoluteJoint)
    for name in fr3.FINGER_JOINT_NAMES:
        joint = plant.GetJointByName(name, instances.hand)
        assert isinstance(joint, PrismaticJoint)
        assert plant.GetJointActuatorByName(name, instances.hand).joint().index() == joint.index()


def test_default_positions_are_ready_with_open_hand():
    _, plant, instances = build()
    np.testing.assert_allclose(plant.GetDefaultPositions(instances.arm), fr3.Q_READY)
    np.testing.assert_allclose(plant.GetDefaultPositions(instances.hand), [0.04, 0.04])


def test_flange_at_zero_configuration():
    plant, instances, context = context_at(fr3.Q_ZERO)
    X_WF = pose(plant, context, fr3.FLANGE_FRAME, instances.arm)
    np.testing.assert_allclose(X_WF.translation(), [0.088, 0.0, 0.926], atol=1e-3)
    np.testing.assert_allclose(X_WF.rotation().col(2), [0.0, 0.0, -1.0], atol=1e-3)


def test_tcp_at_ready_pose():
    plant, instances, context = context_at(fr3.Q_READY)
    X_WT = pose(plant, context, fr3.TCP_FRAME, instances.hand)
    np.testing.assert_allclose(X_WT.translation(), [0.307, 0.0, 0.487], atol=5e-3)
    np.testing.assert_allclose(X_WT.rotation().col(2), [0.0, 0.0, -1.0], atol=1e-3)


def test_hand_mounting_and_tcp_offset():
    plant, instances, context = context_at(fr3.Q_READY)
    X_FH = pose(plant, context, fr3.FLANGE_FRAME, instances.arm).InvertAndCompose(
        pose(plant, context, fr3.HAND_BODY, instances.hand)
    )
    assert X_FH.IsNearlyEqualTo(RigidTransform(RotationMatrix.MakeZRotation(-np.pi / 4)), 1e-9)
    X_HT = plant.GetFrameByName(fr3.TCP_FRAME, instances.hand).GetFixedPoseInBodyFrame()
    np.testing.assert_allclose(X_HT.translation(), [0.0, 0.0, 0.1034])


def test_arm_limits_match_reference():
    _, plant, instances = build()
    joints = [plant.GetJointByName(name, instances.arm) for name in fr3.ARM_JOINT_NAMES]
    np.testing.assert_array_equal([j.position_lower_limits()[0] for j in joints], POSITION_LOWER)
    np.testing.assert_array_equal([j.position_upper_limits()[0] for j in joints], POSITION_UPPER)
    np.testing.assert_array_equal([j.velocity_upper_limits()[0] for j in joints], VELOCITY)
    np.testing.assert_array_equal([-j.velocity_lower_limits()[0] for j in joints], VELOCITY)
    np.testing.assert_array_equal([j.acceleration_upper_limits()[0] for j in joints], [10.0] * 7)
    efforts = [plant.GetJointActuatorByName(name, instances.arm).effort_limit() for name in fr3.ARM_JOINT_NAMES]
    np.testing.assert_array_equal(efforts, EFFORT)

    np.testing.assert_array_equal(fr3.FR3_POSITION_LOWER, POSITION_LOWER)
    np.testing.assert_array_equal(fr3.FR3_POSITION_UPPER, POSITION_UPPER)
    np.testing.assert_array_equal(fr3.FR3_VELOCITY_LIMIT, VELOCITY)
    np.testing.assert_array_equal(fr3.FR3_ACCELERATION_LIMIT, [10.0] * 7)
    np.testing.assert_array_equal(fr3.FR3_EFFORT_LIMIT, EFFORT)
    assert np.all((fr3.Q_READY > fr3.FR3_POSITION_LOWER) & (fr3.Q_READY < fr3.FR3_POSITION_UPPER))


def test_finger_limits_match_reference():
    _, plant, instances = build()
    for name in fr3.FINGER_JOINT_NAMES:
        joint = plant.GetJointByName(name, instances.hand)
        assert (joint.position_lower_limits()[0], joint.position_upper_limits()[0]) == (0.0, 0.04)
        assert joint.velocity_upper_limits()[0] == fr3.FINGER_VELOCITY_LIMIT == 0.2
        assert plant.GetJointActuatorByName(name, instances.hand).effort_limit() == fr3.FINGER_EFFORT_LIMIT == 100.0
    assert 2 * fr3.FINGER_POSITION_UPPER == fr3.HAND_MAX_OPENING == 0.08


def pad_gap(plant, context, instances):
    """Distance between the inner faces of the two finger pads (each pad's inner face is at -y of its box)."""
    query = plant.get_geometry_query_input_port().Eval(context)
    faces = []
    for finger in ("fr3_leftfinger", "fr3_rightfinger"):
        (pad,) = plant.GetCollisionGeometriesForBody(plant.GetBodyByName(finger, instances.hand))
        X_WG = query.GetPoseInWorld(pad)
        faces.append((X_WG @ [0.0, -query.inspector().GetShape(pad).depth() / 2, 0.0], X_WG.rotation().col(1)))
    (p_left, y_left), (p_right, _) = faces
    return float(np.dot(p_left - p_right, y_left))


@pytest.mark.parametrize("finger", [0.0, 0.02, fr3.FINGER_POSITION_UPPER])
def test_hand_opening(finger):
    plant, instances, context = context_at(fr3.Q_READY, finger)
    p_left = pose(plant, context, "fr3_leftfinger", instances.hand).translation()
    p_right = pose(plant, context, "fr3_rightfinger", instances.hand).translation()
    assert np.linalg.norm(p_left - p_right) == pytest.approx(2 * finger, abs=1e-9)
    # The pads' inner faces sit 0.02 mm inside the finger frames (fr3.md's pad box).
    assert pad_gap(plant, context, instances) == pytest.approx(2 * finger, abs=1e-4)


def test_masses_match_reference():
    _, plant, instances = build()
    masses = [plant.GetBodyByName(f"fr3_link{i}", instances.arm).default_mass() for i in range(8)]
    np.testing.assert_array_equal(masses, LINK_MASSES)
    assert plant.GetBodyByName("fr3_link8", instances.arm).default_mass() == 0.0
    assert plant.GetBodyByName(fr3.HAND_BODY, instances.hand).default_mass() == 0.6544
    for finger in ("fr3_leftfinger", "fr3_rightfinger"):
        assert plant.GetBodyByName(finger, instances.hand).default_mass() == 0.0291


def test_collision_geometry_on_every_link():
    plant, instances, context = context_at(fr3.Q_READY)
    inspector = plant.get_geometry_query_input_port().Eval(context).inspector()
    bodies = [plant.get_body(b) for inst in instances for b in plant.GetBodyIndices(inst)]
    # The flange (link8) is a massless frame inside the link7 and hand capsules.
    assert {b.name() for b in bodies} - {name for name, _, _ in COLLISION_SHAPES} == {fr3.FLANGE_FRAME}
    for name, count, shape_type in COLLISION_SHAPES:
        body = next(b for b in bodies if b.name() == name)
        shapes = [inspector.GetShape(g) for g in plant.GetCollisionGeometriesForBody(body)]
        assert len(shapes) == count and all(isinstance(s, shape_type) for s in shapes), name


@pytest.mark.parametrize("finger", [0.0, fr3.FINGER_POSITION_UPPER])
def test_no_self_collision_at_ready_pose(finger):
    plant, _, context = context_at(fr3.Q_READY, finger)
    assert colliding_bodies(plant, context) == set()


def test_link1_capsule_needs_the_table_filter():
    plant, _, context = context_at(fr3.Q_READY, filter_table=False)
    assert colliding_bodies(plant, context) == {("fr3_link1", "table")}
