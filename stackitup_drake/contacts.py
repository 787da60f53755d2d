"""What rests on what: the one definition of a support contact, with its tolerances, used by the judges,
the hidden-support search, the refinement, the assembly order and the robot planner.

Blocks are axis-aligned boxes given by their (N, 3) lower and upper corners (``Structure.lo_hi``); the
table top is the plane z = 0. A *support contact* is the overlap rectangle between a block's bottom face
and the top face of a block (or the table) just below it. Side contacts are not support contacts: the LP
treats vertical faces as frictionless, and the simulator leaves side-by-side blocks a 0.1 mm clearance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stackitup_drake.blocks import Z

# A bottom face within 1 mm of a top face rests on it; overlaps of 1 mm or less in some axis are not
# interpenetration (rounding in structure files and sketch grounding leaves sub-millimetre overlaps).
CONTACT_TOL = 1e-3
# A support rectangle narrower than this in x or y is no support: a block whose side is flush with a
# neighbour's side overlaps its top face by a float-rounding sliver (1e-17 m), and the LP would lean on it
# as on a line support, though the simulator's contact patch there has no area to push with.
MIN_SUPPORT_WIDTH = 0.5e-3
PENETRATION_TOL = 1e-3
TABLE = -1  # the `lower` index of a contact with the table


@dataclass(frozen=True)
class Contacts:
    """K support rectangles: block ``upper[k]`` rests on block ``lower[k]`` (TABLE = -1) over the
    rectangle ``lo[k]``..``hi[k]`` in (x, y). Indices are positions in ``structure.blocks``."""

    upper: np.ndarray
    lower: np.ndarray
    lo: np.ndarray
    hi: np.ndarray

    def __len__(self) -> int:
        return len(self.upper)


def support_contacts(lo: np.ndarray, hi: np.ndarray, tol: float = CONTACT_TOL) -> Contacts:
    """Support rectangles between bottom faces and the top faces within ``tol`` below or above them."""
    xy_lo = np.maximum(lo[:, None, :2], lo[None, :, :2])  # [upper, lower]
    xy_hi = np.minimum(hi[:, None, :2], hi[None, :, :2])
    centre_z = (lo[:, Z] + hi[:, Z]) / 2
    rests = (
        (np.abs(lo[:, None, Z] - hi[None, :, Z]) <= tol)
        & (centre_z[:, None] > centre_z[None, :])
        & (xy_hi - xy_lo > MIN_SUPPORT_WIDTH).all(axis=2)
    )
    upper, lower = np.nonzero(rests)
    on_table = np.nonzero(lo[:, Z] <= tol)[0]
    return Contacts(
        upper=np.concatenate([upper, on_table]),
        lower=np.concatenate([lower, np.full(len(on_table), TABLE)]),
        lo=np.concatenate([xy_lo[upper, lower], lo[on_table, :2]]).reshape(-1, 2),
        hi=np.concatenate([xy_hi[upper, lower], hi[on_table, :2]]).reshape(-1, 2),
    )


def supports_of(contacts: Contacts, n: int) -> list[set[int]]:
    """Per block (of ``n``), the blocks it rests on (the table left out)."""
    out: list[set[int]] = [set() for _ in range(n)]
    for u, l in zip(contacts.upper.tolist(), contacts.lower.tolist()):
        if l != TABLE:
            out[u].add(l)
    return out


def resting_on(lo: np.ndarray, hi: np.ndarray) -> list[set[int]]:
    """Per block, the blocks it rests on (:func:`support_contacts` with its tolerances)."""
    return supports_of(support_contacts(lo, hi), len(lo))


def footprint_overlaps(lo: np.ndarray, hi: np.ndarray, foot_lo, foot_hi) -> np.ndarray:
    """(N,) whether each box's footprint overlaps the rectangle ``foot_lo``..``foot_hi`` (x, y) by more
    than MIN_SUPPORT_WIDTH in both axes: what lies under (or over) a footprint."""
    if not len(lo):
        return np.zeros(0, dtype=bool)
    d = np.minimum(hi[:, :2], np.asarray(foot_hi)[:2]) - np.maximum(lo[:, :2], np.asarray(foot_lo)[:2])
    return (d > MIN_SUPPORT_WIDTH).all(axis=1)


def contact_area(lo: np.ndarray, hi: np.ndarray, k: int, others) -> float:
    """Area where the blocks ``others`` (indices) rest on block k or carry it (m^2)."""
    contacts = support_contacts(lo, hi)
    others = np.asarray(list(others), dtype=int)
    pairs = ((contacts.upper == k) & np.isin(contacts.lower, others)) | (
        (contacts.lower == k) & np.isin(contacts.upper, others))
    return float(np.prod(contacts.hi[pairs] - contacts.lo[pairs], axis=1).sum())


def interpenetrating_pairs(
    lo: np.ndarray, hi: np.ndarray, tol: float = PENETRATION_TOL
) -> tuple[np.ndarray, np.ndarray]:
    """Index pairs (i < j) of boxes whose overlap exceeds ``tol`` along all three axes."""
    overlap = np.minimum(hi[:, None], hi[None]) - np.maximum(lo[:, None], lo[None])
    hit = (overlap > tol).all(axis=2)
    if np.count_nonzero(hit) == np.count_nonzero(np.diagonal(hit)):  # each box with itself only (usually)
        return np.zeros(0, dtype=np.intp), np.zeros(0, dtype=np.intp)
    return np.nonzero(np.triu(hit, k=1))
