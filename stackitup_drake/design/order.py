"""An assembly order in which every partial structure stands (by the fast judge).

Blocks go bottom-up: a block can be placed once everything it rests on is placed. Among those, the
lowest (then leftmost, then frontmost) block whose addition leaves a standing structure is placed next.
A cantilever's counterweight makes its beam stand only once both are down; when no placeable block
keeps the partial structure standing, the lowest is placed anyway (the robot planner then has to hold or
order them differently) and the order is flagged as not fully self-supporting.
"""

from __future__ import annotations

import numpy as np

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.stability.lp import lp_stability

Z = 2


def assembly_order(structure: Structure, library: BlockLibrary | None = None) -> tuple[list[int], bool]:
    """(block ids in placing order, whether every partial structure stands)."""
    lo, hi = structure.lo_hi()
    n = len(structure)
    below = [[] for _ in range(n)]
    for i in range(n):
        for j in range(n):
            if i != j and abs(lo[i, Z] - hi[j, Z]) < 1e-4 and np.all(
                np.minimum(hi[i, :2], hi[j, :2]) - np.maximum(lo[i, :2], lo[j, :2]) > 1e-6
            ):
                below[i].append(j)
    placed: list[int] = []
    self_supporting = True
    remaining = set(range(n))
    while remaining:
        ready = sorted(
            (k for k in remaining if all(j in placed for j in below[k])),
            key=lambda k: (round(lo[k, Z], 4), lo[k, 0], lo[k, 1]),
        )
        if not ready:  # cannot happen for a valid structure; keep going bottom-up
            ready = sorted(remaining, key=lambda k: lo[k, Z])
        choice = None
        for k in ready:
            partial = Structure([structure.blocks[j] for j in placed + [k]])
            if lp_stability(partial, library, validate=False).stable:
                choice = k
                break
        if choice is None:
            choice, self_supporting = ready[0], False
        placed.append(choice)
        remaining.discard(choice)
    return [structure.blocks[k].id for k in placed], self_supporting
