"""What the two stability judges share beyond the support contacts (stackitup_drake.contacts): masses,
physical plausibility, the loads the contacts carry and the heights at which blocks rest."""

from __future__ import annotations

import numpy as np

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.contacts import PENETRATION_TOL, TABLE, Contacts, interpenetrating_pairs
from stackitup_drake.errors import StructureError

GRAVITY = 9.81
# Pine-like wood, for blocks whose type is not in the library.
DEFAULT_DENSITY = 600.0
# The blocks' hydroelastic modulus in the simulator (sim.py); the LP models the compliance it brings.
# Softer blocks lean: slender towers sway over as a whole (at 3e7 Pa, 3 of 150 random structures stood
# in the LP and fell in the simulator, two of them 40 cm towers on 3 cm deep bars; 1e8 Pa holds all 3).
# Stiffer needs a shorter step and more CPU than the 1 s per block budget (3e8 Pa at 1 ms: a 20-block
# column drifts 6 mm at 1.9 s of CPU per block).
HYDROELASTIC_MODULUS = 1e8
_MAX_NAMED = 5  # how many offending blocks or pairs an error message lists


def block_masses(
    structure: Structure, library: BlockLibrary | None = None, density: float = DEFAULT_DENSITY
) -> np.ndarray:
    """(N,) masses in kg: the library type's mass where the type is known, else density x volume."""
    return np.array(
        [
            library[b.type].mass if library is not None and b.type in library else density * float(np.prod(b.size))
            for b in structure.blocks
        ]
    )


def validate_structure(structure: Structure, tol: float = PENETRATION_TOL) -> None:
    """Raise StructureError for a structure that cannot exist: NaN, non-positive sizes, blocks below
    the table top or interpenetrating blocks (overlapping by more than ``tol`` in every axis).
    A block floating with nothing beneath it is allowed: it just falls."""
    validate_boxes(np.array(structure.ids), *structure.lo_hi(), tol)


def validate_boxes(ids: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float = PENETRATION_TOL) -> None:
    """validate_structure for blocks given by their ids and (N, 3) corners (Structure.lo_hi)."""
    if not len(ids):
        return
    bad = ~(np.isfinite(lo).all(axis=1) & np.isfinite(hi).all(axis=1))
    if bad.any():
        raise StructureError(f"blocks {_names(ids[bad])}: position or size is not a finite number")
    bad = (hi - lo <= 0).any(axis=1)
    if bad.any():
        raise StructureError(f"blocks {_names(ids[bad])}: sizes must be positive")
    bad = lo[:, 2] < -tol
    if bad.any():
        depth = ", ".join(f"{-z * 1000:.1f}" for z in lo[bad, 2][:_MAX_NAMED])
        raise StructureError(f"blocks {_names(ids[bad])}: bottom below the table top (by {depth} mm)")
    i, j = interpenetrating_pairs(lo, hi, tol)
    if len(i):
        pairs = ", ".join(f"{ids[a]}-{ids[b]}" for a, b in zip(i[:_MAX_NAMED], j[:_MAX_NAMED]))
        more = f" and {len(i) - _MAX_NAMED} more" if len(i) > _MAX_NAMED else ""
        raise StructureError(f"blocks interpenetrate (overlap > {tol * 1000:g} mm in x, y and z): {pairs}{more}")


def carried_loads(
    contacts: Contacts, lo: np.ndarray, hi: np.ndarray, mass: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The mass each contact carries, (K,), and the centre of mass of the load each block carries, (N, 3).

    A block carries its own mass and its share of what rests on it, and passes that load down to its
    supports in proportion to the contact areas (a rough but linear stand-in for the statically
    indeterminate force distribution). On a single support the load stands over its centre of mass, on
    several it is taken to press on each at the centre of the contact rectangle, at its own height.

    Passing loads down is linear, so the carried masses m and first moments solve (I - P) m = own, with
    P[lower, upper] the share of the upper block's load that goes to the lower one; the supports form a
    DAG, so I - P is triangular in height order and always invertible."""
    n = len(lo)
    area = np.prod(contacts.hi - contacts.lo, axis=1)
    supported = np.bincount(contacts.upper, weights=area, minlength=n)
    fraction = area / supported[contacts.upper]
    alone = (np.bincount(contacts.upper, minlength=n) == 1)[contacts.upper]
    on_block = contacts.lower != TABLE
    up, down, part = contacts.upper[on_block], contacts.lower[on_block], fraction[on_block]
    single = alone[on_block]
    share = np.eye(n)  # I - P (one contact per pair of blocks, so plain assignment)
    share[down, up] = -part
    alone_share = np.eye(n)  # I - P over single supports only: there the load passes at its own centre
    alone_share[down[single], up[single]] = -part[single]
    centre = (lo + hi) / 2
    carried = np.linalg.solve(share, np.stack([mass, mass * centre[:, 2]], axis=1))
    # Several supports: the share of the load, whatever its centre, presses at the rectangle's centre.
    rect_centre = ((contacts.lo + contacts.hi) / 2)[on_block]
    pressing = (part * carried[up, 0])[~single, None] * rect_centre[~single]
    at_rectangles = np.stack([np.bincount(down[~single], weights=pressing[:, axis], minlength=n) for axis in (0, 1)],
                             axis=1)
    moments_xy = np.linalg.solve(alone_share, mass[:, None] * centre[:, :2] + at_rectangles)
    load_centre = np.concatenate([moments_xy, carried[:, 1:]], axis=1) / carried[:, :1]
    return carried[contacts.upper, 0] * fraction, load_centre


def upward_closure(contacts: Contacts, n: int) -> np.ndarray:
    """(N, N) boolean: [i, j] is True when block j is block i or rests on it, directly or through others."""
    # (I - B)^-1 = I + B + B^2 + ... counts the upward paths from i to j (B, the adjacency of a DAG, is
    # nilpotent); the counts are whole numbers, so > 0.5 reads them despite rounding.
    step = np.eye(n)
    on_block = contacts.lower != TABLE
    step[contacts.lower[on_block], contacts.upper[on_block]] = -1.0
    return np.linalg.inv(step) > 0.5


def rest_heights(lo: np.ndarray, hi: np.ndarray, contacts: Contacts) -> np.ndarray:
    """(N,) bottom heights that make every block rest exactly on its highest support, bottom-up.

    Structure files may leave sub-millimetre gaps and overlaps between stacked blocks; a compliant contact
    model turns a 1 mm overlap into kilonewtons, so the simulator starts from these heights instead."""
    bottom = lo[:, 2].copy()
    height = hi[:, 2] - lo[:, 2]
    for u in np.argsort(lo[:, 2], kind="stable"):
        below = contacts.lower[contacts.upper == u]
        if len(below):
            bottom[u] = max(0.0 if b == TABLE else bottom[b] + height[b] for b in below)
    return bottom


def side_overlaps(lo: np.ndarray, hi: np.ndarray, tol: float = PENETRATION_TOL) -> np.ndarray:
    """(N,) the largest horizontal overlap of each block with a side neighbour (0 where none): blocks
    side by side whose faces overlap by no more than ``tol``, which is not interpenetration."""
    overlap = np.minimum(hi[:, None], hi[None]) - np.maximum(lo[:, None], lo[None])
    side = (overlap[..., 2] > tol) & (overlap[..., :2] > 0).all(axis=2)
    np.fill_diagonal(side, False)
    lateral = np.where(side, overlap[..., :2].min(axis=2), 0.0)
    return lateral.max(axis=1) if len(lo) else np.zeros(0)


def _names(ids: np.ndarray) -> str:
    shown = ", ".join(str(int(v)) for v in ids[:_MAX_NAMED])
    return shown + (f" and {len(ids) - _MAX_NAMED} more" if len(ids) > _MAX_NAMED else "")
