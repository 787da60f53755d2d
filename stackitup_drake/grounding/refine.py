"""Exact refinement of sampled poses: a linear program, so small diffusion errors do not decide stability.

Given sampled centroids and the relation graph, find the nearest positions (L1) such that

- every relation of the graph holds with a margin inside its classifier's tolerances (supported blocks
  touch exactly, touching faces meet, aligned edges coincide, rows are evenly spaced, ...);
- each supported block's centre of mass lies over its supports with a safety margin;
- no two blocks interpenetrate: pairs side by side are kept apart along the axis and on the side the
  graph's relations say (left-of, touching-along-y, ...), else on the side that separates them most in
  the sample; a pair where one rests on the other (directly or not), or one lies over the other in the
  sample, keeps that vertical order;
- every block lies inside the workspace and rests on the table or on its supports.

The sample fixes the discrete choices (which side, which axis, which edges align); the LP fixes the
numbers. Relation constraints are soft (an L1 slack with a large weight), so a graph that asks for the
impossible still gets the closest arrangement; the physical ones (no interpenetration, workspace) are hard.
Finally every block is dropped straight down onto whatever lies below it, so nothing floats.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix

from stackitup_drake.relations.geometric import TABLE
from stackitup_drake.relations.tolerances import ALPHA, BETA, D_NEAR_REL, EPS_REL, GAP_REL
from stackitup_drake.synth.generator import WORKSPACE_HI, WORKSPACE_LO

X, Y, Z = 0, 1, 2
SLACK_WEIGHT = 100.0  # cost of violating a relation by 1 m, against 1 per metre moved
COM_MARGIN = 0.006  # centre of mass this far inside its supports (the LP judge's knife edge is 2.5 mm)
SIDE_MARGIN = 0.002  # gaps at least this big read as "apart"; inside tolerance bands by this much


@dataclass
class _Rows:
    """Sparse linear rows over the variables; ``soft`` rows get a penalised slack."""

    rows: list[tuple[dict[int, float], float, str, float]] = field(default_factory=list)

    def add(self, coefs: dict[int, float], rhs: float, sense: str, soft: bool | float = True) -> None:
        """sense "<=" or "=="; soft: False (hard), True (SLACK_WEIGHT) or the slack's own weight."""
        weight = SLACK_WEIGHT if soft is True else float(soft)
        self.rows.append((coefs, rhs, sense, weight))


class _Expr:
    """An affine expression sum(coef * var) + const."""

    def __init__(self, coefs: dict[int, float] | None = None, const: float = 0.0):
        self.coefs = dict(coefs or {})
        self.const = const

    def __add__(self, other):
        if isinstance(other, _Expr):
            c = dict(self.coefs)
            for k, v in other.coefs.items():
                c[k] = c.get(k, 0.0) + v
            return _Expr(c, self.const + other.const)
        return _Expr(self.coefs, self.const + other)

    def __sub__(self, other):
        return self + (other * -1.0 if isinstance(other, _Expr) else -other)

    def __mul__(self, k: float):
        return _Expr({i: v * k for i, v in self.coefs.items()}, self.const * k)


class _Problem:
    def __init__(self, sample: np.ndarray, sizes: np.ndarray):
        self.p = sample
        self.s = sizes
        self.n = len(sample)
        self.rows = _Rows()
        self.extra = 0  # extra variables (row spacings), after the 3N centroids
        self.com_weight = SLACK_WEIGHT
        self.hidden_rows: set[int] = set()
        self.loads: dict[int, list[int]] = {}  # block -> itself and every block resting on it (see _loads)

    def c(self, i: int, a: int) -> _Expr:
        return _Expr({3 * i + a: 1.0})

    def lo(self, i: int, a: int) -> _Expr:
        return self.c(i, a) - self.s[i, a] / 2

    def hi(self, i: int, a: int) -> _Expr:
        return self.c(i, a) + self.s[i, a] / 2

    def new_var(self) -> _Expr:
        k = 3 * self.n + self.extra
        self.extra += 1
        return _Expr({k: 1.0})

    def le(self, e: _Expr, soft: bool | float = True) -> None:  # e <= 0
        self.rows.add(e.coefs, -e.const, "<=", soft)

    def ge(self, e: _Expr, soft: bool | float = True) -> None:  # e >= 0
        self.le(e * -1.0, soft)

    def eq(self, e: _Expr, soft: bool | float = True) -> None:  # e == 0
        self.rows.add(e.coefs, -e.const, "==", soft)

    # --- geometric building blocks -----------------------------------------------------------------

    def eps(self, i: int, j: int, a: int) -> float:
        return EPS_REL * min(self.s[i, a], self.s[j, a])

    def overlap_at_least(self, i: int, j: int, a: int, amount: float) -> None:
        """min(hi_i, hi_j) - max(lo_i, lo_j) >= amount, as four linear rows."""
        for u in (self.hi(i, a), self.hi(j, a)):
            for v in (self.lo(i, a), self.lo(j, a)):
                self.ge(u - v - amount)

    def rests_on(self, i: int, j: int) -> None:
        self.eq(self.lo(i, Z) - self.hi(j, Z))
        for a in (X, Y):
            self.overlap_at_least(i, j, a, 1.5 * self.eps(i, j, a) + SIDE_MARGIN)

    def inside(self, i: int, j: int, axes=(X, Y)) -> None:
        """i's footprint within j's along the axes where i is not larger."""
        for a in axes:
            if self.s[i, a] <= self.s[j, a] + 1e-9:
                self.ge(self.lo(i, a) - self.lo(j, a))
                self.le(self.hi(i, a) - self.hi(j, a))

    def same_level(self, i: int, j: int) -> None:
        self.eq(self.lo(i, Z) - self.lo(j, Z))

    def gap(self, i: int, j: int, a: int) -> _Expr:
        """lo_j - hi_i along a (positive when i precedes j)."""
        return self.lo(j, a) - self.hi(i, a)

    def align(self, i: int, j: int, a: int, which: str | None = None) -> None:
        """Centres, low faces or high faces of i and j coincide along a (the closest in the sample)."""
        options = {
            "centre": (self.c(i, a) - self.c(j, a), self.p[i, a] - self.p[j, a]),
            "lo": (self.lo(i, a) - self.lo(j, a), (self.p[i, a] - self.s[i, a] / 2) - (self.p[j, a] - self.s[j, a] / 2)),
            "hi": (self.hi(i, a) - self.hi(j, a), (self.p[i, a] + self.s[i, a] / 2) - (self.p[j, a] + self.s[j, a] / 2)),
        }
        key = which or min(options, key=lambda k: abs(options[k][1]))
        self.eq(options[key][0])

    def load_centre(self, i: int, a: int) -> _Expr:
        """Centre of mass along a of i and everything the graph rests on it (uniform density)."""
        load = self.loads.get(i, [i])
        volume = np.prod(self.s[load], axis=1)
        out = _Expr()
        for k, w in zip(load, volume / volume.sum()):
            out = out + self.c(k, a) * float(w)
        return out

    def com_over(self, i: int, supports: list[int]) -> None:
        """The centre of mass of i and its load over the supports' extent (the extreme supports of the
        sample), with a margin; at the full weight when a support is hidden (free to move, and there to
        hold i)."""
        weight = SLACK_WEIGHT if any(j in self.hidden_rows for j in supports) else self.com_weight
        for a in (X, Y):
            left = min(supports, key=lambda j: self.p[j, a] - self.s[j, a] / 2)
            right = max(supports, key=lambda j: self.p[j, a] + self.s[j, a] / 2)
            margin = min(COM_MARGIN, 0.3 * min(self.s[left, a], self.s[right, a]))
            centre = self.load_centre(i, a)
            self.ge(centre - self.lo(left, a) - margin, weight)
            self.le(centre - self.hi(right, a) + margin, weight)

    def sides(self, i: int, j: int) -> tuple[int, int, int]:
        """(axis, first, second): the axis and order along which the sample separates i and j most."""
        best = None
        for a in (X, Y, Z):
            for first, second in ((i, j), (j, i)):
                g = (self.p[second, a] - self.s[second, a] / 2) - (self.p[first, a] + self.s[first, a] / 2)
                g /= min(self.s[i, a], self.s[j, a])
                if best is None or g > best[0]:
                    best = (g, a, first, second)
        return best[1], best[2], best[3]


def _pair_relation(P: _Problem, name: str, i: int, j: int) -> None:
    e = P.eps
    if name in ("supported-by-fully", "supported-by-partially", "vertical-aligned-centroid",
                "vertical-aligned-left", "vertical-aligned-right"):
        P.rests_on(i, j)
    if name == "supported-by-fully":
        P.inside(i, j)
    elif name == "supported-by-partially":
        for a in (X, Y):  # keep sticking out on the side the sample sticks out
            if P.p[i, a] + P.s[i, a] / 2 > P.p[j, a] + P.s[j, a] / 2 + e(i, j, a):
                P.ge(P.hi(i, a) - P.hi(j, a) - 1.5 * e(i, j, a))
            elif P.p[i, a] - P.s[i, a] / 2 < P.p[j, a] - P.s[j, a] / 2 - e(i, j, a):
                P.le(P.lo(i, a) - P.lo(j, a) + 1.5 * e(i, j, a))
    elif name == "vertical-aligned-centroid":
        P.align(i, j, X, "centre")
        P.align(i, j, Y, "centre")
    elif name == "vertical-aligned-left":
        P.align(i, j, X, "lo")
    elif name == "vertical-aligned-right":
        P.align(i, j, X, "hi")
    elif name in ("left-of", "front-of", "near-along-x", "near-along-y", "horizontal-aligned", "depth-aligned"):
        a = X if name in ("left-of", "near-along-x", "horizontal-aligned") else Y
        across = Y if a == X else X
        P.same_level(i, j)
        P.ge(P.gap(i, j, a))
        if name in ("left-of", "front-of"):
            P.le(P.gap(i, j, a) - 0.9 * GAP_REL * min(P.s[i, a], P.s[j, a]))
            P.overlap_at_least(i, j, across, (ALPHA if a == X else BETA) * min(P.s[i, across], P.s[j, across]) * 1.1)
        elif name.startswith("near"):
            P.ge(P.gap(i, j, a) - 1.3 * e(i, j, a) - SIDE_MARGIN)
            P.le(P.gap(i, j, a) - 0.8 * D_NEAR_REL * min(P.s[i, a], P.s[j, a]))
            P.overlap_at_least(i, j, across, ALPHA * min(P.s[i, across], P.s[j, across]) * 1.1)
        else:  # aligned across the row
            P.align(i, j, across)
    elif name in ("touching-along-x", "touching-along-y"):
        a = X if name.endswith("x") else Y
        across = Y if a == X else X
        P.eq(P.gap(i, j, a))
        P.overlap_at_least(i, j, across, ALPHA * min(P.s[i, across], P.s[j, across]) * 1.1)
        P.overlap_at_least(i, j, Z, 1.5 * e(i, j, Z))


def _table_relation(P: _Problem, name: str, i: int) -> None:
    m = SIDE_MARGIN
    if name == "left-in":
        P.le(P.hi(i, X) + m)
    elif name == "right-in":
        P.ge(P.lo(i, X) - m)
    elif name == "front-in":
        P.le(P.hi(i, Y) + m)
    elif name == "back-in":
        P.ge(P.lo(i, Y) - m)
    elif name == "center-in":
        for a in (X, Y):
            P.le(P.c(i, a) - 0.5 * EPS_REL * P.s[i, a])
            P.ge(P.c(i, a) + 0.5 * EPS_REL * P.s[i, a])


def _line(P: _Problem, blocks: list[int], along: int) -> None:
    across = Y if along == X else X
    order = sorted(blocks, key=lambda i: P.p[i, along])
    spacing = P.new_var()
    for a, b in zip(order[:-1], order[1:]):
        P.same_level(a, b)
        P.eq(P.c(a, across) - P.c(b, across))
        P.eq(P.c(b, along) - P.c(a, along) - spacing)
        P.ge(P.gap(a, b, along))


def _grid(P: _Problem, blocks: list[int], compact: bool) -> None:
    from stackitup_drake.relations.geometric import _clusters_1d

    idx = np.array(blocks)
    med = np.median(P.s[idx], axis=0)
    cols = _clusters_1d(P.p[idx, X], 0.5 * med[X])
    rows = _clusters_1d(P.p[idx, Y], 0.5 * med[Y])
    for a, b in zip(idx[:-1], idx[1:]):
        P.same_level(int(a), int(b))
    for labels, axis, other in ((cols, X, Y), (rows, Y, X)):
        for k in range(labels.max() + 1):  # one column shares x (one row shares y)
            members = idx[labels == k]
            for a, b in zip(members[:-1], members[1:]):
                P.eq(P.c(int(a), axis) - P.c(int(b), axis))
        # neighbours along the other axis: touching (compact) or apart (sparse)
        for k in range(labels.max() + 1):
            members = sorted(idx[labels == k], key=lambda i: P.p[i, other])
            for a, b in zip(members[:-1], members[1:]):
                if compact:
                    P.eq(P.gap(int(a), int(b), other))
                else:
                    P.ge(P.gap(int(a), int(b), other) - 1.3 * P.eps(int(a), int(b), other) - SIDE_MARGIN)


def _pattern(P: _Problem, name: str, base: list[int], top: list[int]) -> None:
    from stackitup_drake.relations.patterns import STABILITY_PATTERNS

    p = STABILITY_PATTERNS[name]
    for t in top:
        under = [b for b in base if _overlaps_xy(P, t, b)] or base
        for b in under:
            P.rests_on(t, b)
            if p.contact == "fully":
                P.inside(t, b)
            elif p.contact == "covers":
                P.inside(b, t)
        P.com_over(t, under)
    if p.tops_within_bases:
        for t in top:
            for a in (X, Y):
                left = min(base, key=lambda j: P.p[j, a] - P.s[j, a] / 2)
                right = max(base, key=lambda j: P.p[j, a] + P.s[j, a] / 2)
                P.ge(P.lo(t, a) - P.lo(left, a))
                P.le(P.hi(t, a) - P.hi(right, a))
    for tier, clauses in ((base, p.base_clauses), (top, p.top_clauses)):
        for clause in clauses:
            if clause.relations == ("touching-along-x", "touching-along-y"):
                for a, b in zip(tier[:-1], tier[1:]):
                    axis, first, second = P.sides(a, b)
                    if axis != Z:
                        gap = P.gap(first, second, axis)
                        if clause.negate:
                            P.ge(gap - 1.3 * P.eps(first, second, axis) - SIDE_MARGIN)
                        else:
                            P.eq(gap)


def _overlaps_xy(P: _Problem, i: int, j: int) -> bool:
    d = np.minimum(P.p[i, :2] + P.s[i, :2] / 2, P.p[j, :2] + P.s[j, :2] / 2) - np.maximum(
        P.p[i, :2] - P.s[i, :2] / 2, P.p[j, :2] - P.s[j, :2] / 2
    )
    return bool(np.all(d > 0))


def refine(
    sample_m: np.ndarray, sizes_m: np.ndarray, relations: list, ids: list[int] | None = None,
    com_weight: float = SLACK_WEIGHT, floating: dict[int, float] | None = None,
    hidden: set[int] | frozenset = frozenset(),
    target_m: np.ndarray | None = None,
) -> np.ndarray:
    """Nearest positions (N, 3) to ``sample_m`` that satisfy ``relations`` (RelationInstance objects
    over block ids ``ids``, default 0..N-1) and physics as described in the module docstring.

    ``com_weight``: the cost of a centre of mass outside its supports, per metre. The default weighs it
    like a relation, so blocks move to stand; a small weight keeps the relations and the sample's layout
    and leaves an overhang for hidden supports to fix. ``floating`` maps block ids the sketch shows
    resting on nothing to their drawn centre heights: they stay there (not dropped) for hidden supports
    to fill the gap under them. A block resting on any of the ``hidden`` block ids (supports the sketch
    does not show, free to move) always gets the full centre-of-mass weight: that is what they are for.
    ``target_m`` (N, 3), when given, is what the positions are kept near instead of the sample (the
    sample still makes the discrete choices: sides, order, which edges align)."""
    sample = np.asarray(sample_m, dtype=float).copy()
    sizes = np.asarray(sizes_m, dtype=float)
    n = len(sample)
    index = {b: k for k, b in enumerate(ids if ids is not None else range(n))}
    sample[:, Z] = np.maximum(sample[:, Z], sizes[:, Z] / 2)
    P = _Problem(sample, sizes)
    P.com_weight = com_weight
    P.hidden_rows = {index[b] for b in hidden if b in index}
    supported: dict[int, list[int]] = {}
    for r in relations:
        args = [index[a] for a in r.args if a != TABLE]
        if r.type.startswith(("supported-by", "vertical-aligned")):
            supported.setdefault(args[0], []).append(args[1])
        if r.base:
            for t in r.top:
                supported.setdefault(index[t], []).extend(index[b] for b in r.base)
    P.loads = _loads(supported, n)
    for r in relations:
        args = [index[a] for a in r.args if a != TABLE]
        if TABLE in r.args:
            _table_relation(P, r.type, args[0])
        elif r.base or r.top:
            _pattern(P, r.type, [index[b] for b in r.base], [index[t] for t in r.top])
        elif r.type.endswith("in-a-line"):
            _line(P, args, X if r.type.startswith("horizontal") else Y)
        elif r.type.startswith("regular-grid"):
            _grid(P, args, compact=r.type.endswith("compact"))
        elif len(args) == 2:
            _pair_relation(P, r.type, args[0], args[1])
    hover = {index[b]: z for b, z in (floating or {}).items() if b in index}
    for i in range(n):
        if i in hover:
            P.eq(P.c(i, Z) - hover[i])
        elif i in supported:
            P.com_over(i, sorted(set(supported[i])))
        else:
            P.eq(P.lo(i, Z), soft=True)  # nothing under it in the graph: on the table
        for a in range(3):  # inside the workspace
            P.ge(P.lo(i, a) - WORKSPACE_LO[a], soft=False)
            P.le(P.hi(i, a) - WORKSPACE_HI[a], soft=False)
    related = {tuple(sorted((index[a], index[b]))) for r in relations for a in r.args for b in r.args
               if a != TABLE and b != TABLE and a != b}
    implied = _implied_sides(relations, index)
    for i in range(n):
        for j in range(i + 1, n):
            above, below = j in P.loads[i], i in P.loads[j]
            if above != below:  # one rests on the other, directly or through others: it stays above
                lower, upper = (i, j) if above else (j, i)
                P.ge(P.gap(lower, upper, Z), soft=False)
                continue
            if above:
                continue  # a cycle of supports (a contradictory graph): left to the soft contacts
            z_overlap = min(sample[i, Z] + sizes[i, Z] / 2, sample[j, Z] + sizes[j, Z] / 2) - max(
                sample[i, Z] - sizes[i, Z] / 2, sample[j, Z] - sizes[j, Z] / 2)
            if z_overlap <= 0 and (i, j) not in related:
                if _overlaps_xy(P, i, j):  # one above the other in the sample: it must not sink into it
                    lower, upper = (i, j) if sample[i, Z] < sample[j, Z] else (j, i)
                    P.ge(P.gap(lower, upper, Z), soft=False)
                continue
            axis, first, second = implied.get((i, j)) or P.sides(i, j)
            P.ge(P.gap(first, second, axis), soft=axis == Z)
    target = sample if target_m is None else np.asarray(target_m, dtype=float)
    solution = _solve(P, target)
    return _settle(solution, sizes, keep=set(hover))


def _loads(supported: dict[int, list[int]], n: int) -> dict[int, list[int]]:
    """Block -> itself and every block the graph rests on it, directly or through others."""
    above: dict[int, set[int]] = {i: set() for i in range(n)}
    for upper, supports in supported.items():
        for lower in supports:
            above[lower].add(upper)
    loads = {}
    for i in range(n):
        seen, stack = {i}, [i]
        while stack:
            for j in above[stack.pop()] - seen:
                seen.add(j)
                stack.append(j)
        loads[i] = sorted(seen)
    return loads


# Pair relations that say on which side of i block j lies: (axis, i first). Where the graph says it, the
# sample does not get to choose: a sample that has the pair the other way round would otherwise have the
# hard no-interpenetration row contradict the relation.
_SIDE_OF = {
    "left-of": X, "near-along-x": X, "horizontal-aligned": X, "touching-along-x": X,
    "front-of": Y, "near-along-y": Y, "depth-aligned": Y, "touching-along-y": Y,
}


def _implied_sides(relations: list, index: dict) -> dict[tuple[int, int], tuple[int, int, int]]:
    """(i, j) with i < j -> (axis, first, second) for the pairs whose separation the graph fixes."""
    out: dict[tuple[int, int], tuple[int, int, int]] = {}
    for r in relations:
        if r.type in _SIDE_OF and TABLE not in r.args:
            i, j = index[r.args[0]], index[r.args[1]]
            out.setdefault((min(i, j), max(i, j)), (_SIDE_OF[r.type], i, j))
    return out


def _solve(P: _Problem, sample: np.ndarray) -> np.ndarray:
    n_pos = 3 * P.n
    n_core = n_pos + P.extra
    soft_rows = [k for k, r in enumerate(P.rows.rows) if r[3] > 0]
    n_soft = len(soft_rows)
    eq_soft = [k for k in soft_rows if P.rows.rows[k][2] == "=="]
    # variables: positions, extras, |p - sample| (n_pos), slack per soft row, extra negative slack for equalities
    n_var = n_core + n_pos + n_soft + len(eq_soft)
    cost = np.zeros(n_var)
    weights = np.tile([1.0, 1.0, 0.1], P.n)  # moving in z is cheap: supports decide the height
    cost[n_core : n_core + n_pos] = weights
    cost[n_core + n_pos : n_core + n_pos + n_soft] = [P.rows.rows[k][3] for k in soft_rows]
    cost[n_core + n_pos + n_soft :] = [P.rows.rows[k][3] for k in eq_soft]
    ub_r, ub_c, ub_v, ub_b = [], [], [], []
    eq_r, eq_c, eq_v, eq_b = [], [], [], []
    slack_of = {k: n_core + n_pos + s for s, k in enumerate(soft_rows)}
    neg_slack_of = {k: n_core + n_pos + n_soft + s for s, k in enumerate(eq_soft)}
    for k, (coefs, rhs, sense, soft) in enumerate(P.rows.rows):
        if sense == "<=":
            r = len(ub_b)
            for v, c in coefs.items():
                ub_r.append(r), ub_c.append(v), ub_v.append(c)
            if k in slack_of:
                ub_r.append(r), ub_c.append(slack_of[k]), ub_v.append(-1.0)
            ub_b.append(rhs)
        else:
            r = len(eq_b)
            for v, c in coefs.items():
                eq_r.append(r), eq_c.append(v), eq_v.append(c)
            if k in slack_of:
                eq_r += [r, r]
                eq_c += [slack_of[k], neg_slack_of[k]]
                eq_v += [-1.0, 1.0]
            eq_b.append(rhs)
    # |p - sample| <= d:  p - d <= sample,  -p - d <= -sample
    flat = sample.reshape(-1)
    for v in range(n_pos):
        r = len(ub_b)
        ub_r += [r, r]
        ub_c += [v, n_core + v]
        ub_v += [1.0, -1.0]
        ub_b.append(flat[v])
        r += 1
        ub_r += [r, r]
        ub_c += [v, n_core + v]
        ub_v += [-1.0, -1.0]
        ub_b.append(-flat[v])
    a_ub = coo_matrix((ub_v, (ub_r, ub_c)), shape=(len(ub_b), n_var)).tocsr()
    a_eq = coo_matrix((eq_v, (eq_r, eq_c)), shape=(len(eq_b), n_var)).tocsr() if eq_b else None
    bounds = [(None, None)] * n_core + [(0, None)] * (n_var - n_core)
    res = linprog(cost, A_ub=a_ub, b_ub=np.array(ub_b), A_eq=a_eq, b_eq=np.array(eq_b) if eq_b else None,
                  bounds=bounds, method="highs")
    if res.status != 0:  # the hard rows conflict (should not happen): keep the sample
        return sample
    return res.x[:n_pos].reshape(P.n, 3)


def _settle(positions: np.ndarray, sizes: np.ndarray, keep: set[int] = frozenset()) -> np.ndarray:
    """Drop every block (but those in ``keep``) straight down onto the highest block below it (or the
    table), lowest first."""
    p = positions.copy()
    lo = p - sizes / 2
    order = np.argsort(lo[:, Z])
    placed: list[int] = []
    for i in order:
        floor = 0.0
        for j in placed:
            d = np.minimum(p[i, :2] + sizes[i, :2] / 2, p[j, :2] + sizes[j, :2] / 2) - np.maximum(
                p[i, :2] - sizes[i, :2] / 2, p[j, :2] - sizes[j, :2] / 2)
            top_j = p[j, Z] + sizes[j, Z] / 2
            if np.all(d > 1e-6) and top_j <= p[i, Z] + 1e-9:
                floor = max(floor, top_j)
        if i not in keep:
            p[i, Z] = floor + sizes[i, Z] / 2
        placed.append(int(i))
    return p
