"""The Franka Research 3 arm with the Franka Hand: where the model lives, how to load it, its limits and poses.

The model files exist once, in the repository's ``models/fr3`` (the ROS-style package ``stackitup_fr3``). The
Python package reaches them through ``stackitup_drake/data/fr3``: a symlink to ``models/fr3`` in a checkout, and a
real copy of the files, shipped as package data, in a built wheel. ``FR3_MODEL_DIR`` resolves that path, so it is
``models/fr3`` in a checkout and the installed copy otherwise.

Limits are those of franka_description for the FR3 (see ``models/fr3/NOTICE``); arrays are ordered joint 1..7.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import NamedTuple

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, RigidBody

FR3_PACKAGE = "stackitup_fr3"
FR3_MODEL_DIR = (Path(__file__).parent.parent / "data" / "fr3").resolve()
FR3_WITH_HAND_URL = f"package://{FR3_PACKAGE}/fr3_with_hand.dmd.yaml"

ARM_JOINT_NAMES = tuple(f"fr3_joint{i}" for i in range(1, 8))
FINGER_JOINT_NAMES = ("fr3_finger_joint1", "fr3_finger_joint2")
BASE_LINK = "fr3_link0"
FLANGE_FRAME = "fr3_link8"
HAND_BODY = "fr3_hand"
TCP_FRAME = "fr3_hand_tcp"
# The link1 capsule reaches below the base's mounting plane (fr3.md), so these never collide with the table.
TABLE_FILTERED_LINKS = ("fr3_link0", "fr3_link1")


def _frozen(values) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.flags.writeable = False
    return array


FR3_POSITION_LOWER = _frozen([-2.7437, -1.7837, -2.9007, -3.0421, -2.8065, 0.5445, -3.0159])  # rad
FR3_POSITION_UPPER = _frozen([2.7437, 1.7837, 2.9007, -0.1518, 2.8065, 4.5169, 3.0159])  # rad
FR3_VELOCITY_LIMIT = _frozen([2.62, 2.62, 2.62, 2.62, 5.26, 4.18, 5.26])  # rad/s
FR3_ACCELERATION_LIMIT = _frozen([10.0] * 7)  # rad/s^2
FR3_EFFORT_LIMIT = _frozen([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])  # N m

FINGER_POSITION_UPPER = 0.04  # m per finger; the lower limit is 0 (closed)
FINGER_VELOCITY_LIMIT = 0.2  # m/s
FINGER_EFFORT_LIMIT = 100.0  # N
HAND_MAX_OPENING = 0.08  # m, both fingers fully open

# q = 0 lies outside the limits of joints 4 and 6: it is a kinematic reference, not a reachable pose.
Q_ZERO = _frozen(np.zeros(7))
Q_READY = _frozen([0.0, -np.pi / 4, 0.0, -3 * np.pi / 4, 0.0, np.pi / 2, np.pi / 4])


class FR3Instances(NamedTuple):
    arm: ModelInstanceIndex
    hand: ModelInstanceIndex


def add_fr3_with_hand(
    plant: MultibodyPlant, parser: Parser | None = None, X_WB: RigidTransform | None = None
) -> FR3Instances:
    """Add the FR3 with the hand on its flange to ``plant`` and weld its base to the world at ``X_WB``.

    ``parser`` defaults to a new ``Parser(plant)``; the ``stackitup_fr3`` package is added to its package map
    when missing. Default positions are ``Q_READY`` with the fingers open.
    """
    if parser is None:
        parser = Parser(plant)
    if not parser.package_map().Contains(FR3_PACKAGE):
        parser.package_map().Add(FR3_PACKAGE, str(FR3_MODEL_DIR))
    arm, hand = parser.AddModels(url=FR3_WITH_HAND_URL)
    X_WB = RigidTransform() if X_WB is None else X_WB
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName(BASE_LINK, arm), X_WB)
    return FR3Instances(arm, hand)


def filter_table_collisions(
    plant: MultibodyPlant, scene_graph: SceneGraph, arm: ModelInstanceIndex, table_bodies: Iterable[RigidBody]
) -> None:
    """Exclude collisions between the arm's base links (``TABLE_FILTERED_LINKS``) and ``table_bodies``.

    Call it once the geometry is registered and before creating a context.
    """
    base = plant.CollectRegisteredGeometries([plant.GetBodyByName(name, arm) for name in TABLE_FILTERED_LINKS])
    table = plant.CollectRegisteredGeometries(list(table_bodies))
    scene_graph.collision_filter_manager().Apply(CollisionFilterDeclaration().ExcludeBetween(base, table))
