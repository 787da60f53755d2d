"""Which examples satisfy a relation, and which satisfy it with a margin.

A classifier's decision boundaries are sharp: a cantilever's top must overhang its base by more than
EPS_REL of the smaller block (4.5 mm for 3 cm blocks) yet keep its centre of mass over it. The generator's
positives crowd those boundaries (a large share of cantilevers overhang the minimum by less than half the
tolerance, about 2 mm for 3 cm blocks; docs/benchmarks.md), and a diffusion model, which learns a slightly
smoothed density, then puts a large share of its samples just across them. The *robust* positives, the
examples that still satisfy the relation when every block is nudged by a fraction of the tolerance, stay
off the boundaries: the generator accepts a new tier only if it is robust (synth/generator.py), and
training keeps the robust examples (diffusion/train.py).
"""

from __future__ import annotations

import numpy as np

from stackitup_drake.relations.geometric import GEOMETRIC_RELATIONS, pair_holds, relation_holds, table_holds
from stackitup_drake.relations.patterns import STABILITY_PATTERNS, pattern_holds
from stackitup_drake.relations.tolerances import EPS_REL


def satisfied(relation: str, sizes: np.ndarray, positions: np.ndarray, mask: np.ndarray, tiers: np.ndarray) -> np.ndarray:
    """(B,) bool: does each example (sizes and centroids (B, K, 3), mask and tiers (B, K)) satisfy ``relation``?"""
    rel = GEOMETRIC_RELATIONS.get(relation)
    arity = {"pair": 2, "table": 1}.get(rel.kind) if rel else None
    if arity and mask.shape[1] == arity and mask.all():  # fixed arity: one vectorised classifier call
        lo, hi = positions - sizes / 2, positions + sizes / 2
        if arity == 2:
            return np.asarray(pair_holds(relation, lo[:, 0], hi[:, 0], lo[:, 1], hi[:, 1]), dtype=bool)
        return np.asarray(table_holds(relation, lo[:, 0], hi[:, 0]), dtype=bool)
    out = np.zeros(len(sizes), dtype=bool)
    for i in range(len(sizes)):
        k = mask[i]
        lo = positions[i, k] - sizes[i, k] / 2
        hi = positions[i, k] + sizes[i, k] / 2
        if relation in STABILITY_PATTERNS:
            t = tiers[i, k]
            out[i] = pattern_holds(relation, lo, hi, list(np.flatnonzero(t == 1)), list(np.flatnonzero(t == 2)))
        else:
            out[i] = relation_holds(relation, lo, hi)
    return out


def robust(relation: str, sizes: np.ndarray, positions: np.ndarray, mask: np.ndarray, tiers: np.ndarray,
           margin: float, trials: int = 8, seed: int = 0) -> np.ndarray:
    """(B,) bool: does each example satisfy ``relation`` and still satisfy it after each of ``trials``
    random nudges? A nudge moves every block by up to ``margin`` x EPS_REL x the example's smallest extent
    along each axis (uniformly), so two blocks move by up to twice that relative to each other."""
    rng = np.random.default_rng(seed)
    keep = satisfied(relation, sizes, positions, mask, tiers)
    big = np.where(mask[..., None], sizes, np.inf)
    delta = margin * EPS_REL * big.min(axis=1, keepdims=True)  # (B, 1, 3)
    for _ in range(trials):
        idx = np.flatnonzero(keep)
        if len(idx) == 0:
            break
        nudge = rng.uniform(-1.0, 1.0, positions[idx].shape) * delta[idx]
        keep[idx] = satisfied(relation, sizes[idx], positions[idx] + nudge, mask[idx], tiers[idx])
    return keep
