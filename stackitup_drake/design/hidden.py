"""Hidden supports: where a grounded structure falls, propose blocks the sketch does not show.

The search is guided by the stability patterns (paper, section 4.2): a block that falls off its support
is the top of a pattern that does not hold; it is repaired by

- *extending* the pattern with a hidden pillar under the unsupported part (a single-block stack or an
  overhang becomes a two-pillar bridge; a bridge gets another pillar), a column of one or two library
  blocks whose heights fill the gap down to whatever lies below exactly;
- *filling* the gap under a floating block the same way (it then rests on the hidden block, which rests
  on the blocks or table below it: a new stack or bridge);
- *evolving* an overhang into a cantilever with counterbalance: a hidden block on the supported end.

Hidden blocks go behind the visible ones where they can (the front view changes as little as possible):
among repairs that stand, one the robot can build comes first (an assembly order whose every prefix stands
and whose every block can be grasped: robot/order.py, the planner `execute` uses), then the one whose blocks
show least in the front view, then the fewest blocks. Each proposal is checked with the fast judge before it
is offered.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from stackitup_drake.blocks import X, Y, Z, Block, BlockLibrary, Structure
from stackitup_drake.contacts import CONTACT_TOL, contact_area, footprint_overlaps, resting_on
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.synth.generator import WORKSPACE_HI, WORKSPACE_LO, workspace_scale

HEIGHT_TOL = 1e-3  # a column fills a gap when its height matches to within this (m)
PILLAR_OVERLAP = 1 / 3  # a pillar beside a block below holds at least this share of the block it supports
# Standing repairs tried for an assembly order, best first, before the best is taken anyway: a porch roof's many
# counterweights (one per library block) can come before the first post under its overhang (seed 104, sketch 025).
BUILDABLE_CHECKS = 24
# A proposed hidden block may touch the structure but not overlap it at all (a stricter test than the
# judges' interpenetration tolerance: a hidden block is placed exactly, never rounded).
OVERLAP_TOL = 1e-6


@dataclass
class Repair:
    """Hidden blocks that make ``target`` stand; ``structure`` is the input with them added."""

    target: int
    kind: str  # "pillar", "fill" or "counterweight"
    blocks: list[Block]
    structure: Structure
    falling: list[int]
    shown: float  # front-view area of the hidden blocks not covered by blocks in front of them (m^2)
    contact: float  # area where the hidden blocks touch the target (m^2): more is a sturdier support

    @property
    def key(self) -> tuple:
        # standing first; then hidden entirely behind visible blocks; then the fewest blocks; then the
        # broadest contact with the block it holds; then the least shown
        return (len(self.falling), self.shown > 1e-5, len(self.blocks), -round(self.contact, 6),
                round(self.shown, 6), self.kind != "pillar")


def failure_roots(structure: Structure, falling: list[int]) -> list[int]:
    """The falling blocks whose own supports stand (or that rest on the table or nothing), lowest first:
    fixing them may fix the blocks they carry."""
    falling_set = set(falling)
    lo, hi = structure.lo_hi()
    index = {b.id: k for k, b in enumerate(structure.blocks)}
    under = resting_on(lo, hi)
    roots = []
    for bid in falling:
        k = index[bid]
        if not any(structure.blocks[j].id in falling_set for j in under[k]):
            roots.append(bid)
    return sorted(roots, key=lambda b: lo[index[b], Z])


def _supports(lo: np.ndarray, hi: np.ndarray, k: int) -> list[int]:
    """The blocks block k rests on."""
    return sorted(resting_on(lo, hi)[k])


def _contact(target: Block, blocks: list[Block]) -> float:
    """Area where ``blocks`` touch ``target`` from above or below."""
    lo, hi = Structure([target, *blocks]).lo_hi()
    return contact_area(lo, hi, 0, range(1, len(blocks) + 1))


def _floor(lo: np.ndarray, hi: np.ndarray, foot_lo: np.ndarray, foot_hi: np.ndarray, below: float) -> float:
    """Height of the highest top face under the footprint at or below ``below`` (0: the table)."""
    tops = hi[footprint_overlaps(lo, hi, foot_lo, foot_hi) & (hi[:, Z] <= below + OVERLAP_TOL), Z]
    return float(tops.max()) if len(tops) else 0.0


def _site(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The build site, grown to hold the structure lo..hi."""
    scale = workspace_scale(lo, hi) if len(lo) else 1.0
    return WORKSPACE_LO * scale, WORKSPACE_HI * scale


def _collides(lo: np.ndarray, hi: np.ndarray, b_lo: np.ndarray, b_hi: np.ndarray, site) -> bool:
    """b_lo..b_hi leaves the build ``site`` (see _site) or interpenetrates a block of lo..hi."""
    if np.any(b_lo < site[0] - 1e-9) or np.any(b_hi > site[1] + 1e-9):
        return True
    if not len(lo):
        return False
    return bool(np.any(np.all(np.minimum(hi, b_hi) - np.maximum(lo, b_lo) > OVERLAP_TOL, axis=1)))


def _lifted(structure: Structure, k: int, dz: float) -> Structure:
    """The structure with block k and everything resting on it (transitively) moved up by dz."""
    under = resting_on(*structure.lo_hi())
    moving, frontier = {k}, [k]
    while frontier:
        j = frontier.pop()
        for m in (m for m, below in enumerate(under) if j in below):
            if m not in moving:
                moving.add(m)
                frontier.append(m)
    blocks = []
    for n, b in enumerate(structure.blocks):
        if n in moving:
            b = Block(b.id, b.type, b.size, b.position + np.array([0.0, 0.0, dz]), b.hidden, b.sketch_box)
        blocks.append(b)
    return Structure(blocks)


def shown_area(structure: Structure, hidden_ids: set[int], samples: int = 24) -> float:
    """Front-view area (x-z) of the hidden blocks not covered by other blocks nearer the viewer (lower y)."""
    lo, hi = structure.lo_hi()
    total = 0.0
    for k, b in enumerate(structure.blocks):
        if b.id not in hidden_ids:
            continue
        xs = np.linspace(lo[k, X], hi[k, X], samples + 2)[1:-1]
        zs = np.linspace(lo[k, Z], hi[k, Z], samples + 2)[1:-1]
        gx, gz = np.meshgrid(xs, zs)
        covered = np.zeros(gx.shape, dtype=bool)
        for j, other in enumerate(structure.blocks):
            if j == k or other.id in hidden_ids or lo[j, Y] >= lo[k, Y] - 1e-9:
                continue
            covered |= (gx > lo[j, X]) & (gx < hi[j, X]) & (gz > lo[j, Z]) & (gz < hi[j, Z])
        total += (1 - covered.mean()) * (hi[k, X] - lo[k, X]) * (hi[k, Z] - lo[k, Z])
    return float(total)


class SupportSearch:
    """Proposes and checks hidden-support repairs for one structure over one library."""

    def __init__(self, library: BlockLibrary, next_id: int):
        self.library = library
        self.types = [(t.name, np.asarray(t.size, dtype=float)) for t in library]
        self.next_id = next_id

    def buildable(self, structure: Structure) -> bool:
        """Whether the robot has an assembly order for ``structure`` (robot/order.py, the hand's grasps)."""
        from stackitup_drake.robot.order import BuildabilityError, assembly_order

        try:
            assembly_order(structure, self.library)
        except BuildabilityError:
            return False
        return True

    def choose(self, structure: Structure, options: list[Repair]) -> Repair:
        """The repair of ``structure`` to take among ``options`` (best first): the first that makes it
        stand and that the robot can build (an assembly order is searched for the first BUILDABLE_CHECKS of
        those whose hidden blocks the hand can grasp at all); where none stands, the first leaving as few
        blocks falling as the best whose hidden blocks the hand can grasp (an order can only be checked once
        all stands); else the best. Nothing is checked for a structure with a drawn block the hand cannot
        grasp (a library's block wider than it opens): it has no order whatever the repair."""
        from stackitup_drake.robot.grasps import candidate_grasps
        from stackitup_drake.robot.order import default_base_xy, geometric_grasps

        if not all(geometric_grasps(structure, default_base_xy())):
            return options[0]
        graspable = [r for r in options if all(candidate_grasps(b.size, 0.0) for b in r.blocks)]
        if options[0].falling:
            return next((r for r in graspable if len(r.falling) == len(options[0].falling)), options[0])
        standing = [r for r in graspable if not r.falling][:BUILDABLE_CHECKS]
        return next((r for r in standing if self.buildable(r.structure)), options[0])

    def repairs(self, structure: Structure, target: int) -> list[Repair]:
        """Every checked repair for the falling block ``target``, best first."""
        index = {b.id: k for k, b in enumerate(structure.blocks)}
        k = index[target]
        lo, hi = structure.lo_hi()
        if _supports(lo, hi, k) or lo[k, Z] <= CONTACT_TOL:
            columns = [(kind, blocks, structure) for kind, blocks in
                       [*self._pillars(lo, hi, k), *self._counterweights(lo, hi, k)]]
        else:  # floating: the drawn gap is rough, so the block may move down (or up) onto a column
            columns = []
            for dz in self._fill_shifts(lo, hi, k):
                moved = _lifted(structure, k, dz)
                m_lo, m_hi = moved.lo_hi()
                columns += [(kind, blocks, moved) for kind, blocks in self._pillars(m_lo, m_hi, k)]
        out = []
        seen = set()
        for kind, blocks, base in columns:
            sig = tuple((b.type, *np.round(b.position, 4)) for b in blocks)
            if sig in seen:
                continue
            seen.add(sig)
            trial = Structure(list(base.blocks) + blocks)
            verdict = lp_stability(trial, self.library, validate=False)
            if target in verdict.falling:
                continue
            hidden = {b.id for b in trial.blocks if b.hidden}
            out.append(Repair(target, kind, blocks, trial, verdict.falling, shown_area(trial, hidden),
                              _contact(base.blocks[k], blocks)))
        return sorted(out, key=lambda r: r.key)

    def _fill_shifts(self, lo, hi, k) -> list[float]:
        """Vertical moves of floating block k that make the gap under it (under the footprint of a
        column's top block, centred under k) the height of one library block or two: nearest first,
        within half the thinnest block's height."""
        heights = sorted({round(float(s[Z]), 6) for _, s in self.types})
        columns = set(heights) | {round(a + b, 6) for a in heights for b in heights}
        slack = 0.5 * heights[0]
        centre = (lo[k, :2] + hi[k, :2]) / 2
        shifts = set()
        for _, size in self.types:
            floor = _floor(lo, hi, centre - size[:2] / 2, centre + size[:2] / 2, lo[k, Z])
            gap = lo[k, Z] - floor
            shifts |= {round(h - gap, 6) for h in columns if abs(h - gap) <= slack}
        return sorted(shifts, key=abs)[:4]

    def _block(self, name: str, size: np.ndarray, lo: np.ndarray) -> Block:
        return Block(-1, name, size, lo + size / 2, hidden=True)

    def _pillars(self, lo, hi, k):
        """Columns of one or two blocks whose top meets block k's bottom: under either end, under its
        centre, or flush beside a block below it (where the floor under k steps, a column can reach down
        past it); flush with its back, centred, or flush with its front."""
        top_z = lo[k, Z]
        if top_z <= CONTACT_TOL:
            return
        kind = "pillar" if _supports(lo, hi, k) else "fill"
        site = _site(lo, hi)
        below = [j for j in np.flatnonzero(footprint_overlaps(lo, hi, lo[k], hi[k]))
                 if j != k and hi[j, Z] <= top_z + OVERLAP_TOL]
        for name, size in self.types:
            half = size[X] / 2
            xs = {lo[k, X] + half, hi[k, X] - half, (lo[k, X] + hi[k, X]) / 2}
            reach = PILLAR_OVERLAP * min(size[X], hi[k, X] - lo[k, X])  # the least it holds of k
            xs |= {x for j in below for x in (lo[j, X] - half, hi[j, X] + half)
                   if lo[k, X] - half + reach - 1e-9 <= x <= hi[k, X] + half - reach + 1e-9}
            ys = [hi[k, Y] - size[Y] / 2, (lo[k, Y] + hi[k, Y]) / 2, lo[k, Y] + size[Y] / 2]
            for x, y in itertools.product(sorted(xs), ys):
                centre = np.array([x, y])
                foot_lo, foot_hi = centre - size[:2] / 2, centre + size[:2] / 2
                b_lo = np.array([*foot_lo, top_z - size[Z]])
                if b_lo[Z] < -1e-9:
                    continue
                floor = _floor(lo, hi, foot_lo, foot_hi, b_lo[Z])
                gap = b_lo[Z] - floor
                if abs(gap) < HEIGHT_TOL:
                    b_lo[Z] = floor
                    if not _collides(lo, hi, b_lo, b_lo + size, site):
                        yield kind, self._ids([self._block(name, size, b_lo)])
                    continue
                for under_name, under_size in self.types:  # a two-block column
                    if abs(under_size[Z] - gap) >= HEIGHT_TOL:
                        continue
                    u_lo = np.array([*(centre - under_size[:2] / 2), floor])
                    u_hi = u_lo + under_size
                    if _floor(lo, hi, u_lo[:2], u_hi[:2], floor) > floor + OVERLAP_TOL:
                        continue
                    b_lo[Z] = floor + under_size[Z]
                    top_block = self._block(name, size, b_lo.copy())
                    if _collides(lo, hi, u_lo, u_hi, site) or _collides(lo, hi, b_lo, b_lo + size, site):
                        continue
                    yield kind, self._ids([self._block(under_name, under_size, u_lo), top_block])

    def _counterweights(self, lo, hi, k):
        """A block on top of block k at the end over its supports, away from the overhang."""
        under = _supports(lo, hi, k)
        if not under:
            return
        sup_lo, sup_hi = lo[under, X].min(), hi[under, X].max()
        centre = (lo[k, X] + hi[k, X]) / 2
        site = _site(lo, hi)
        for name, size in self.types:
            if centre > (sup_lo + sup_hi) / 2:  # overhangs right: weigh the left end
                x0 = lo[k, X]
            else:
                x0 = hi[k, X] - size[X]
            for y0 in (hi[k, Y] - size[Y], (lo[k, Y] + hi[k, Y] - size[Y]) / 2):
                b_lo = np.array([x0, y0, hi[k, Z]])
                if not _collides(lo, hi, b_lo, b_lo + size, site):
                    yield "counterweight", self._ids([self._block(name, size, b_lo)])

    @staticmethod
    def _ids(blocks: list[Block]) -> list[Block]:
        for n, b in enumerate(blocks):  # provisional ids until the repair is taken
            b.id = -1 - n
        return blocks

    def _take(self, repair: Repair) -> Repair:
        renumber = {}
        for b in repair.blocks:
            renumber[b.id] = self.next_id
            b.id = self.next_id
            self.next_id += 1
        repair.falling = [renumber.get(f, f) for f in repair.falling]
        return repair

    def repair_all(self, structure: Structure, falling: list[int], max_repairs: int = 8) -> tuple[Structure, list[Repair]]:
        """Greedily repair failure roots (lowest first) until the structure stands or nothing helps."""
        applied: list[Repair] = []
        for _ in range(max_repairs):
            if not falling:
                break
            progress = False
            for target in failure_roots(structure, falling):
                options = self.repairs(structure, target)
                if options:
                    best = self._take(self.choose(structure, options))
                    applied.append(best)
                    structure, falling = best.structure, best.falling
                    progress = True
                    break
            if not progress:
                break
        return structure, applied
