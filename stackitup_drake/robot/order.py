"""The assembly order, the one the package has: a sequence in which every intermediate structure stands
(the LP judge) and every block can be set down from above with its grasp, the fingers and the hand clear
of the blocks already there. `build` writes it into structure.json and `execute` follows it; the planner
passes the grasps it has checked by inverse kinematics, `build` the hand's geometric grasps (the same
wherever the arm reaches every block).

A block can be added once all blocks it rests on are in place, nothing already placed lies above its
footprint, and one of its grasps leaves both fingers and the hand body ``FINGER_MARGIN`` clear of every
placed block.
A block should not go into a slot between placed neighbours (placement.py: it could not slide in); only
where no order avoids that is one allowed.
A depth-first search tries lower blocks first; on one level, those that leave no block in a slot, then
those farther from the robot (the arm then never reaches over what it has just built); failed sets of
placed blocks are remembered.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.contacts import CONTACT_TOL, footprint_overlaps, resting_on
from stackitup_drake.robot.grasps import Grasp, candidate_grasps, hand_clear, natural_yaw
from stackitup_drake.robot.ik import MIN_DISTANCE
from stackitup_drake.robot.placement import flanked, side_gaps
from stackitup_drake.stability.lp import lp_stability

_MAX_EXPANSIONS = 20000
NO_GRASP = "no top-down grasp fits it (wider than the hand opens, or too thin to hold)"  # why_not's reason


class BuildabilityError(Exception):
    """A structure the robot cannot build: ``reason`` is one of out_of_reach, ungraspable, no_stable_order,
    unstable, no_trajectory; ``blocks`` the ids concerned."""

    def __init__(self, reason: str, blocks: list[int], detail: str):
        self.reason = reason
        self.blocks = sorted(int(b) for b in blocks)
        self.detail = detail
        super().__init__(f"cannot build the structure ({reason.replace('_', ' ')}): {detail}")


@dataclass(frozen=True)
class Step:
    index: int  # position in structure.blocks
    grasp: Grasp


def geometric_grasps(structure: Structure, base_xy) -> list[list[Grasp]]:
    """Per block, the hand's top-down grasps that fit it (no reachability check), turned towards the arm."""
    centres = [b.position for b in structure.blocks]
    return [candidate_grasps(b.size, natural_yaw(base_xy, c)) for b, c in zip(structure.blocks, centres)]


def default_base_xy() -> np.ndarray:
    """Where the shipped station has the FR3's base (x, y)."""
    return np.array(_shipped_base_xy())


@cache
def _shipped_base_xy() -> tuple[float, float]:
    """The shipped scenario's base position, read once (every build's order and hidden-support search ask)."""
    from stackitup_drake.robot.scenario import load_scenario

    x, y = load_scenario().base_translation()[:2]
    return float(x), float(y)


def assembly_order(
    structure: Structure, library: BlockLibrary | None = None, grasps: list[list[Grasp]] | None = None,
    base_xy: np.ndarray | None = None,
) -> list[Step]:
    """Steps (block index, grasp) building ``structure``. ``grasps[i]`` are block i's reachable grasps,
    best first (default: :func:`geometric_grasps`); ``base_xy`` where the arm stands (default: the shipped
    station's). Raises BuildabilityError(no_stable_order) with the blocks that could not be added."""
    n = len(structure)
    base_xy = default_base_xy() if base_xy is None else np.asarray(base_xy, float)
    grasps = geometric_grasps(structure, base_xy) if grasps is None else grasps
    lo, hi = structure.lo_hi()
    supports = resting_on(lo, hi)
    distance = np.linalg.norm((lo[:, :2] + hi[:, :2]) / 2 - base_xy, axis=1)
    gaps = side_gaps(lo, hi)

    def makes_slot(i: int, placed: list[int]) -> bool:
        """Whether block i goes into a slot, or leaves another block in a new one."""
        after = [*placed, i]
        return flanked(gaps, i, placed) or any(
            flanked(gaps, j, after) and not flanked(gaps, j, placed) for j in range(n) if j not in after
        )

    def preference(placed: list[int]) -> list[int]:
        return sorted(
            (i for i in range(n) if i not in placed),
            key=lambda i: (round(lo[i, 2], 3), makes_slot(i, placed), -distance[i]),
        )

    failed: set[frozenset[int]] = set()
    expansions = 0
    best: tuple[int, dict[int, str]] = (-1, {})

    def why_not(i: int, placed: list[int], slots: bool) -> tuple[Grasp | None, str]:
        if not supports[i] <= set(placed):
            return None, f"rests on {', '.join(str(structure.blocks[j].id) for j in sorted(supports[i] - set(placed)))}"
        if placed:
            p = np.array(placed)
            above = footprint_overlaps(lo[p], hi[p], lo[i], hi[i]) & (hi[p, 2] > lo[i, 2] + CONTACT_TOL)
            if above.any():
                return None, f"lies under block {structure.blocks[p[above][0]].id}"
        if not grasps[i]:
            return None, NO_GRASP
        # The pads may end just above the blocks the block is set down on (the planner exempts them), but pass
        # over any other placed block only as far above it as the planner's IK keeps every geometry.
        on, beside = sorted(supports[i]), [j for j in placed if j not in supports[i]]
        centre = (lo[i] + hi[i]) / 2
        grasp = next((g for g in grasps[i] if hand_clear(g, centre, lo[on], hi[on])
                      and hand_clear(g, centre, lo[beside], hi[beside], above=MIN_DISTANCE)), None)
        if grasp is None:
            return None, "no room for the fingers or the hand, grasping across x or y"
        if not slots and flanked(gaps, i, placed):
            return None, "it would go into a slot between placed blocks"
        candidate = Structure([structure.blocks[j] for j in [*placed, i]])
        if not lp_stability(candidate, library, validate=False).stable:
            return None, "the structure would fall (fast judge)"
        return grasp, ""

    def search(placed: list[int], steps: list[Step], slots: bool) -> list[Step] | None:
        nonlocal expansions, best
        if len(placed) == n:
            return steps
        key = frozenset(placed)
        if key in failed or expansions > _MAX_EXPANSIONS:
            return None
        reasons = {}
        for i in preference(placed):
            expansions += 1
            grasp, reason = why_not(i, placed, slots)
            if grasp is None:
                reasons[i] = reason
                continue
            found = search([*placed, i], [*steps, Step(i, grasp)], slots)
            if found is not None:
                return found
        if len(placed) > best[0]:
            best = (len(placed), reasons)
        failed.add(key)
        return None

    steps = search([], [], slots=False)
    if steps is None:
        failed.clear()
        expansions, best = 0, (-1, {})
        steps = search([], [], slots=True)
    if steps is None:
        n_placed, reasons = best
        detail = "; ".join(f"block {structure.blocks[i].id}: {r}" for i, r in sorted(reasons.items())[:5])
        raise BuildabilityError(
            "no_stable_order",
            [structure.blocks[i].id for i in reasons],
            f"after {n_placed} of {n} blocks no block can be added ({detail})",
        )
    return steps
