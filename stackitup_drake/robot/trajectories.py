"""Joint trajectories between IK poses by KinematicTrajectoryOptimization (B-splines, minimum time and
path length), within the FR3's position, velocity and acceleration limits and free of collisions.

Each segment starts and ends at rest at IK solutions and is seeded with the piecewise-linear path through
IK via-points. A *straight* segment (the vertical approach, lift, descent and retreat, the sideways slide)
keeps the TCP on the line between its ends, with the orientation fixed, and every sampled configuration at
least ``MIN_DISTANCE`` from the scene. A *free* segment (a transfer above the scene) keeps
``FREE_CLEARANCE`` instead, but near its ends: the arm lags its reference by up to 4 mrad (3 mm at the
hand) when it moves fast, and a carried block that passed 2 mm over a placed one knocked it down.

As in the manipulation course, the problem is solved first without the collision constraints and then
again with them, starting from the first solution; the result is checked densely afterwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import BsplineBasis, RigidTransform, RotationMatrix
from pydrake.multibody.inverse_kinematics import (
    MinimumDistanceLowerBoundConstraint,
    OrientationConstraint,
    PositionConstraint,
)
from pydrake.planning import KinematicTrajectoryOptimization
from pydrake.solvers import SnoptSolver, SolverOptions
from pydrake.trajectories import BsplineTrajectory

from stackitup_drake.robot import fr3_model as fr3
from stackitup_drake.robot.planning_scene import PlanningScene

VELOCITY_SCALE = 0.5  # of the FR3's joint velocity limits
ACCELERATION_SCALE = 0.3  # of its 10 rad/s^2: gentle enough to carry a block held by friction
STRAIGHT_SPEED = 0.15  # m/s: a straight segment lasts at least 1.5 x its length / STRAIGHT_SPEED
MIN_DISTANCE = 0.002  # m
FREE_CLEARANCE = 0.01  # m, kept by free segments between their first and last FREE_ENDS
FREE_ENDS = 0.1  # of a free segment's duration at each end, where it moves slowly and keeps MIN_DISTANCE
LINE_TOL = 0.0005  # m, how far the TCP may leave the straight line (neighbours may be 0.1 mm away)
_FREE_CONTROL_POINTS = 10
_STRAIGHT_CONTROL_POINTS = 8
_COLLISION_SAMPLES = 25
_CHECK_SAMPLES = 100
_SOLVER = SnoptSolver()
# A failing solve otherwise runs for tens of seconds before it gives up; successful ones need < 100.
_SNOPT_OPTIONS = SolverOptions()
_SNOPT_OPTIONS.SetOption(SnoptSolver.id(), "Major iterations limit", 300)
_SNOPT_OPTIONS.SetOption(SnoptSolver.id(), "Time limit", 3.0)  # s of CPU per solve


@dataclass(frozen=True)
class Segment:
    """One planned motion: a joint trajectory (9 positions: arm then fingers) and what it is for."""

    name: str
    trajectory: BsplineTrajectory

    @property
    def duration(self) -> float:
        return self.trajectory.end_time() - self.trajectory.start_time()


class TrajectoryError(RuntimeError):
    """No trajectory satisfying the constraints was found."""


def velocity_limits() -> np.ndarray:
    return np.concatenate([VELOCITY_SCALE * fr3.FR3_VELOCITY_LIMIT, [1e-3, 1e-3]])


def acceleration_limits() -> np.ndarray:
    return np.concatenate([ACCELERATION_SCALE * fr3.FR3_ACCELERATION_LIMIT, [1e-3, 1e-3]])


def _seed_path(points: list[np.ndarray], n: int) -> np.ndarray:
    """(9, n) control points along the piecewise-linear path through ``points``, spaced by arc length."""
    points = np.array(points)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    s = np.linspace(0.0, cum[-1], n) if cum[-1] > 0 else np.zeros(n)
    return np.array([np.interp(s, cum, points[:, j]) for j in range(points.shape[1])])


def plan_segment(
    scene: PlanningScene,
    name: str,
    via: list[np.ndarray],
    *,
    straight: RigidTransform | None = None,
    straight_end: np.ndarray | None = None,
    control_points: int | None = None,
) -> Segment:
    """A trajectory through the IK via-points ``via`` (first and last are the fixed ends). For a straight
    segment, ``straight`` is the TCP pose at the start and ``straight_end`` the TCP position at the end."""
    plant, ctx = scene.plant, scene.plant_context
    q0, q1 = np.asarray(via[0]), np.asarray(via[-1])
    fingers = q0[7:]
    nq = plant.num_positions()
    n_ctrl = control_points or (_STRAIGHT_CONTROL_POINTS if straight is not None else _FREE_CONTROL_POINTS)
    n_samples = max(_COLLISION_SAMPLES, 3 * n_ctrl)
    lower = np.concatenate([fr3.FR3_POSITION_LOWER, fingers])
    upper = np.concatenate([fr3.FR3_POSITION_UPPER, fingers])
    min_duration = 0.2
    if straight is not None:
        length = float(np.linalg.norm(straight_end - straight.translation()))
        min_duration = max(min_duration, 1.5 * length / STRAIGHT_SPEED)
    samples = np.linspace(0, 1, n_samples)[1:-1]
    clearance = MIN_DISTANCE if straight is not None else FREE_CLEARANCE
    distances = [clearance if FREE_ENDS <= s <= 1 - FREE_ENDS else MIN_DISTANCE for s in samples]

    def problem(with_collision: bool, guess: BsplineTrajectory | None, acceleration: bool = True):
        trajopt = KinematicTrajectoryOptimization(nq, n_ctrl, spline_order=4)
        prog = trajopt.get_mutable_prog()
        trajopt.AddDurationCost(1.0)
        trajopt.AddPathLengthCost(1.0)
        trajopt.AddPositionBounds(lower, upper)
        trajopt.AddVelocityBounds(-velocity_limits(), velocity_limits())
        if acceleration:
            trajopt.AddAccelerationBounds(-acceleration_limits(), acceleration_limits())
        trajopt.AddDurationConstraint(min_duration, 20.0)
        trajopt.AddPathPositionConstraint(q0, q0, 0.0)
        trajopt.AddPathPositionConstraint(q1, q1, 1.0)
        zero = np.zeros(nq)
        trajopt.AddPathVelocityConstraint(zero, zero, 0.0)
        trajopt.AddPathVelocityConstraint(zero, zero, 1.0)
        # Fingers stay put: fix their control points.
        for k in range(n_ctrl):
            prog.AddBoundingBoxConstraint(fingers, fingers, trajopt.control_points()[7:, k])
        if straight is not None:
            p0, p1 = straight.translation(), np.asarray(straight_end)
            lo = np.minimum(p0, p1) - LINE_TOL
            hi = np.maximum(p0, p1) + LINE_TOL
            for s in np.linspace(0, 1, 14)[1:-1]:
                trajopt.AddPathPositionConstraint(
                    PositionConstraint(plant, plant.world_frame(), lo, hi, scene.tcp, np.zeros(3), ctx), s
                )
                trajopt.AddPathPositionConstraint(
                    OrientationConstraint(
                        plant, plant.world_frame(), straight.rotation(), scene.tcp, RotationMatrix(), 0.01, ctx
                    ),
                    s,
                )
        if with_collision:
            constraints = {d: MinimumDistanceLowerBoundConstraint(plant, d, ctx, None, 0.01) for d in set(distances)}
            for s, d in zip(samples, distances):
                trajopt.AddPathPositionConstraint(constraints[d], s)
        if guess is None:
            guess = BsplineTrajectory(trajopt.basis(), _seed_path(via, n_ctrl))
            # The basis is on [0, 1]; the duration guess follows from the joint speed.
            trajopt.SetInitialGuess(guess)
            dq = np.abs(q1 - q0)[:7].max()
            prog.SetInitialGuess(trajopt.duration(), max(min_duration, 2.0 * dq / velocity_limits()[:7].min()))
        else:
            trajopt.SetInitialGuess(guess)
        result = _SOLVER.Solve(prog, None, _SNOPT_OPTIONS)
        return trajopt, result

    for acceleration in (True, False):
        trajopt, result = problem(False, None, acceleration)
        if result.is_success():
            break
    else:
        raise TrajectoryError(f"{name}: trajectory optimisation failed ({result.get_solution_result().name})")
    first = retime(trajopt.ReconstructTrajectory(result))
    if _clear(scene, first, clearance):
        return Segment(name, first)
    # Collision constraints: from the first solution, else from the seed through the via-points. SNOPT
    # often fails with both the collision and the (nonconvex) acceleration constraints; then the
    # collision-free path is found without the latter and slowed down uniformly until within them.
    for guess, acceleration in ((first, True), (None, False), (first, False)):
        trajopt, result = problem(True, guess, acceleration)
        if result.is_success():
            traj = retime(trajopt.ReconstructTrajectory(result))
            if _clear(scene, traj, clearance):
                return Segment(name, traj)
    raise TrajectoryError(f"{name}: no collision-free trajectory ({result.get_solution_result().name})")


def retime(traj: BsplineTrajectory) -> BsplineTrajectory:
    """``traj`` slowed down uniformly (the same path) so that it keeps within the scaled limits."""
    v_ratio, a_ratio = check_limits(traj, velocity_limits()[:7], acceleration_limits()[:7])
    k = max(1.0, v_ratio, np.sqrt(a_ratio))
    if k <= 1.0 + 1e-6:
        return traj
    k *= 1.01
    t0 = traj.start_time()
    basis = traj.basis()
    knots = [t0 + (t - t0) * k for t in basis.knots()]
    return BsplineTrajectory(BsplineBasis(basis.order(), knots), traj.control_points())


def _clear(scene: PlanningScene, traj: BsplineTrajectory, clearance: float) -> bool:
    """Dense check between the constrained samples: no unfiltered pair touches, and away from the ends
    (FREE_ENDS) none comes closer than ``clearance`` less the MIN_DISTANCE the samples in between may lose."""
    t0, t1 = traj.start_time(), traj.end_time()
    for t in np.linspace(t0, t1, _CHECK_SAMPLES):
        s = (t - t0) / (t1 - t0)
        need = clearance - MIN_DISTANCE if FREE_ENDS <= s <= 1 - FREE_ENDS else 0.0
        if scene.min_distance(traj.value(t).ravel(), limit=need + MIN_DISTANCE) <= need:
            return False
    return True


def chain(name: str, segments: list[Segment]) -> Segment:
    """One segment following ``segments`` (each ends at rest where the next starts) one after the other."""
    order = segments[0].trajectory.basis().order()
    knots, points, t = [], [], 0.0
    for seg in segments:
        traj = seg.trajectory
        knots += [t + k - traj.start_time() for k in traj.basis().knots()[: None if seg is segments[-1] else -order]]
        points += traj.control_points()
        t += seg.duration
    return Segment(name, BsplineTrajectory(BsplineBasis(order, knots), points))


def check_limits(traj: BsplineTrajectory, velocity=None, acceleration=None, samples: int = 200) -> tuple[float, float]:
    """The largest ratios |qdot| / limit and |qddot| / limit of the arm over ``traj`` (<= 1 is within);
    the limits default to the FR3's."""
    velocity = fr3.FR3_VELOCITY_LIMIT if velocity is None else np.asarray(velocity)
    acceleration = fr3.FR3_ACCELERATION_LIMIT if acceleration is None else np.asarray(acceleration)
    times = np.linspace(traj.start_time(), traj.end_time(), samples)
    v = np.abs(np.hstack([traj.EvalDerivative(t, 1) for t in times]))[:7]
    a = np.abs(np.hstack([traj.EvalDerivative(t, 2) for t in times]))[:7]
    return float((v / velocity[:, None]).max()), float((a / acceleration[:, None]).max())
