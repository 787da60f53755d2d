"""The plan laid out in time: one arm joint trajectory and one finger command for the whole build, and
the phases (which block, which motion) that the build supervisor, the idle-block holding and the export need.

Per block: transit -> open (to the block's opening, above it) -> approach -> close -> lift -> transport
-> descent [-> slide] -> release -> retreat; then home and settle. The fingers move at the scenario's
finger speed. Closing commands the fingers fully shut: the force clamp (the actuators' effort limit) then squeezes the
block with the grasp force. Releasing first sets the command back to the fingers' actual position, so
the squeeze stops at once, then opens them.
"""

from __future__ import annotations

import bisect
import functools
from dataclasses import dataclass

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from stackitup_drake.robot import fr3_model as fr3
from stackitup_drake.robot.planner import BlockPlan, Plan
from stackitup_drake.robot.scenario import HandControllerConfig

SAMPLE_DT = 0.01  # s between samples of the optimised B-splines in the arm trajectory
SQUEEZE_TIME = 0.3  # s the closed fingers hold still before the lift
RELEASE_PAUSE = 0.15  # s after opening before the retreat
SETTLE_TIME = 1.0  # s the finished structure stands, the arm at home, before it is judged


@dataclass(frozen=True)
class Phase:
    name: str
    block_id: int | None
    t0: float
    t1: float


@dataclass
class Timeline:
    arm: PiecewisePolynomial  # 7 joints
    finger: PiecewisePolynomial  # 1: each finger's joint position command
    phases: list[Phase]

    @property
    def duration(self) -> float:
        return self.phases[-1].t1

    @functools.cached_property
    def _starts(self) -> list[float]:
        return [p.t0 for p in self.phases]

    def phase_at(self, t: float) -> Phase:
        """The phase at time ``t`` (the first before the timeline starts, the last after it ends)."""
        return self.phases[max(0, min(bisect.bisect_right(self._starts, t) - 1, len(self.phases) - 1))]


class _Builder:
    def __init__(self, q0: np.ndarray, finger0: float, t0: float = 0.0):
        self.t = t0
        self.times = [t0]
        self.q = [q0[:7]]
        self.qd = [np.zeros(7)]
        self.finger_t = [t0]
        self.finger_v = [finger0]
        self.phases: list[Phase] = []

    def motion(self, name: str, block_id, trajectory) -> None:
        t0, t1 = trajectory.start_time(), trajectory.end_time()
        n = max(2, int(np.ceil((t1 - t0) / SAMPLE_DT)) + 1)
        for s in np.linspace(t0, t1, n)[1:]:
            self.times.append(self.t + s - t0)
            self.q.append(trajectory.value(s).ravel()[:7])
            self.qd.append(trajectory.EvalDerivative(s, 1).ravel()[:7] if s < t1 else np.zeros(7))
        self._phase(name, block_id, t1 - t0)

    def fingers(self, name: str, block_id, targets: list[tuple[float, float]]) -> None:
        """Hold the arm while the finger command goes through (duration, value) ramps."""
        start = self.t
        for duration, value in targets:
            self.finger_t.append(self.finger_t[-1] + duration if self.finger_t[-1] >= start else start + duration)
            self.finger_v.append(value)
        total = self.finger_t[-1] - start
        self.times.append(self.t + total)
        self.q.append(self.q[-1])
        self.qd.append(np.zeros(7))
        self._phase(name, block_id, total)

    def _phase(self, name: str, block_id, duration: float) -> None:
        self.phases.append(Phase(name, block_id, self.t, self.t + duration))
        self.t += duration
        # The finger command holds its last value through arm motions.
        if self.finger_t[-1] < self.t:
            self.finger_t.append(self.t)
            self.finger_v.append(self.finger_v[-1])


def build_timeline(plan: Plan, hand: HandControllerConfig) -> Timeline:
    """The whole plan from the ready posture at t = 0."""
    return timeline_of(plan.blocks, plan.home, hand, 0.0, np.array(fr3.Q_READY), fr3.FINGER_POSITION_UPPER)


def timeline_of(blocks: list[BlockPlan], home, hand: HandControllerConfig, t0: float, q0: np.ndarray,
                finger0: float, reopen: float | None = None) -> Timeline:
    """The cycles of ``blocks`` and the ``home`` segment from time ``t0``, the arm at ``q0`` and the
    fingers at ``finger0`` (a closed-loop re-plan starts where the robot is). ``reopen``: first open the
    fingers to this (the hand closed on nothing, or lets go of a block to pick it again)."""
    finger = finger0
    b = _Builder(np.asarray(q0, float), finger, t0)
    if reopen is not None:
        b.fingers("reopen", blocks[0].id if blocks else None, [(abs(reopen - finger) / hand.speed + 0.05, reopen)])
        finger = reopen
    speed = hand.speed
    for bp in blocks:
        opened, width = bp.grasp.finger_open, bp.grasp.width / 2
        for segment in bp.segments:
            if segment.name == "approach":
                b.fingers("open", bp.id, [(abs(opened - finger) / speed + 0.05, opened)])
            elif segment.name == "retreat":
                ramp = (opened - width) / speed
                b.fingers("release", bp.id, [(0.01, width), (ramp, opened), (RELEASE_PAUSE, opened)])
            b.motion(segment.name, bp.id, segment.trajectory)
            if segment.name == "approach":
                b.fingers("close", bp.id, [(opened / speed, 0.0), (SQUEEZE_TIME, 0.0)])
        finger = opened
    if home is not None:  # None: the robot stays where it is (a closed-loop run that found no way home)
        b.motion("home", None, home.trajectory)
    b.fingers("settle", None, [(SETTLE_TIME, finger)])
    arm = PiecewisePolynomial.CubicHermite(np.array(b.times), np.array(b.q).T, np.array(b.qd).T)
    fingers = PiecewisePolynomial.FirstOrderHold(np.array(b.finger_t), np.array(b.finger_v)[None, :])
    return Timeline(arm, fingers, b.phases)
