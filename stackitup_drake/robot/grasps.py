"""Top-down grasps of axis-aligned blocks with the Franka Hand, and the room its fingers need.

The hand points straight down; its fingers close along the hand's y axis, which is world x or world y (the
grasp *axis*). The tool centre point (TCP, the middle of the finger pads) sits on the block's vertical
centre line, ``GRASP_DEPTH`` below its top face, at mid-height for thin blocks, and for blocks thinner than
the pads high enough that the pads end ``PAD_FLOOR_CLEARANCE`` above the block's bottom (what lies under it).
Blocks lie upright and axis-aligned both in the supply area and in the structure, so one grasp (block -> TCP
transform) serves the pick and the place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix

from stackitup_drake.robot.fr3_model import HAND_MAX_OPENING

# Finger pad box of franka_hand.urdf: thickness along the closing axis, width across it, height.
PAD_THICKNESS = 0.0152
PAD_WIDTH = 0.0175
PAD_HEIGHT = 0.0185
FINGER_CLEARANCE = 0.01  # gap between each open pad and the block's side, per side
MAX_GRASP_WIDTH = HAND_MAX_OPENING - 0.005  # fr3.md: a side of at most about 75 mm
PAD_FLOOR_CLEARANCE = 0.0005  # the pads' bottom at least this far above the block's bottom (the surface under it)
MIN_GRASP_HEIGHT = 0.008  # thinner blocks leave the pads too little to hold (7.5 mm of pad against the block)
GRASP_DEPTH = 0.012  # TCP this far below the top face: tall blocks are held near the top
PLACE_DROP = 0.001  # a block is released this far above its resting height
FINGER_MARGIN = 0.003  # room kept between a finger and any other block (m)
# The hand body's collision capsule (franka_hand.urdf: radius 0.04, length 0.1 along the fingers, centred
# 0.0634 above the TCP): its box, relative to the TCP.
HAND_HALF_LENGTH = 0.09
HAND_HALF_WIDTH = 0.04
HAND_ABOVE_TCP = 0.0234


def hand_rotation(yaw: float) -> RotationMatrix:
    """The TCP frame's orientation: z pointing down, fingers closing along (sin yaw, -cos yaw, 0)."""
    return RotationMatrix.MakeZRotation(yaw) @ RotationMatrix.MakeXRotation(np.pi)


@dataclass(frozen=True)
class Grasp:
    """How the hand holds one block: the closing axis (0 = world x, 1 = world y), the hand's yaw, the
    finger opening before closing and after release, and the TCP's offset above the block centre."""

    axis: int
    yaw: float
    width: float  # the block's size along the closing axis
    opening: float  # distance between the open pads
    tcp_height: float  # TCP height above the block's centre (negative: below)

    def X_WT(self, block_centre) -> RigidTransform:
        """The TCP pose grasping a block whose centre is at ``block_centre``."""
        p = np.asarray(block_centre, dtype=float) + [0.0, 0.0, self.tcp_height]
        return RigidTransform(hand_rotation(self.yaw), p)

    def X_BT(self) -> RigidTransform:
        """The TCP in the block frame (the paper's relative grasp pose)."""
        return RigidTransform(hand_rotation(self.yaw), [0.0, 0.0, self.tcp_height])

    @property
    def finger_open(self) -> float:
        """Each finger's joint position when open."""
        return self.opening / 2


def natural_yaw(base_xy, p) -> float:
    """The hand's yaw at the ready posture with joint 1 turned towards ``p`` (see :func:`candidate_grasps`)."""
    return float(np.arctan2(p[1] - base_xy[1], p[0] - base_xy[0]))


def grasp_height(size) -> float:
    """TCP height above the block centre: GRASP_DEPTH below the top, or the centre of a thin block, or, for
    a block thinner than the pads, where their bottom is PAD_FLOOR_CLEARANCE above the block's bottom."""
    h = float(size[2])
    return max(0.0, h / 2 - GRASP_DEPTH, PAD_HEIGHT / 2 + PAD_FLOOR_CLEARANCE - h / 2)


def candidate_grasps(size, natural_yaw: float) -> list[Grasp]:
    """Grasps of a block of ``size`` [w, l, h], narrower closing axis first. Of the two hand yaws per axis
    (180 degrees apart), the one nearer ``natural_yaw`` (the wrist's yaw at the arm's ready posture turned
    towards the block) is kept, so the wrist does not wind up."""
    size = np.asarray(size, dtype=float)
    if size[2] < MIN_GRASP_HEIGHT:
        return []
    grasps = []
    for axis in np.argsort(size[:2], kind="stable"):
        width = float(size[axis])
        if width > MAX_GRASP_WIDTH:
            continue
        # Fingers close along world y for yaw 0 or pi, along world x for yaw +-pi/2.
        yaws = (0.0, np.pi) if axis == 1 else (-np.pi / 2, np.pi / 2)
        yaw = min(yaws, key=lambda y: abs(np.angle(np.exp(1j * (y - natural_yaw)))))
        opening = min(width + 2 * FINGER_CLEARANCE, HAND_MAX_OPENING)
        grasps.append(Grasp(int(axis), float(yaw), width, opening, grasp_height(size)))
    return grasps


def finger_boxes(grasp: Grasp, block_centre, top: float) -> tuple[np.ndarray, np.ndarray]:
    """(2, 3) lower and upper corners of the space each open finger sweeps when the hand comes straight
    down to grasp (or place) the block at ``block_centre``, from the pads' bottom up to height ``top``.
    The whole finger is counted, not only its pad: on the real hand it reaches up to the hand body."""
    c = np.asarray(block_centre, dtype=float)
    pad_bottom = c[2] + grasp.tcp_height - PAD_HEIGHT / 2
    other = 1 - grasp.axis
    lo = np.zeros((2, 3))
    hi = np.zeros((2, 3))
    for k, sign in enumerate((-1.0, 1.0)):
        inner = c[grasp.axis] + sign * grasp.opening / 2
        outer = inner + sign * PAD_THICKNESS
        lo[k, grasp.axis], hi[k, grasp.axis] = min(inner, outer), max(inner, outer)
        lo[k, other], hi[k, other] = c[other] - PAD_WIDTH / 2, c[other] + PAD_WIDTH / 2
        lo[k, 2], hi[k, 2] = pad_bottom, top
    return lo, hi


def hand_box(grasp: Grasp, block_centre, top: float) -> tuple[np.ndarray, np.ndarray]:
    """(1, 3) lower and upper corners of the space the hand body (its collision capsule: 9 cm either side
    of the TCP along the fingers, 4 cm across, from 2.3 cm above the TCP) sweeps up to height ``top``."""
    c = np.asarray(block_centre, dtype=float)
    half = np.zeros(3)
    half[grasp.axis], half[1 - grasp.axis] = HAND_HALF_LENGTH, HAND_HALF_WIDTH
    lo = c - half
    hi = c + half
    lo[2], hi[2] = c[2] + grasp.tcp_height + HAND_ABOVE_TCP, top
    return lo[None], hi[None]


def hand_clear(grasp: Grasp, block_centre, lo, hi, margin: float = FINGER_MARGIN, above: float = 0.0) -> bool:
    """Whether the open fingers and the hand body, coming straight down to grasp (or set down) the block
    at ``block_centre``, stay ``margin`` clear (in x and y) of the boxes ``lo``, ``hi`` (M, 3), or at least
    ``above`` over their tops."""
    if len(lo) == 0:
        return True
    f_lo, f_hi = finger_boxes(grasp, block_centre, top=10.0)
    h_lo, h_hi = hand_box(grasp, block_centre, top=10.0)
    return not boxes_overlap(np.vstack([f_lo, h_lo]), np.vstack([f_hi, h_hi]), lo, hi, [margin, margin, above]).any()


def boxes_overlap(a_lo, a_hi, b_lo, b_hi, margin=0.0) -> np.ndarray:
    """(A, B) whether boxes a and b come closer than ``margin`` (a number or one per axis) in every axis,
    i.e. overlap once grown by it."""
    a_lo, a_hi, b_lo, b_hi = (np.atleast_2d(v) for v in (a_lo, a_hi, b_lo, b_hi))
    gap = np.maximum(a_lo[:, None] - b_hi[None], b_lo[None] - a_hi[:, None])  # (A, B, 3), <0 where overlapping
    return (gap < margin).all(axis=2)
