"""The supply area: where each block lies, upright and axis-aligned, before the robot picks it.

Slots are chosen on a grid around the robot base (between the scenario's min and max radius), outside the
build site grown by ``keep_out``, and ``spacing`` apart footprint to footprint so that the open fingers
reach down between neighbours. Larger blocks are laid out first; each takes the free slot nearest the
build site, which keeps the transfers short.
"""

from __future__ import annotations

import numpy as np

from stackitup_drake.blocks import Structure
from stackitup_drake.errors import StackitupError
from stackitup_drake.robot.scenario import Scenario


def supply_positions(structure: Structure, scenario: Scenario) -> np.ndarray:
    """(N, 3) block centres in the supply area, following ``structure.blocks``; each block rests on the
    table (z = half its height)."""
    cfg = scenario.supply
    base = scenario.base_translation()[:2]
    site_lo = np.array(scenario.build_site.lo[:2]) - cfg.keep_out
    site_hi = np.array(scenario.build_site.hi[:2]) + cfg.keep_out
    r = cfg.max_radius
    axis = np.arange(-r, r + 1e-9, cfg.grid)
    grid = base + np.stack(np.meshgrid(axis, axis, indexing="ij"), axis=-1).reshape(-1, 2)
    radius = np.linalg.norm(grid - base, axis=1)
    grid = grid[(radius >= cfg.min_radius) & (radius <= cfg.max_radius)]
    grid = grid[np.argsort(np.linalg.norm(grid - (site_lo + site_hi) / 2, axis=1), kind="stable")]

    sizes = np.array([b.size for b in structure.blocks]).reshape(-1, 3)
    positions = np.zeros((len(sizes), 3))
    taken_lo: list[np.ndarray] = []
    taken_hi: list[np.ndarray] = []
    for i in np.argsort(-sizes[:, 0] * sizes[:, 1], kind="stable"):
        half = sizes[i, :2] / 2 + cfg.spacing / 2
        lo, hi = grid - half, grid + half
        free = ~((lo < site_hi).all(axis=1) & (hi > site_lo).all(axis=1))
        for t_lo, t_hi in zip(taken_lo, taken_hi):
            free &= ~((lo < t_hi).all(axis=1) & (hi > t_lo).all(axis=1))
        if not free.any():
            raise StackitupError(
                f"the supply area holds no more blocks: {len(taken_lo)} of {len(sizes)} fit "
                f"(block {structure.blocks[i].id} has no slot)"
            )
        k = int(np.argmax(free))
        positions[i] = [*grid[k], sizes[i, 2] / 2]
        taken_lo.append(grid[k] - half)
        taken_hi.append(grid[k] + half)
    return positions
