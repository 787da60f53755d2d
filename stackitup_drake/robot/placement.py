"""How a block is set down beside the placed blocks it touches.

Lowered straight onto a goal flush against a placed neighbour, a block lands on the neighbour's top edge
whenever the arm is a millimetre off towards it (it tracks its reference to about 1 mm), and the descent
then shoves both aside (the step pyramids' second course ended 7 mm off). So a block comes down
``SLIDE_CLEARANCE`` away from the placed blocks beside it, to just above its supports, and slides in
sideways (planner.py). Between neighbours on two opposite sides (a slot) there is no room for that; it
comes down centred between them, brushing them, and the assembly order avoids slots where it can
(order.py; where the hand cannot set the neighbours down beside it, it cannot).
"""

from __future__ import annotations

import numpy as np

from stackitup_drake.robot.grasps import Grasp, hand_clear
from stackitup_drake.contacts import CONTACT_TOL

SLIDE_CLEARANCE = 0.003  # m between a descending block and the placed blocks beside it
SLIDE_FINGER_MARGIN = 0.001  # m the open fingers and the hand keep from placed blocks at the slid-out pose
MIN_SLIDE = 5e-4  # m: a shorter shift is left out


def side_gaps(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(N, N, 2, 2): gaps[i, j, axis, side], the gap from block i's face (side 0: its low face along the
    horizontal ``axis``, 1: its high face) to block j beside that face; inf where j is not beside it.
    Beside: facing it, overlapping it in height and across the axis by more than CONTACT_TOL."""
    n = len(lo)
    gaps = np.full((n, n, 2, 2), np.inf)
    height = np.minimum(hi[:, None, 2], hi[None, :, 2]) - np.maximum(lo[:, None, 2], lo[None, :, 2]) > CONTACT_TOL
    for axis in (0, 1):
        across = 1 - axis
        overlap = np.minimum(hi[:, None, across], hi[None, :, across]) - np.maximum(
            lo[:, None, across], lo[None, :, across]
        )
        beside = height & (overlap > CONTACT_TOL)
        for side, gap in enumerate((lo[:, None, axis] - hi[None, :, axis], lo[None, :, axis] - hi[:, None, axis])):
            gaps[:, :, axis, side] = np.where(beside & (gap > -CONTACT_TOL), np.maximum(gap, 0.0), np.inf)
    return gaps


def nearest_gaps(gaps: np.ndarray, i: int, others) -> np.ndarray:
    """(2, 2): per axis and side, block i's gap to the nearest of ``others`` beside it (inf if none)."""
    others = [j for j in others if j != i]
    return gaps[i, others].min(axis=0) if others else np.full((2, 2), np.inf)


def flanked(gaps: np.ndarray, i: int, others) -> bool:
    """Whether ``others`` leave block i less than SLIDE_CLEARANCE on both sides along x or y."""
    return bool((nearest_gaps(gaps, i, others).sum(axis=1) < 2 * SLIDE_CLEARANCE).any())


def slot_walls(gaps: np.ndarray, i: int, others) -> list[int]:
    """The blocks of ``others`` that hold block i in a slot: less than 2 SLIDE_CLEARANCE beside it along an
    axis where it is flanked."""
    others = [j for j in others if j != i]
    tight = nearest_gaps(gaps, i, others).sum(axis=1) < 2 * SLIDE_CLEARANCE
    return [j for j in others if (tight[:, None] & (gaps[i, j] < 2 * SLIDE_CLEARANCE)).any()]


def slide_offset(
    gaps: np.ndarray, lo: np.ndarray, hi: np.ndarray, i: int, placed: list[int], grasp: Grasp
) -> np.ndarray:
    """(3,) where block i comes down relative to its goal before it slides in: SLIDE_CLEARANCE from the
    placed blocks beside it, or centred between them in a slot. Not along an axis where the shifted fingers
    or hand would come within SLIDE_FINGER_MARGIN of a placed block."""
    near = nearest_gaps(gaps, i, placed)
    centre = (lo[i] + hi[i]) / 2
    offset = np.zeros(3)
    for axis in (0, 1):
        low, high = near[axis]
        if min(low, high) >= SLIDE_CLEARANCE:
            continue
        if low + high < 2 * SLIDE_CLEARANCE:
            shift = (high - low) / 2
        else:
            shift = SLIDE_CLEARANCE - low if low < SLIDE_CLEARANCE else high - SLIDE_CLEARANCE
        if abs(shift) < MIN_SLIDE:
            continue
        step = np.zeros(3)
        step[axis] = shift
        if hand_clear(grasp, centre + offset + step, lo[placed], hi[placed], SLIDE_FINGER_MARGIN):
            offset = offset + step
    return offset
