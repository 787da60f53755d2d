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

Each relation's rows come from its registry entry (``GeometricRelation.refine`` in relations/geometric.py;
a stability pattern's from its descriptors); a relation the registry does not know is an error. The sample
fixes the discrete choices (which side, which axis, which edges align); the LP fixes the numbers. Relation
constraints are soft (an L1 slack with a large weight), so a graph that asks for the impossible still gets
the closest arrangement; the physical ones (no interpenetration, workspace) are hard.
Finally every block is dropped straight down onto whatever lies below it, so nothing floats.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import linprog
from scipy.sparse import coo_matrix

from stackitup_drake.blocks import X, Y, Z
from stackitup_drake.relations.geometric import GEOMETRIC_RELATIONS, TABLE, Refinement
from stackitup_drake.relations.patterns import STABILITY_PATTERNS, TOUCHING, StabilityPattern
from stackitup_drake.relations.tolerances import EPS_REL
from stackitup_drake.synth.generator import WORKSPACE_HI, WORKSPACE_LO

SLACK_WEIGHT = 100.0  # cost of violating a relation by 1 m, against 1 per metre moved
COM_MARGIN = 0.006  # centre of mass this far inside its supports (the LP judge's knife edge is 2.5 mm)
SIDE_MARGIN = 0.002  # gaps at least this big read as "apart"; inside tolerance bands by this much
# Settling drops a block onto the highest top face under it, not only onto faces within CONTACT_TOL (as
# contacts.support_contacts would): a block still in the air has no support contact yet. Footprints
# overlapping by more than this in x and y land on each other.
SETTLE_OVERLAP = 1e-6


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
    """The LP under construction; the registry's ``Refinement.add`` functions write to it through the
    building blocks below."""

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

    def overlap_share(self, i: int, j: int, a: int, fraction: float) -> None:
        """Overlap along a at least 1.1 x ``fraction`` of the smaller extent."""
        self.overlap_at_least(i, j, a, fraction * min(self.s[i, a], self.s[j, a]) * 1.1)

    def apart(self, i: int, j: int, a: int) -> None:
        """j after i along a with a gap that reads as a gap (beyond EPS)."""
        self.ge(self.gap(i, j, a) - 1.3 * self.eps(i, j, a) - SIDE_MARGIN)

    def off_centre(self, i: int, a: int, side: int) -> None:
        """i wholly on the ``side`` (-1 or +1) of the table centre along a."""
        if side < 0:
            self.le(self.hi(i, a) + SIDE_MARGIN)
        else:
            self.ge(self.lo(i, a) - SIDE_MARGIN)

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
        sample), with a margin; at least the full weight when a support is hidden (free to move, and there to
        hold i)."""
        weight = self.com_weight
        if any(j in self.hidden_rows for j in supports):
            weight = max(weight, SLACK_WEIGHT)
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


# A pattern's contact kind -> the footprint rows of each of its contacts (top t on base b).
_CONTACT_ROWS = {
    "fully": lambda P, t, b: P.inside(t, b),
    "covers": lambda P, t, b: P.inside(b, t),
    "partially": None,
    "overhang": None,
    "any": None,
}


def _geometric_refinement(name: str) -> Refinement:
    rel = GEOMETRIC_RELATIONS.get(name)
    if rel is None:
        raise ValueError(f"no refinement constraint for relation {name!r}: not in the relation registry")
    return rel.refine


def _pattern_refinement(name: str) -> StabilityPattern:
    p = STABILITY_PATTERNS[name]
    if p.contact not in _CONTACT_ROWS:
        raise ValueError(f"no refinement constraint for pattern {name!r}: unknown contact kind {p.contact!r}")
    return p


def _pattern(P: _Problem, p: StabilityPattern, base: list[int], top: list[int]) -> None:
    """The pattern's descriptors as rows: contacts, centre of mass, tops within bases, touching clauses."""
    contact = _CONTACT_ROWS[p.contact]
    for t in top:
        under = [b for b in base if _overlaps_xy(P, t, b)] or base
        for b in under:
            P.rests_on(t, b)
            if contact is not None:
                contact(P, t, b)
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
            if clause.relations == TOUCHING.relations:  # other clauses hold through the graph's own relations
                for a, b in zip(tier[:-1], tier[1:]):
                    axis, first, second = P.sides(a, b)
                    if axis != Z:
                        if clause.negate:
                            P.apart(first, second, axis)
                        else:
                            P.eq(P.gap(first, second, axis))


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
    workspace: tuple[np.ndarray, np.ndarray] = (WORKSPACE_LO, WORKSPACE_HI),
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
    sample still makes the discrete choices: sides, order, which edges align). ``workspace`` (lo, hi) is
    the build site every block must lie in."""
    sample = np.asarray(sample_m, dtype=float).copy()
    sizes = np.asarray(sizes_m, dtype=float)
    n = len(sample)
    index = {b: k for k, b in enumerate(ids if ids is not None else range(n))}
    sample[:, Z] = np.maximum(sample[:, Z], sizes[:, Z] / 2)
    P = _Problem(sample, sizes)
    P.com_weight = com_weight
    P.hidden_rows = {index[b] for b in hidden if b in index}
    specs = [_pattern_refinement(r.type) if r.is_pattern else _geometric_refinement(r.type) for r in relations]
    supported: dict[int, list[int]] = {}
    for r, spec in zip(relations, specs):
        if r.is_pattern:
            for t in r.top:
                supported.setdefault(index[t], []).extend(index[b] for b in r.base)
        elif spec.rests:
            supported.setdefault(index[r.args[0]], []).append(index[r.args[1]])
    P.loads = _loads(supported, n)
    for r, spec in zip(relations, specs):
        if r.is_pattern:
            _pattern(P, spec, [index[b] for b in r.base], [index[t] for t in r.top])
        else:
            spec.add(P, [index[a] for a in r.args if a != TABLE])
    hover = {index[b]: z for b, z in (floating or {}).items() if b in index}
    for i in range(n):
        if i in hover:
            P.eq(P.c(i, Z) - hover[i])
        elif i in supported:
            P.com_over(i, sorted(set(supported[i])))
        else:
            P.eq(P.lo(i, Z), soft=True)  # nothing under it in the graph: on the table
        for a in range(3):  # inside the workspace
            P.ge(P.lo(i, a) - workspace[0][a], soft=False)
            P.le(P.hi(i, a) - workspace[1][a], soft=False)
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


def _implied_sides(relations: list, index: dict) -> dict[tuple[int, int], tuple[int, int, int]]:
    """(i, j) with i < j -> (axis, first, second) for the pairs whose side the graph fixes (relations whose
    refinement ``precedes``): the sample does not get to choose, else a sample with the pair the other way
    round would have the hard no-interpenetration row contradict the relation."""
    out: dict[tuple[int, int], tuple[int, int, int]] = {}
    for r in relations:
        rel = GEOMETRIC_RELATIONS.get(r.type)
        if rel is not None and rel.refine.precedes is not None and TABLE not in r.args:
            i, j = index[r.args[0]], index[r.args[1]]
            out.setdefault((min(i, j), max(i, j)), (rel.refine.precedes, i, j))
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
            if np.all(d > SETTLE_OVERLAP) and top_j <= p[i, Z] + 1e-9:  # under i's centre
                floor = max(floor, top_j)
        if i not in keep:
            p[i, Z] = floor + sizes[i, Z] / 2
        placed.append(int(i))
    return p
