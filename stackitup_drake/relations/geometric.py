"""The 24 geometric relations of appendix A: 13 front-view (x-z plane) and 11 depth (x-y plane).

Blocks are axis-aligned boxes given by their lower and upper corners ``lo``, ``hi`` (x right, y away from
the viewer, z up). Pairwise relations are vectorised over any leading shape, so the same function gives a
whole N x N matrix (by broadcasting) or a batch of sampled pairs. Relations with the table take one block;
n-ary relations (lines and grids) take a group.

Front-view boxes from a sketch, [x0, z0, x1, z1], become 3D boxes with :func:`extrude_front_view`: every
block gets the same depth interval, so each front-view relation reads the same on the sketch as on the
front view of any 3D structure (a 3D relation implies its front-view counterpart), and a depth relation
that needs distinct depths simply does not hold.

Order of arguments: ``R(A, B)`` reads "A is R of/to B" with A the left, front, or upper block.

A relation is one entry of :data:`GEOMETRIC_RELATIONS`: its classifier h_R and its :class:`Refinement`, the
rows the refinement LP (grounding/refine.py) adds to make it hold; an entry without one is refused.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Callable

import numpy as np

from stackitup_drake.blocks import X, Y, Z
from stackitup_drake.relations.tolerances import (
    ALPHA,
    BETA,
    D_NEAR_REL,
    EPS_REL,
    FILL_COMPACT,
    FILL_SPARSE,
    GAP_REL,
    MIN_GRID,
    MIN_LINE,
    SIMILAR_SIZE_REL,
    SPACING_REL,
)

TABLE = "table"  # the argument name of the table in table relations
_FRONT_DEPTH = 1.0  # depth given to every extruded front-view box (any common value works)


def extrude_front_view(boxes_xz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """[x0, z0, x1, z1] boxes -> (lo, hi) 3D boxes sharing one depth interval centred on y = 0."""
    b = np.asarray(boxes_xz, dtype=float).reshape(-1, 4)
    half = np.full(len(b), _FRONT_DEPTH / 2)
    lo = np.stack([np.minimum(b[:, 0], b[:, 2]), -half, np.minimum(b[:, 1], b[:, 3])], axis=1)
    hi = np.stack([np.maximum(b[:, 0], b[:, 2]), half, np.maximum(b[:, 1], b[:, 3])], axis=1)
    return lo, hi


def front_view_boxes(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The front-view projection [x0, z0, x1, z1] of 3D boxes."""
    return np.stack([lo[..., X], lo[..., Z], hi[..., X], hi[..., Z]], axis=-1)


class PairGeometry:
    """Quantities shared by all pairwise classifiers for blocks A and B (broadcast over leading axes)."""

    def __init__(self, a_lo: np.ndarray, a_hi: np.ndarray, b_lo: np.ndarray, b_hi: np.ndarray):
        self.a_lo, self.a_hi, self.b_lo, self.b_hi = a_lo, a_hi, b_lo, b_hi
        self.min_ext = np.minimum(a_hi - a_lo, b_hi - b_lo)
        self.eps = EPS_REL * self.min_ext
        self.overlap = np.minimum(a_hi, b_hi) - np.maximum(a_lo, b_lo)
        self.gap = b_lo - a_hi  # along each axis: from A's upper face to B's lower face
        self.d_center = (b_lo + b_hi - a_lo - a_hi) / 2
        self.d_lo = b_lo - a_lo
        self.d_hi = b_hi - a_hi

    def close(self, diff: np.ndarray, axis: int) -> np.ndarray:
        return np.abs(diff[..., axis]) < self.eps[..., axis]

    def overlaps(self, axis: int, fraction: float) -> np.ndarray:
        return self.overlap[..., axis] > fraction * self.min_ext[..., axis]

    def same_level(self) -> np.ndarray:
        return self.close(self.d_lo, Z)

    def beside(self, axis: int) -> np.ndarray:
        """A's upper face at or before B's lower face along ``axis`` (within EPS): A precedes B."""
        return self.gap[..., axis] >= -self.eps[..., axis]

    def touching(self, axis: int, across: int) -> np.ndarray:
        """A's upper face meets B's lower face along ``axis``, overlapping along ``across`` and in height."""
        return (
            self.close(self.gap, axis)
            & self.overlaps(across, ALPHA)
            & (self.overlap[..., Z] > self.eps[..., Z])
        )

    def near(self, axis: int, across: int, across_fraction: float) -> np.ndarray:
        g = self.gap[..., axis]
        return (
            (g >= self.eps[..., axis])
            & (g < D_NEAR_REL * self.min_ext[..., axis])
            & self.overlaps(across, across_fraction)
            & self.same_level()
        )

    def on_top(self) -> np.ndarray:
        """A rests on B: A's bottom meets B's top and their footprints overlap."""
        a_bottom_to_b_top = self.a_lo[..., Z] - self.b_hi[..., Z]
        return (
            (np.abs(a_bottom_to_b_top) < self.eps[..., Z])
            & (self.overlap[..., X] > self.eps[..., X])
            & (self.overlap[..., Y] > self.eps[..., Y])
        )

    def a_within_b(self) -> np.ndarray:
        """A's x-y footprint lies inside B's (within EPS)."""
        inside = (self.d_lo <= self.eps) & (self.d_hi >= -self.eps)
        return inside[..., X] & inside[..., Y]


# --- pairwise relations -------------------------------------------------------------------------------


def _left_of(g: PairGeometry) -> np.ndarray:
    return (
        g.beside(X)
        & (g.gap[..., X] < GAP_REL * g.min_ext[..., X])
        & g.overlaps(Y, ALPHA)
        & g.same_level()
    )


def _supported_by_fully(g: PairGeometry) -> np.ndarray:
    return g.on_top() & g.a_within_b()


def _supported_by_partially(g: PairGeometry) -> np.ndarray:
    return g.on_top() & ~g.a_within_b()


def _horizontal_aligned(g: PairGeometry) -> np.ndarray:
    same_y = g.close(g.d_center, Y) | g.close(g.d_lo, Y) | g.close(g.d_hi, Y)
    return same_y & g.same_level() & g.beside(X)


def _vertical_aligned_centroid(g: PairGeometry) -> np.ndarray:
    return g.on_top() & g.close(g.d_center, X) & g.close(g.d_center, Y)


def _vertical_aligned_left(g: PairGeometry) -> np.ndarray:
    return g.on_top() & g.close(g.d_lo, X) & g.overlaps(Y, ALPHA)


def _vertical_aligned_right(g: PairGeometry) -> np.ndarray:
    return g.on_top() & g.close(g.d_hi, X) & g.overlaps(Y, ALPHA)


def _touching_along_x(g: PairGeometry) -> np.ndarray:
    return g.touching(X, Y)


def _near_along_x(g: PairGeometry) -> np.ndarray:
    return g.near(X, Y, ALPHA)


def _front_of(g: PairGeometry) -> np.ndarray:
    return (
        g.beside(Y)
        & (g.gap[..., Y] < GAP_REL * g.min_ext[..., Y])
        & g.overlaps(X, BETA)
        & g.same_level()
    )


def _touching_along_y(g: PairGeometry) -> np.ndarray:
    return g.touching(Y, X)


def _near_along_y(g: PairGeometry) -> np.ndarray:
    return g.near(Y, X, ALPHA)


def _depth_aligned(g: PairGeometry) -> np.ndarray:
    same_x = g.close(g.d_center, X) | g.close(g.d_lo, X) | g.close(g.d_hi, X)
    return same_x & g.same_level() & g.beside(Y)


# --- relations with the table (its centre is the structure frame's origin) -------------------------------


def _left_in(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return hi[..., X] < 0.0


def _right_in(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return lo[..., X] > 0.0


def _center_in(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    c = (lo + hi) / 2
    eps = EPS_REL * (hi - lo)
    return (np.abs(c[..., X]) < eps[..., X]) & (np.abs(c[..., Y]) < eps[..., Y])


def _front_in(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return hi[..., Y] < 0.0


def _back_in(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return lo[..., Y] > 0.0


# --- n-ary relations over a group ------------------------------------------------------------------------


def _group_same_level(lo: np.ndarray, hi: np.ndarray) -> bool:
    return np.ptp(lo[:, Z]) < EPS_REL * np.min(hi[:, Z] - lo[:, Z])


def _regular(values: np.ndarray) -> bool:
    """Sorted centre coordinates are evenly spaced (and distinct)."""
    d = np.diff(np.sort(values))
    if len(d) == 0:
        return True
    mean = d.mean()
    return bool(mean > 0 and np.all(np.abs(d - mean) <= SPACING_REL * mean))


def _in_a_line(lo: np.ndarray, hi: np.ndarray, along: int, across: int) -> bool:
    if len(lo) < MIN_LINE or not _group_same_level(lo, hi):
        return False
    c = (lo + hi) / 2
    ext = hi - lo
    if np.ptp(c[:, across]) >= EPS_REL * ext[:, across].min():
        return False
    order = np.argsort(c[:, along])
    lo_s, hi_s, ext_s = lo[order, along], hi[order, along], ext[order, along]
    eps = EPS_REL * np.minimum(ext_s[:-1], ext_s[1:])
    if np.any(lo_s[1:] - hi_s[:-1] < -eps):  # neighbours must not overlap along the line
        return False
    return _regular(c[:, along])


def _horizontal_aligned_in_a_line(lo: np.ndarray, hi: np.ndarray) -> bool:
    return _in_a_line(lo, hi, X, Y)


def _depth_aligned_in_a_line(lo: np.ndarray, hi: np.ndarray) -> bool:
    return _in_a_line(lo, hi, Y, X)


def _clusters_1d(values: np.ndarray, tol: float) -> np.ndarray:
    """Labels of single-linkage clusters of 1D values (gaps larger than ``tol`` split)."""
    order = np.argsort(values)
    splits = np.diff(values[order]) > tol
    labels = np.empty(len(values), dtype=int)
    labels[order] = np.concatenate([[0], np.cumsum(splits)])
    return labels


@dataclass(frozen=True)
class GridLayout:
    rows: np.ndarray  # row index (along y) of each block
    cols: np.ndarray  # column index (along x) of each block
    gaps: np.ndarray  # gaps between grid neighbours along rows and columns


def grid_layout(lo: np.ndarray, hi: np.ndarray) -> GridLayout | None:
    """The rows x columns layout of similar same-level blocks with regular spacing, or None."""
    lo, hi = np.ascontiguousarray(lo, dtype=float), np.ascontiguousarray(hi, dtype=float)
    return _grid_layout_cached(lo.tobytes(), hi.tobytes(), len(lo))


@lru_cache(maxsize=256)  # the four grid relations of one group share one layout
def _grid_layout_cached(lo_bytes: bytes, hi_bytes: bytes, n: int) -> GridLayout | None:
    lo = np.frombuffer(lo_bytes).reshape(n, 3)
    hi = np.frombuffer(hi_bytes).reshape(n, 3)
    if n < MIN_GRID or not _group_same_level(lo, hi):
        return None
    ext = hi - lo
    med = np.median(ext, axis=0)
    if np.any(np.abs(ext[:, :2] - med[:2]) > SIMILAR_SIZE_REL * med[:2]):
        return None
    c = (lo + hi) / 2
    cols = _clusters_1d(c[:, X], EPS_REL * med[X])
    rows = _clusters_1d(c[:, Y], EPS_REL * med[Y])
    n_cols, n_rows = cols.max() + 1, rows.max() + 1
    if n_cols * n_rows != n or len(set(zip(rows.tolist(), cols.tolist()))) != n:
        return None
    col_centres = np.array([c[cols == k, X].mean() for k in range(n_cols)])
    row_centres = np.array([c[rows == k, Y].mean() for k in range(n_rows)])
    if not (_regular(col_centres) and _regular(row_centres)):
        return None
    cell = np.full((n_rows, n_cols), -1)
    cell[rows, cols] = np.arange(n)
    gaps = [lo[cell[:, 1:], X] - hi[cell[:, :-1], X], lo[cell[1:, :], Y] - hi[cell[:-1, :], Y]]
    return GridLayout(rows, cols, np.concatenate([g.ravel() for g in gaps]))


def footprint_fill(lo: np.ndarray, hi: np.ndarray) -> float:
    """Sum of the blocks' x-y footprint areas over their bounding rectangle's area."""
    area = np.prod(hi[:, :2] - lo[:, :2], axis=1).sum()
    bbox = np.prod(hi[:, :2].max(axis=0) - lo[:, :2].min(axis=0))
    return float(area / bbox) if bbox > 0 else 0.0


def _pairwise_overlap_free(lo: np.ndarray, hi: np.ndarray) -> bool:
    g = PairGeometry(lo[:, None], hi[:, None], lo[None], hi[None])
    clash = (g.overlap[..., X] > g.eps[..., X]) & (g.overlap[..., Y] > g.eps[..., Y])
    np.fill_diagonal(clash, False)
    return not clash.any()


def touching_connected(lo: np.ndarray, hi: np.ndarray) -> bool:
    """Every block touches another along x or y, and the touching graph is connected."""
    n = len(lo)
    if n < 2:
        return False
    g = PairGeometry(lo[:, None], hi[:, None], lo[None], hi[None])
    touch = g.touching(X, Y) | g.touching(Y, X)
    touch = touch | touch.T
    reached = np.zeros(n, dtype=bool)
    frontier = [0]
    reached[0] = True
    while frontier:
        k = frontier.pop()
        for j in np.flatnonzero(touch[k] & ~reached):
            reached[j] = True
            frontier.append(j)
    return bool(reached.all())


def _grid_gap_eps(lo: np.ndarray, hi: np.ndarray) -> float:
    return EPS_REL * float(np.min(hi[:, :2] - lo[:, :2]))


def _regular_grid_compact(lo: np.ndarray, hi: np.ndarray) -> bool:
    layout = grid_layout(lo, hi)
    return (
        layout is not None
        and bool(np.all(np.abs(layout.gaps) < _grid_gap_eps(lo, hi)))
        and footprint_fill(lo, hi) >= FILL_COMPACT
    )


def _regular_grid_sparse(lo: np.ndarray, hi: np.ndarray) -> bool:
    layout = grid_layout(lo, hi)
    return layout is not None and bool(np.all(layout.gaps >= _grid_gap_eps(lo, hi)))


def _random_split(lo: np.ndarray, hi: np.ndarray, min_fill: float) -> bool:
    """Common part of the random-split grids: same level, filling at least ``min_fill`` of the bounding
    rectangle, no overlaps, and not a regular grid (cheap tests first)."""
    return (
        len(lo) >= MIN_GRID
        and _group_same_level(lo, hi)
        and footprint_fill(lo, hi) >= min_fill
        and not _regular_grid_compact(lo, hi)
        and not _regular_grid_sparse(lo, hi)
        and _pairwise_overlap_free(lo, hi)
    )


def _random_split_grid_compact(lo: np.ndarray, hi: np.ndarray) -> bool:
    return _random_split(lo, hi, FILL_COMPACT) and touching_connected(lo, hi)


def _random_split_grid_sparse(lo: np.ndarray, hi: np.ndarray) -> bool:
    if not _random_split(lo, hi, FILL_SPARSE):
        return False
    return not (footprint_fill(lo, hi) >= FILL_COMPACT and touching_connected(lo, hi))


# --- refinement: the rows that make each relation hold in the refinement LP ------------------------------
# Each ``add(P, blocks)`` adds its rows to P, the refinement problem of grounding/refine.py, over the block
# indices of one instance (argument order, the table left out). P's sample (P.p) and sizes (P.s) make the
# discrete choices (which side sticks out, which edges align); its building blocks keep the rows inside
# the classifiers' tolerance bands.


@dataclass(frozen=True)
class Refinement:
    """A relation's constraint in the refinement LP."""

    add: Callable  # (problem, blocks) -> None: adds the rows
    rests: bool = False  # A rests on B: B is among A's supports (centre of mass, loads, vertical order)
    precedes: int | None = None  # A precedes B along this axis: the side no-interpenetration keeps


def _across(a: int) -> int:
    return Y if a == X else X


def _lp_supported_fully(P, blocks) -> None:
    i, j = blocks
    P.rests_on(i, j)
    P.inside(i, j)


def _lp_supported_partially(P, blocks) -> None:
    i, j = blocks
    P.rests_on(i, j)
    e = P.eps
    for a in (X, Y):  # keep sticking out on the side the sample sticks out
        if P.p[i, a] + P.s[i, a] / 2 > P.p[j, a] + P.s[j, a] / 2 + e(i, j, a):
            P.ge(P.hi(i, a) - P.hi(j, a) - 1.5 * e(i, j, a))
        elif P.p[i, a] - P.s[i, a] / 2 < P.p[j, a] - P.s[j, a] / 2 - e(i, j, a):
            P.le(P.lo(i, a) - P.lo(j, a) + 1.5 * e(i, j, a))


def _lp_stacked(*aligned: tuple[int, str]) -> Refinement:
    """A rests on B, their (axis, "centre" | "lo" | "hi") coinciding."""

    def add(P, blocks) -> None:
        i, j = blocks
        P.rests_on(i, j)
        for a, which in aligned:
            P.align(i, j, a, which)

    return Refinement(add, rests=True)


def _lp_beside(a: int, then: Callable) -> Refinement:
    """A before B along ``a`` on the same level, then ``then(P, i, j, across)``."""

    def add(P, blocks) -> None:
        i, j = blocks
        P.same_level(i, j)
        P.ge(P.gap(i, j, a))
        then(P, i, j, _across(a))

    return Refinement(add, precedes=a)


def _lp_just_beside(a: int, across_fraction: float) -> Refinement:
    """left-of, front-of: a gap under GAP, overlapping across by the fraction."""

    def then(P, i, j, across) -> None:
        P.le(P.gap(i, j, a) - 0.9 * GAP_REL * min(P.s[i, a], P.s[j, a]))
        P.overlap_share(i, j, across, across_fraction)

    return _lp_beside(a, then)


def _lp_near(a: int) -> Refinement:
    def then(P, i, j, across) -> None:
        P.apart(i, j, a)
        P.le(P.gap(i, j, a) - 0.8 * D_NEAR_REL * min(P.s[i, a], P.s[j, a]))
        P.overlap_share(i, j, across, ALPHA)

    return _lp_beside(a, then)


def _lp_aligned_beside(a: int) -> Refinement:
    """A centre or side in line across (the closest in the sample)."""
    return _lp_beside(a, lambda P, i, j, across: P.align(i, j, across))


def _lp_touching(a: int) -> Refinement:
    def add(P, blocks) -> None:
        i, j = blocks
        P.eq(P.gap(i, j, a))
        P.overlap_share(i, j, _across(a), ALPHA)
        P.overlap_at_least(i, j, Z, 1.5 * P.eps(i, j, Z))

    return Refinement(add, precedes=a)


def _lp_table_side(a: int, side: int) -> Refinement:
    def add(P, blocks) -> None:
        P.off_centre(blocks[0], a, side)

    return Refinement(add)


def _lp_center_in(P, blocks) -> None:
    i = blocks[0]
    for a in (X, Y):
        P.le(P.c(i, a) - 0.5 * EPS_REL * P.s[i, a])
        P.ge(P.c(i, a) + 0.5 * EPS_REL * P.s[i, a])


def _lp_line(along: int) -> Refinement:
    """Neighbours in sample order: same level, in line across, one common spacing, not overlapping."""
    across = _across(along)

    def add(P, blocks) -> None:
        order = sorted(blocks, key=lambda i: P.p[i, along])
        spacing = P.new_var()
        for a, b in zip(order[:-1], order[1:]):
            P.same_level(a, b)
            P.eq(P.c(a, across) - P.c(b, across))
            P.eq(P.c(b, along) - P.c(a, along) - spacing)
            P.ge(P.gap(a, b, along))

    return Refinement(add)


def _lp_grid(compact: bool) -> Refinement:
    """The sample's columns share x and rows share y; neighbours touch (compact) or stand apart (sparse)."""

    def add(P, blocks) -> None:
        idx = np.array(blocks)
        med = np.median(P.s[idx], axis=0)
        cols = _clusters_1d(P.p[idx, X], 0.5 * med[X])
        rows = _clusters_1d(P.p[idx, Y], 0.5 * med[Y])
        for a, b in zip(idx[:-1], idx[1:]):
            P.same_level(int(a), int(b))
        for labels, axis, other in ((cols, X, Y), (rows, Y, X)):
            for k in range(labels.max() + 1):
                members = idx[labels == k]
                for a, b in zip(members[:-1], members[1:]):
                    P.eq(P.c(int(a), axis) - P.c(int(b), axis))
            for k in range(labels.max() + 1):
                members = sorted(idx[labels == k], key=lambda i: P.p[i, other])
                for a, b in zip(members[:-1], members[1:]):
                    if compact:
                        P.eq(P.gap(int(a), int(b), other))
                    else:
                        P.apart(int(a), int(b), other)

    return Refinement(add)


def _lp_none(P, blocks) -> None:
    """An irregular tiling has no linear form: the sample's layout and no-interpenetration keep it."""


# --- the library ------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GeometricRelation:
    """One relation: its name, plane, kind of arguments, classifier h_R and refinement constraint."""

    name: str
    view: str  # "front" (x-z plane, readable from a sketch) or "depth" (x-y plane)
    kind: str  # "pair" (A, B) | "table" (block, table) | "group" (n blocks)
    classifier: Callable
    description: str
    refine: Refinement | None = None

    def __post_init__(self):
        if not isinstance(self.refine, Refinement):
            raise ValueError(f"relation {self.name!r} has no refinement constraint (refine=Refinement(...))")

    @property
    def arity(self) -> int | None:
        """2 for pairs and table relations; None (variable) for groups."""
        return None if self.kind == "group" else 2


def _rel(name, view, kind, fn, refine, description) -> GeometricRelation:
    if callable(refine):
        refine = Refinement(refine)
    return GeometricRelation(name, view, kind, fn, description, refine)


GEOMETRIC_RELATIONS: dict[str, GeometricRelation] = {
    r.name: r
    for r in [
        # front view (x-z plane): 13
        _rel("left-of", "front", "pair", _left_of, _lp_just_beside(X, ALPHA),
             "A is just left of B on the same level"),
        _rel("left-in", "front", "table", _left_in, _lp_table_side(X, -1),
             "the block lies left of the table centre"),
        _rel("right-in", "front", "table", _right_in, _lp_table_side(X, +1),
             "the block lies right of the table centre"),
        _rel("center-in", "front", "table", _center_in, _lp_center_in, "the block is centred on the table"),
        _rel("supported-by-partially", "front", "pair", _supported_by_partially, Refinement(_lp_supported_partially, rests=True),
             "A rests on B, partly over it"),
        _rel("supported-by-fully", "front", "pair", _supported_by_fully, Refinement(_lp_supported_fully, rests=True),
             "A rests on B, entirely over it"),
        _rel("horizontal-aligned", "front", "pair", _horizontal_aligned, _lp_aligned_beside(X),
             "A and B side by side at the same depth"),
        _rel("vertical-aligned-centroid", "front", "pair", _vertical_aligned_centroid,
             _lp_stacked((X, "centre"), (Y, "centre")), "A on B, centres aligned"),
        _rel("vertical-aligned-left", "front", "pair", _vertical_aligned_left, _lp_stacked((X, "lo")),
             "A on B, left sides aligned"),
        _rel("vertical-aligned-right", "front", "pair", _vertical_aligned_right, _lp_stacked((X, "hi")),
             "A on B, right sides aligned"),
        _rel("horizontal-aligned-in-a-line", "front", "group", _horizontal_aligned_in_a_line, _lp_line(X),
             "a regular row"),
        _rel("touching-along-x", "front", "pair", _touching_along_x, _lp_touching(X),
             "A's right face meets B's left face"),
        _rel("near-along-x", "front", "pair", _near_along_x, _lp_near(X),
             "A is left of B with a small gap"),
        # depth (x-y plane): 11
        _rel("front-of", "depth", "pair", _front_of, _lp_just_beside(Y, BETA),
             "A is just in front of B on the same level"),
        _rel("front-in", "depth", "table", _front_in, _lp_table_side(Y, -1),
             "the block lies in front of the table centre"),
        _rel("back-in", "depth", "table", _back_in, _lp_table_side(Y, +1),
             "the block lies behind the table centre"),
        _rel("touching-along-y", "depth", "pair", _touching_along_y, _lp_touching(Y),
             "A's back face meets B's front face"),
        _rel("near-along-y", "depth", "pair", _near_along_y, _lp_near(Y),
             "A is in front of B with a small gap"),
        _rel("depth-aligned", "depth", "pair", _depth_aligned, _lp_aligned_beside(Y),
             "A in front of B, x centres or sides aligned"),
        _rel("depth-aligned-in-a-line", "depth", "group", _depth_aligned_in_a_line, _lp_line(Y),
             "a regular file front to back"),
        _rel("regular-grid-sparse", "depth", "group", _regular_grid_sparse, _lp_grid(compact=False),
             "a regular grid with gaps"),
        _rel("regular-grid-compact", "depth", "group", _regular_grid_compact, _lp_grid(compact=True),
             "a regular grid, blocks touching"),
        _rel("random-split-grid-sparse", "depth", "group", _random_split_grid_sparse, _lp_none,
             "an irregular near-cover"),
        _rel("random-split-grid-compact", "depth", "group", _random_split_grid_compact, _lp_none,
             "an irregular tiling"),
    ]
}
FRONT_VIEW_RELATIONS = [n for n, r in GEOMETRIC_RELATIONS.items() if r.view == "front"]
DEPTH_RELATIONS = [n for n, r in GEOMETRIC_RELATIONS.items() if r.view == "depth"]


def pair_holds(name: str, a_lo, a_hi, b_lo, b_hi) -> np.ndarray:
    """h_R(A, B) for a pairwise relation, broadcast over leading axes."""
    rel = GEOMETRIC_RELATIONS[name]
    if rel.kind != "pair":
        raise ValueError(f"{name} is not a pairwise relation")
    return rel.classifier(PairGeometry(*(np.asarray(v, dtype=float) for v in (a_lo, a_hi, b_lo, b_hi))))


def pair_matrix(name: str, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """N x N matrix M with M[i, j] = h_R(block i, block j); the diagonal is False."""
    m = pair_holds(name, lo[:, None], hi[:, None], lo[None], hi[None])
    np.fill_diagonal(m, False)
    return m


def table_holds(name: str, lo, hi) -> np.ndarray:
    """h_R(block, table), vectorised over blocks."""
    rel = GEOMETRIC_RELATIONS[name]
    if rel.kind != "table":
        raise ValueError(f"{name} is not a relation with the table")
    return rel.classifier(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float))


def group_holds(name: str, lo, hi) -> bool:
    """h_R(o_1, ..., o_n) for an n-ary relation over the given (n, 3) boxes (order does not matter)."""
    rel = GEOMETRIC_RELATIONS[name]
    if rel.kind != "group":
        raise ValueError(f"{name} is not an n-ary relation")
    return bool(rel.classifier(np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)))


def relation_holds(name: str, lo: np.ndarray, hi: np.ndarray) -> bool:
    """h_R over one argument tuple given as (k, 3) boxes in argument order (the table is implicit)."""
    rel = GEOMETRIC_RELATIONS[name]
    if rel.kind == "pair":
        return bool(pair_holds(name, lo[0], hi[0], lo[1], hi[1]))
    if rel.kind == "table":
        return bool(table_holds(name, lo[0], hi[0]))
    return group_holds(name, lo, hi)
