"""Inverse kinematics for the TCP poses of a pick and place, with collision avoidance.

Plant positions are the 7 arm joints followed by the 2 fingers; the fingers are fixed at the opening the
pose needs. Solutions stay near a seed (the previous pose of the sequence) so that consecutive poses do not
flip the wrist or elbow, and are pulled lightly towards the ready posture.
"""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

from stackitup_drake.robot import fr3_model as fr3
from stackitup_drake.robot.planning_scene import PlanningScene

POSITION_TOL = 2e-4  # m
ORIENTATION_TOL = 2e-3  # rad
MIN_DISTANCE = 0.003  # m between unfiltered geometries
_SEED_WEIGHT = np.array([1.0] * 7 + [0.0, 0.0])
_READY_WEIGHT = 0.05


def full_q(q_arm, finger: float) -> np.ndarray:
    return np.concatenate([np.asarray(q_arm, dtype=float)[:7], [finger, finger]])


def solve_ik(
    scene: PlanningScene,
    X_WT: RigidTransform,
    finger: float,
    seed: np.ndarray,
    *,
    collision: bool = True,
    min_distance: float = MIN_DISTANCE,
    restarts: int = 4,
    rng: np.random.Generator | None = None,
) -> np.ndarray | None:
    """Arm + finger positions (9,) putting the TCP at ``X_WT``, or None if no solution was found from the
    seed or ``restarts`` random starts (``rng``, seeded by the caller)."""
    rng = rng if rng is not None else np.random.default_rng(0)
    seed = full_q(seed, finger)
    starts = [seed] + [
        full_q(rng.uniform(fr3.FR3_POSITION_LOWER, fr3.FR3_POSITION_UPPER) * 0.6 + 0.4 * seed[:7], finger)
        for _ in range(restarts)
    ]
    ready = full_q(fr3.Q_READY, finger)
    for start in starts:
        # Without the collision constraint first (well-conditioned); with it only where needed.
        q = _solve(scene, X_WT, finger, seed, ready, start, None)
        if q is not None and collision and scene.min_distance(q, 2 * min_distance) < min_distance:
            q = _solve(scene, X_WT, finger, seed, ready, q, min_distance)
        if q is not None:
            return q
    return None


def _solve(scene, X_WT, finger, seed, ready, start, min_distance) -> np.ndarray | None:
    plant = scene.plant
    ik = InverseKinematics(plant, scene.plant_context, with_joint_limits=True)
    q = ik.q()
    prog = ik.get_mutable_prog()
    p = X_WT.translation()
    ik.AddPositionConstraint(scene.tcp, np.zeros(3), plant.world_frame(), p - POSITION_TOL, p + POSITION_TOL)
    ik.AddOrientationConstraint(plant.world_frame(), X_WT.rotation(), scene.tcp, RotationMatrix(), ORIENTATION_TOL)
    prog.AddBoundingBoxConstraint(finger, finger, q[7:])
    if min_distance is not None:
        ik.AddMinimumDistanceLowerBoundConstraint(min_distance, 0.01)
    prog.AddQuadraticErrorCost(np.diag(_SEED_WEIGHT), seed, q)
    prog.AddQuadraticErrorCost(_READY_WEIGHT * np.diag(_SEED_WEIGHT), ready, q)
    prog.SetInitialGuess(q, start)
    result = Solve(prog)
    return result.GetSolution(q) if result.is_success() else None
