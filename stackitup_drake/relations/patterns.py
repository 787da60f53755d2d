"""The 10 local stability patterns of appendix A, as data plus one classifier.

A pattern describes a stable two-tier unit: base blocks supporting top blocks. Each carries the paper's
four descriptors, which the hidden-support search reads:

(i)   admissible counts of base and top blocks;
(ii)  the supported-by subgraph: which kind of contact every supporting base-top pair must have;
(iii) the geometric subgraph among base blocks and (iv) among top blocks, as clauses over relations.

Contact kinds (the paper's table writes "supported-by-fully" for bridges and pyramids too, where the lintel
cannot lie inside one pillar; we make the intended contact explicit):

- ``fully``:     the top's footprint lies inside the base's (the geometric supported-by-fully);
- ``partially``: the top rests on the base but is not inside it (the geometric supported-by-partially);
- ``covers``:    the base's top face lies entirely under the top (a pillar under a lintel);
- ``overhang``:  partial and neither footprint contains the other (an arch's springer);
- ``any``:       any resting contact.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from stackitup_drake.relations.geometric import (
    PairGeometry,
    group_holds,
    pair_holds,
    touching_connected,
)
from stackitup_drake.relations.tolerances import EPS_REL

UNBOUNDED = None


@dataclass(frozen=True)
class Count:
    """Admissible number of blocks in a tier: ``low`` .. ``high`` (None = unbounded)."""

    low: int
    high: int | None

    def admits(self, n: int) -> bool:
        return n >= self.low and (self.high is None or n <= self.high)

    def to_dict(self) -> dict:
        return {"min": self.low, "max": self.high}


@dataclass(frozen=True)
class Clause:
    """A constraint on a tier: ``relations`` (any one of them) must hold ...

    scope "pairs":   ... for every pair of the tier's blocks, in either argument order;
    scope "group":   ... for the tier as one group (an n-ary relation, or "touching-connected");
    negate:          the clause holds when none of the relations holds (e.g. not touching).
    """

    relations: tuple[str, ...]
    scope: str = "pairs"
    negate: bool = False

    def to_dict(self) -> dict:
        return {"relations": list(self.relations), "scope": self.scope, "negate": self.negate}


NOT_TOUCHING = Clause(("touching-along-x", "touching-along-y"), "pairs", negate=True)
TOUCHING = Clause(("touching-along-x", "touching-along-y"), "pairs")
COMPACT_GROUP = Clause(("regular-grid-compact", "touching-connected"), "group")
SPARSE_GRID = Clause(("regular-grid-sparse",), "group")
ALIGNED_PAIR = Clause(("horizontal-aligned", "depth-aligned"), "pairs")


@dataclass(frozen=True)
class StabilityPattern:
    name: str
    description: str
    n_base: Count
    n_top: Count
    contact: str  # the kind of every supporting base-top contact (see the module docstring)
    base_clauses: tuple[Clause, ...] = ()
    top_clauses: tuple[Clause, ...] = ()
    every_base_supports_every_top: bool = True
    top_com_over_base: bool = False  # the top's centre of mass lies over the base's footprint
    tops_within_bases: bool = False  # every top's footprint lies within the bases' bounding rectangle

    def descriptors(self) -> dict:
        """The four descriptors as plain data (for JSON, drawings and the hidden-support search)."""
        return {
            "counts": {"base": self.n_base.to_dict(), "top": self.n_top.to_dict()},
            "supported_by": {
                "contact": self.contact,
                "every_base_supports_every_top": self.every_base_supports_every_top,
                "top_com_over_base": self.top_com_over_base,
                "tops_within_bases": self.tops_within_bases,
            },
            "base": [c.to_dict() for c in self.base_clauses],
            "top": [c.to_dict() for c in self.top_clauses],
        }


ONE, TWO = Count(1, 1), Count(2, 2)
STABILITY_PATTERNS: dict[str, StabilityPattern] = {
    p.name: p
    for p in [
        StabilityPattern("single-block-stack", "one block entirely on another", ONE, ONE, "fully"),
        StabilityPattern(
            "cantilever-with-counterbalance",
            "the top overhangs its base, its centre of mass still over the base",
            ONE, ONE, "partially", top_com_over_base=True,
        ),
        StabilityPattern(
            "two-pillar-single-top-bridge",
            "two separate, aligned pillars carry one lintel",
            TWO, ONE, "covers", base_clauses=(NOT_TOUCHING, ALIGNED_PAIR),
        ),
        StabilityPattern(
            "n-pillar-single-top-bridge",
            "n separate pillars in a regular sparse grid carry one lintel",
            Count(3, UNBOUNDED), ONE, "covers", base_clauses=(NOT_TOUCHING, SPARSE_GRID),
        ),
        StabilityPattern(
            "single-base-n-pillar-bridge",
            "one base carries n separate pillars in a regular sparse grid",
            ONE, Count(2, UNBOUNDED), "fully", top_clauses=(NOT_TOUCHING, SPARSE_GRID),
        ),
        StabilityPattern(
            "two-base-single-overhead-pyramid",
            "two touching bases carry one block above them",
            TWO, ONE, "any", base_clauses=(TOUCHING,), tops_within_bases=True,
        ),
        StabilityPattern(
            "n-base-single-overhead-pyramid",
            "n tightly packed bases carry one block above them",
            Count(3, UNBOUNDED), ONE, "any", base_clauses=(COMPACT_GROUP,), tops_within_bases=True,
        ),
        StabilityPattern(
            "single-base-n-overhead-pyramid",
            "one base carries n tightly packed blocks",
            ONE, Count(2, UNBOUNDED), "fully", top_clauses=(COMPACT_GROUP,),
        ),
        StabilityPattern(
            "n-base-m-overhead-pyramid",
            "n tightly packed bases carry m tightly packed blocks",
            Count(2, UNBOUNDED), Count(2, UNBOUNDED), "any",
            base_clauses=(COMPACT_GROUP,), top_clauses=(COMPACT_GROUP,),
            every_base_supports_every_top=False, tops_within_bases=True,
        ),
        StabilityPattern(
            "basic-arc",
            "two separate pillars each partly carry one keystone that overhangs both",
            TWO, ONE, "overhang", base_clauses=(NOT_TOUCHING,),
        ),
    ]
}


def contact_kinds(lo: np.ndarray, hi: np.ndarray) -> dict[str, np.ndarray]:
    """N x N matrices, [i, j] = block i rests on block j with the given contact kind."""
    g = PairGeometry(lo[:, None], hi[:, None], lo[None], hi[None])
    on = g.on_top()
    np.fill_diagonal(on, False)
    top_inside = g.a_within_b()
    base_inside = g.a_within_b().T  # [i, j]: j's footprint inside i's
    return {
        "any": on,
        "fully": on & top_inside,
        "partially": on & ~top_inside,
        "covers": on & base_inside,
        "overhang": on & ~top_inside & ~base_inside,
    }


def _clause_holds(clause: Clause, lo: np.ndarray, hi: np.ndarray) -> bool:
    if clause.scope == "group":
        hits = [
            touching_connected(lo, hi) if name == "touching-connected" else group_holds(name, lo, hi)
            for name in clause.relations
        ]
        return (not any(hits)) if clause.negate else any(hits)
    n = len(lo)
    i, j = np.triu_indices(n, k=1)
    if len(i) == 0:
        return True
    hit = np.zeros(len(i), dtype=bool)
    for name in clause.relations:
        hit |= pair_holds(name, lo[i], hi[i], lo[j], hi[j]) | pair_holds(name, lo[j], hi[j], lo[i], hi[i])
    return bool(np.all(~hit)) if clause.negate else bool(np.all(hit))


def pattern_holds(
    name: str,
    lo: np.ndarray,
    hi: np.ndarray,
    base: list[int],
    top: list[int],
    contacts: dict[str, np.ndarray] | None = None,
) -> bool:
    """h_R(base..., top...): do these base and top blocks (indices into lo/hi) form pattern ``name``?

    ``contacts`` may pass precomputed :func:`contact_kinds` for the same boxes.
    """
    p = STABILITY_PATTERNS[name]
    if not (p.n_base.admits(len(base)) and p.n_top.admits(len(top))):
        return False
    if set(base) & set(top):
        return False
    contacts = contact_kinds(lo, hi) if contacts is None else contacts
    resting = contacts["any"][np.ix_(top, base)]
    wanted = contacts[p.contact][np.ix_(top, base)]
    if np.any(resting & ~wanted):  # every existing contact has the pattern's kind
        return False
    if p.every_base_supports_every_top:
        if not wanted.all():
            return False
    elif not (wanted.any(axis=1).all() and wanted.any(axis=0).all()):
        return False
    b_lo, b_hi, t_lo, t_hi = lo[base], hi[base], lo[top], hi[top]
    if p.top_com_over_base:
        com = (t_lo + t_hi) / 2
        if np.any((com[:, :2] <= b_lo[:, :2].min(axis=0)) | (com[:, :2] >= b_hi[:, :2].max(axis=0))):
            return False
    if p.tops_within_bases:
        eps = EPS_REL * np.min(t_hi[:, :2] - t_lo[:, :2])
        if np.any(t_lo[:, :2] < b_lo[:, :2].min(axis=0) - eps) or np.any(t_hi[:, :2] > b_hi[:, :2].max(axis=0) + eps):
            return False
    return all(_clause_holds(c, b_lo, b_hi) for c in p.base_clauses) and all(
        _clause_holds(c, t_lo, t_hi) for c in p.top_clauses
    )


@dataclass
class SupportUnit:
    """A two-tier unit: top blocks and the blocks they rest on (indices), and the patterns it matches."""

    base: list[int]
    top: list[int]
    patterns: list[str] = field(default_factory=list)


def support_units(lo: np.ndarray, hi: np.ndarray, contacts: dict[str, np.ndarray] | None = None) -> list[SupportUnit]:
    """Split the supported-by graph into two-tier units (connected components of the bipartite graph of
    'rests on' contacts, each block appearing once as a top and once as a base) and classify each."""
    contacts = contact_kinds(lo, hi) if contacts is None else contacts
    on = contacts["any"]
    n = len(lo)
    # Union-find over 2n role nodes: i = block i as a top, n + j = block j as a base.
    parent = list(range(2 * n))

    def find(a: int) -> int:
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    for i, j in zip(*np.nonzero(on)):
        parent[find(int(i))] = find(n + int(j))
    groups: dict[int, tuple[list[int], list[int]]] = {}
    for i in np.flatnonzero(on.any(axis=1)):
        groups.setdefault(find(int(i)), ([], []))[1].append(int(i))
    for j in np.flatnonzero(on.any(axis=0)):
        groups.setdefault(find(n + int(j)), ([], []))[0].append(int(j))
    units = []
    for base, top in sorted(groups.values(), key=lambda bt: (min(bt[1]), min(bt[0]))):
        unit = SupportUnit(sorted(base), sorted(top))
        unit.patterns = [name for name in STABILITY_PATTERNS if pattern_holds(name, lo, hi, unit.base, unit.top, contacts)]
        units.append(unit)
    return units
