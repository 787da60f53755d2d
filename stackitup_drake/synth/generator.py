"""Random stable multi-level structures composed from the 10 stability patterns.

A structure grows tower by tower. A tower starts with one pattern placed on the table (its base and top
tiers sampled together); then, repeatedly, a pattern is placed on the current top tier (the tier's blocks
become the pattern's bases and only its tops are sampled) or on one block of it. Towers stand side by
side and one behind another, and two towers of equal height may be joined by a bridge or an arc.

Every candidate tier is accepted only when the pattern's own classifier h_R says it is an instance with a
margin (it still is when every block is nudged by a quarter of the classifiers' tolerance, see
relations/margin.py; a floor likewise keeps its row and grid relations), no block interpenetrates another,
and it lies inside the workspace; every emitted structure is decomposed into two-tier units that all match
a pattern, and is judged stable by the static-equilibrium LP. The margin keeps knife-edge instances out of
the relations' training sets: a 4 cm column centred on three 3 cm cubes in a row overlaps the outer two by
5 mm where the pyramid's classifier asks for 4.5, a geometry no model can be expected to hit.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from stackitup_drake.blocks import X, Y, Z, Block, BlockLibrary, Structure
from stackitup_drake.relations.geometric import GEOMETRIC_RELATIONS, group_holds
from stackitup_drake.relations.margin import robust
from stackitup_drake.relations.patterns import STABILITY_PATTERNS, support_units
from stackitup_drake.relations.tolerances import EPS_REL

# The build site on the table (structure frame, metres): the FR3 reaches it comfortably.
WORKSPACE_LO = np.array([-0.3, -0.2, 0.0])
WORKSPACE_HI = np.array([0.3, 0.2, 0.5])
_TOUCH = 1e-9  # overlaps below this count as touching, not interpenetrating
_SAFE = 0.006  # keep COMs and support edges this far inside (beyond the LP's 2.5 mm knife edge)
ROBUST_MARGIN = 0.25  # a new tier must keep its relations under nudges of this fraction of EPS_REL
_GROUP_RELATIONS = [n for n, r in GEOMETRIC_RELATIONS.items() if r.kind == "group"]
SITE_ROOM = 1.2  # a structure bigger than the build site grows it to hold the structure with this to spare


def workspace_scale(lo: np.ndarray, hi: np.ndarray, room: float = SITE_ROOM) -> float:
    """1, or the factor by which the build site must grow about the table centre to hold the boxes
    ``lo``..``hi`` (arrays (..., 3), metres) with ``room`` (a factor) to spare. A sketch of tall or wide
    blocks can draw a structure bigger than the site: the site grows to hold it rather than crush it."""
    lo, hi = np.atleast_2d(lo).min(axis=0), np.atleast_2d(hi).max(axis=0)
    ratio = max(float(np.max(hi / WORKSPACE_HI)), float(np.max(lo[:2] / WORKSPACE_LO[:2])))
    return max(1.0, room * ratio)


@dataclass
class GeneratorConfig:
    min_blocks: int = 2
    max_blocks: int = 30
    max_towers: int = 3
    tries_per_tier: int = 30
    tries_per_structure: int = 50
    floor_probability: float = 0.25  # a tower starts with a row of blocks on the table, not a pattern
    floor_mixed: float = 0.6  # a floor mixes block types (an irregular split), else one type
    floor_apart: float = 0.5  # a mixed floor's blocks stand just apart, else touching
    neighbour_probability: float = 0.6  # a new tower stands right next to a block already on the table
    pattern_weights: dict[str, float] | None = None  # relative frequencies (default: all equal)


@dataclass
class _Box:
    type: str
    lo: np.ndarray
    hi: np.ndarray


def _box(lib: BlockLibrary, name: str, centre_xy, z0: float) -> _Box:
    w, l, h = lib[name].size
    c = np.array([centre_xy[0], centre_xy[1]])
    return _Box(name, np.array([c[0] - w / 2, c[1] - l / 2, z0]), np.array([c[0] + w / 2, c[1] + l / 2, z0 + h]))


def _arrays(boxes: list[_Box]) -> tuple[np.ndarray, np.ndarray]:
    return np.array([b.lo for b in boxes]).reshape(-1, 3), np.array([b.hi for b in boxes]).reshape(-1, 3)


class StructureGenerator:
    """Seeded generator of verified-stable structures from any block library."""

    def __init__(
        self,
        library: BlockLibrary,
        config: GeneratorConfig | None = None,
        judge: Callable[[Structure, BlockLibrary], bool] | None = None,
    ):
        self.lib = library
        self.cfg = config or GeneratorConfig()
        self.judge = judge or _lp_judge
        self.names = library.names
        self.sizes = {n: np.array(library[n].size) for n in self.names}
        self.pattern_weights = {n: 1.0 for n in STABILITY_PATTERNS} | (self.cfg.pattern_weights or {})
        self._top_kinds_cache: dict[tuple, list[str]] = {}

    # --- public -----------------------------------------------------------------------------------

    def generate(self, seed: int | np.random.Generator, n_blocks: int | None = None) -> Structure:
        """One verified-stable structure; ``n_blocks`` is a target size (default: random in range)."""
        rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        for _ in range(self.cfg.tries_per_structure):
            target = n_blocks or int(rng.integers(self.cfg.min_blocks, self.cfg.max_blocks + 1))
            boxes = self._compose(rng, target)
            if len(boxes) < self.cfg.min_blocks:
                continue
            structure = _to_structure(boxes, self.lib)
            if self.verify(structure):
                return structure
        raise RuntimeError("no stable structure found; the library may lack blocks that stack")

    def verify(self, structure: Structure) -> bool:
        """Composed of patterns (every two-tier unit matches one) and stable by the judge."""
        lo, hi = structure.lo_hi()
        if np.any(lo < WORKSPACE_LO - 1e-9) or np.any(hi > WORKSPACE_HI + 1e-9):
            return False
        if any(not u.patterns for u in support_units(lo, hi)):
            return False
        return bool(self.judge(structure, self.lib))

    # --- composition ------------------------------------------------------------------------------

    def _compose(self, rng: np.random.Generator, target: int) -> list[_Box]:
        boxes: list[_Box] = []
        n_towers = int(rng.integers(1, self.cfg.max_towers + 1))
        for t in range(n_towers):
            tower_start = len(boxes)
            budget = max(2, (target - len(boxes)) // (n_towers - t))
            tier = self._floor(rng, boxes) if rng.random() < self.cfg.floor_probability else self._ground_pattern(rng, boxes)
            while tier and len(boxes) - tower_start < budget and len(boxes) < target:
                tier = self._grow(rng, boxes, tier, target)
        if n_towers >= 2 and len(boxes) < target:
            self._join_towers(rng, boxes)
        return boxes

    def _ground_pattern(self, rng, boxes: list[_Box]) -> list[int] | None:
        """Place a pattern on the table somewhere free; return its top tier's indices."""
        name = self._pick_pattern(rng, n_base=None)
        for _ in range(self.cfg.tries_per_tier):
            bases = self._sample_bases(rng, name, np.zeros(2), 0.0)
            if bases is None:
                continue
            bases = _moved(bases, self._ground_offset(rng, boxes, bases))
            if not self._free(boxes, bases):
                continue
            tops = self._sample_tops(rng, name, bases, boxes + bases)
            if tops is None:
                continue
            boxes += bases
            first_top = len(boxes)
            boxes += tops
            return list(range(first_top, len(boxes)))
        return None

    def _floor(self, rng, boxes: list[_Box]) -> list[int] | None:
        """Blocks laid side by side on the table: a row of mixed types that share a depth (touching, or
        with small gaps), or a regular file of one type; later patterns stand on them."""
        n = int(rng.integers(2, 6))
        mixed = rng.random() < self.cfg.floor_mixed  # mixed footprints (an irregular split), else one type
        for axis in (X, Y) if rng.random() < 0.6 else (Y, X):
            depth_of = {t: round(float(self.sizes[t][1 - axis]), 6) for t in self.names}
            classes = sorted(set(depth_of.values()))
            if mixed:  # depths shared by blocks of different lengths
                classes = [d for d in classes if len({self.sizes[t][axis] for t in self.names if depth_of[t] == d}) > 1]
            if classes:
                break
        else:
            return None
        depth = rng.choice(classes)
        same_depth = [t for t in self.names if depth_of[t] == depth]
        for _ in range(self.cfg.tries_per_tier):
            row = self._floor_row(rng, n, axis, mixed, same_depth)
            if self._groups_robust(row):
                break
        else:
            return None
        for _ in range(self.cfg.tries_per_tier):
            placed = _moved(row, self._ground_offset(rng, boxes, row))
            if self._free(boxes, placed):
                first = len(boxes)
                boxes += placed
                return list(range(first, len(boxes)))
        return None

    def _floor_row(self, rng, n: int, axis: int, mixed: bool, same_depth: list[str]) -> list[_Box]:
        """A floor's row at the origin: ``n`` blocks of ``same_depth`` types along ``axis``."""
        if mixed:
            kinds = [str(k) for k in rng.choice(same_depth, n)]
            if rng.random() < 0.5:  # long pieces between short ones: still a near-cover with gaps
                longest = max(same_depth, key=lambda t: self.sizes[t][axis])
                kinds[::2] = [longest] * len(kinds[::2])
            if len({float(self.sizes[k][axis]) for k in kinds}) == 1:  # one length would be a regular grid
                kinds[-1] = str(rng.choice([t for t in same_depth if self.sizes[t][axis] != self.sizes[kinds[0]][axis]]))
            apart = rng.random() < self.cfg.floor_apart
            gaps = [
                apart * rng.uniform(1.2, 2.0) * EPS_REL * min(float(self.sizes[a][axis]), float(self.sizes[b][axis]))
                for a, b in zip(kinds[:-1], kinds[1:])
            ]
        else:  # a regular file of one type
            kinds = [str(rng.choice(same_depth))] * n
            gaps = [rng.uniform(0.0, 1.0) * float(self.sizes[kinds[0]][axis]) * (rng.random() < 0.7)] * (n - 1)
        room = 0.8 * (WORKSPACE_HI[axis] - WORKSPACE_LO[axis])
        while len(kinds) > 2 and sum(self.sizes[k][axis] for k in kinds) + sum(gaps) > room:
            kinds, gaps = kinds[:-1], gaps[:-1]  # keep the row inside the build site
        return self._row(kinds, axis, gaps, np.zeros(2), 0.0, flush_front=True)

    def _ground_offset(self, rng, boxes: list[_Box], bases: list[_Box]) -> np.ndarray:
        """Where a new tower goes: the table centre, next to a block already on the table (touching,
        near or a little apart, beside or behind it), or anywhere."""
        b_lo, b_hi = _arrays(bases)
        centre = (b_lo[:, :2].min(axis=0) + b_hi[:, :2].max(axis=0)) / 2
        half = (b_hi[:, :2].max(axis=0) - b_lo[:, :2].min(axis=0)) / 2
        ground = [b for b in boxes if b.lo[Z] == 0.0]
        r = rng.random()
        if not ground and r < 0.4:
            return -centre
        if ground and r < self.cfg.neighbour_probability:
            nb = ground[int(rng.integers(len(ground)))]
            axis = X if rng.random() < 0.7 else Y
            side = rng.choice([-1.0, 1.0])
            gap = float(rng.choice([0.0, rng.uniform(0.2, 0.45), rng.uniform(0.5, 1.5)])) * half[axis]
            target = (nb.lo[:2] + nb.hi[:2]) / 2
            edge = nb.hi[axis] if side > 0 else nb.lo[axis]
            target[axis] = edge + side * (gap + half[axis])
            if rng.random() < 0.5:  # line up the front faces, else the centres
                target[1 - axis] = nb.lo[1 - axis] + half[1 - axis]
            return target - centre
        return rng.uniform(WORKSPACE_LO[:2] * 0.7, WORKSPACE_HI[:2] * 0.7) - centre

    def _grow(self, rng, boxes: list[_Box], tier: list[int], target: int) -> list[int]:
        """Put one pattern on the tier (all of it, or one of its blocks); return the new top tier."""
        for _ in range(self.cfg.tries_per_tier):
            heights = {round(float(boxes[i].hi[Z]), 9) for i in tier}
            use = tier if (len(heights) == 1 and rng.random() < 0.6) else [int(rng.choice(tier))]
            name = self._pick_pattern(rng, n_base=len(use))
            if name is None:
                continue
            bases = [boxes[i] for i in use]
            tops = self._sample_tops(rng, name, bases, boxes)
            if tops is None or len(boxes) + len(tops) > target:
                continue
            first = len(boxes)
            boxes += tops
            return list(range(first, len(boxes)))
        return []

    def _join_towers(self, rng, boxes: list[_Box]) -> None:
        """Bridge (or arch) two blocks of equal height in different places, if a type spans them."""
        lo, hi = _arrays(boxes)
        covered = np.zeros(len(boxes), dtype=bool)
        for i in range(len(boxes)):
            for j in range(len(boxes)):
                if i != j and hi[i, Z] <= lo[j, Z] + 1e-9 and _xy_overlap(lo[i], hi[i], lo[j], hi[j]) > 0:
                    covered[i] = True  # something stands on i
        free = np.flatnonzero(~covered)
        pairs = [(a, b) for a in free for b in free if a < b and abs(hi[a, Z] - hi[b, Z]) < 1e-9]
        rng.shuffle(pairs)
        for a, b in pairs[:10]:
            for name in ("two-pillar-single-top-bridge", "basic-arc"):
                tops = self._sample_tops(rng, name, [boxes[a], boxes[b]], boxes)
                if tops is not None:
                    boxes += tops
                    return

    def _pick_pattern(self, rng, n_base: int | None) -> str | None:
        """A pattern whose base count admits ``n_base`` (any if None), drawn by ``pattern_weights``."""
        names = [n for n, p in STABILITY_PATTERNS.items() if n_base is None or p.n_base.admits(n_base)]
        if not names:
            return None
        w = np.array([self.pattern_weights.get(n, 1.0) for n in names])
        return str(rng.choice(names, p=w / w.sum()))

    # --- tiers --------------------------------------------------------------------------------------

    def _sample_bases(self, rng, name: str, centre, z0: float) -> list[_Box] | None:
        """A base tier for pattern ``name`` around ``centre`` (x, y) at height z0."""
        p = STABILITY_PATTERNS[name]
        n = p.n_base.low if p.n_base.high == p.n_base.low else int(rng.integers(p.n_base.low, p.n_base.low + 3))
        if n == 1:
            return [_box(self.lib, str(rng.choice(self.names)), centre, z0)]
        axis = X if rng.random() < 0.75 else Y
        if p.contact == "any" and n in (3, 4) and rng.random() < 0.35:  # pyramids: a 2 x 2 block, or an L
            kind = str(rng.choice(self.names))
            step = self.sizes[kind][:2]
            cells = [np.array([i, j]) for i in (0, 1) for j in (0, 1)]
            if n == 3:
                cells.pop(int(rng.integers(4)))
            return [_box(self.lib, kind, np.asarray(centre) + (c - 0.5) * step, z0) for c in cells]
        if p.contact == "any":  # pyramids: a touching row, one type (a regular grid) or mixed types
            first = str(rng.choice(self.names))
            same_depth = [t for t in self.names if self.sizes[t][1 - axis] == self.sizes[first][1 - axis]]
            kinds = [first] * n if rng.random() < 0.6 else [first] + [str(k) for k in rng.choice(same_depth, n - 1)]
            return self._row(kinds, axis, [0.0] * (n - 1), centre, z0, flush_front=rng.random() < 0.7)
        # Pillars: the lintel (or keystone) on top decides which blocks can be pillars and how far apart
        # they stand: the lintel covers every pillar; a keystone's ends land inside both pillars' tops.
        arc = name == "basic-arc"
        top = self.sizes[str(rng.choice(self.names))]
        top_len, top_depth = top[axis], top[1 - axis]
        fit = lambda w: (top_len - 1.6 * w < top_len - 0.4 * w) if arc else (n * w + (n - 1) * 0.3 * w < top_len)
        pillars = [t for t in self.names if self.sizes[t][1 - axis] <= top_depth * 1.02 and fit(self.sizes[t][axis])]
        if not pillars:
            return None
        kind = str(rng.choice(pillars))
        w = self.sizes[kind][axis]
        if arc:
            g_lo, g_hi = max(0.3 * w, top_len - 1.6 * w), top_len - 0.4 * w
        else:
            g_lo, g_hi = 0.3 * w, (top_len - n * w) / (n - 1)
        if g_hi <= g_lo:
            return None
        gap = rng.uniform(g_lo, g_hi)
        if name == "n-pillar-single-top-bridge" and n == 4 and rng.random() < 0.4:  # a 2 x 2 grid of pillars
            step = self.sizes[kind][:2] + gap
            offsets = [np.array([i, j]) * step - step / 2 for i in (0, 1) for j in (0, 1)]
            return [_box(self.lib, kind, np.asarray(centre) + o, z0) for o in offsets]
        return self._row([kind] * n, axis, [gap] * (n - 1), centre, z0, flush_front=False)

    def _row(self, kinds: list[str], axis: int, gaps: list[float], centre, z0: float, flush_front: bool) -> list[_Box]:
        """Blocks side by side along ``axis`` with the given gaps, centred on ``centre``; their faces
        across the row are flush at the front (lowest coordinate) or their centres aligned."""
        lengths = np.array([self.sizes[k][axis] for k in kinds])
        starts = np.concatenate([[0.0], np.cumsum(lengths[:-1] + np.array(gaps))])
        mids = starts + lengths / 2 - (starts[-1] + lengths[-1]) / 2
        across = max(self.sizes[k][1 - axis] for k in kinds)
        row = []
        for k, m in zip(kinds, mids):
            c = np.array(centre, dtype=float)
            c[axis] += m
            if flush_front:
                c[1 - axis] += (self.sizes[k][1 - axis] - across) / 2
            row.append(_box(self.lib, k, c, z0))
        return row

    def _sample_tops(self, rng, name: str, bases: list[_Box], existing: list[_Box]) -> list[_Box] | None:
        """Top blocks completing pattern ``name`` over ``bases``, checked by the pattern's classifier."""
        p = STABILITY_PATTERNS[name]
        z0 = float(bases[0].hi[Z])
        if any(abs(float(b.hi[Z]) - z0) > 1e-9 for b in bases):
            return None
        b_lo, b_hi = _arrays(bases)
        u_lo, u_hi = b_lo[:, :2].min(axis=0), b_hi[:, :2].max(axis=0)
        for _ in range(self.cfg.tries_per_tier):
            n_top = p.n_top.low if p.n_top.high == p.n_top.low else int(rng.integers(p.n_top.low, p.n_top.low + 3))
            tops = self._propose_tops(rng, name, n_top, u_lo, u_hi, z0)
            if tops is None or not self._free(existing, tops) or not self._supported_safely(bases, tops):
                continue
            lo, hi = _arrays(bases + tops)
            nb = len(bases)
            if _holds_with_margin(name, lo, hi, np.array([1] * nb + [2] * len(tops))):  # an instance, robustly
                return tops
        return None

    def _propose_tops(self, rng, name: str, n_top: int, u_lo, u_hi, z0: float) -> list[_Box] | None:
        span = u_hi - u_lo
        kinds = self._top_kinds(name, n_top, span)
        if not kinds:
            return None
        kind = str(rng.choice(kinds))
        size = self.sizes[kind][:2]
        centre = (u_lo + u_hi) / 2
        if n_top == 1:
            slack = np.abs(span - size) / 2
            jitter = rng.uniform(-1, 1, 2) * slack
            snap = rng.random()
            if snap < 0.3:
                jitter[:] = 0.0  # centred: vertical-aligned-centroid
            elif snap < 0.5:
                jitter[X] = -(span[X] - size[X]) / 2  # left sides flush
            elif snap < 0.6:
                jitter[X] = (span[X] - size[X]) / 2  # right sides flush
            if name == "cantilever-with-counterbalance":
                axis = X if rng.random() < 0.7 else Y
                half_b, half_t = span[axis] / 2, size[axis] / 2
                lo_off, hi_off = abs(half_b - half_t) + 0.004, half_b - _SAFE
                if hi_off <= lo_off:
                    return None
                jitter[axis] = rng.choice([-1, 1]) * rng.uniform(lo_off, hi_off)
            return [_box(self.lib, kind, centre + jitter, z0)]
        # several tops: a row along x or y, touching (compact) or with gaps (sparse)
        axis = X if rng.random() < 0.75 else Y
        sparse = name == "single-base-n-pillar-bridge"
        gap = rng.uniform(0.3, 1.2) * size[axis] if sparse else 0.0
        step = size[axis] + gap
        length = n_top * size[axis] + (n_top - 1) * gap
        slack = max(0.0, span[axis] - length)
        start = u_lo[axis] + (rng.uniform(0, slack) if slack > 0 else (span[axis] - length) / 2)
        other = centre[1 - axis] + rng.uniform(-1, 1) * max(0.0, span[1 - axis] - size[1 - axis]) / 2
        tops = []
        for k in range(n_top):
            c = np.zeros(2)
            c[axis] = start + size[axis] / 2 + k * step
            c[1 - axis] = other
            tops.append(_box(self.lib, kind, c, z0))
        return tops

    def _top_kinds(self, name: str, n_top: int, span: np.ndarray) -> list[str]:
        """Types that can be this pattern's top over a base tier spanning ``span`` (x, y)."""
        key = (name, n_top, round(float(span[0]), 9), round(float(span[1]), 9))
        if key not in self._top_kinds_cache:  # asked again on every try of a tier
            self._top_kinds_cache[key] = self._fitting_top_kinds(name, n_top, span)
        return self._top_kinds_cache[key]

    def _fitting_top_kinds(self, name: str, n_top: int, span: np.ndarray) -> list[str]:
        contact = STABILITY_PATTERNS[name].contact
        fits = []
        for t in self.names:
            size = self.sizes[t][:2]
            if contact == "covers" and np.any(size < span * 0.98):
                continue  # a lintel covers its pillars
            if (contact == "fully" or STABILITY_PATTERNS[name].tops_within_bases) and np.any(n_top * size.min() > span.max() * 1.02):
                continue
            if contact == "fully" and n_top == 1 and np.any(size > span * 1.02):
                continue
            fits.append(t)
        return fits

    # --- checks -------------------------------------------------------------------------------------

    def _free(self, existing: list[_Box], new: list[_Box]) -> bool:
        """Inside the workspace and not interpenetrating any existing block (or each other)."""
        lo, hi = _arrays(new)
        if np.any(lo < WORKSPACE_LO - 1e-9) or np.any(hi > WORKSPACE_HI + 1e-9):
            return False
        all_boxes = existing + new
        a_lo, a_hi = _arrays(all_boxes)
        ov = np.minimum(hi[:, None], a_hi[None]) - np.maximum(lo[:, None], a_lo[None])
        clash = np.all(ov > _TOUCH, axis=2)
        for k in range(len(new)):  # a new block overlaps itself
            clash[k, len(existing) + k] = False
        return not clash.any()

    @staticmethod
    def _groups_robust(row: list[_Box]) -> bool:
        """Every row and grid relation that holds for ``row`` still holds under nudges of ROBUST_MARGIN."""
        lo, hi = _arrays(row)
        tiers = np.zeros(len(row), np.int8)
        return all(_holds_with_margin(name, lo, hi, tiers) for name in _GROUP_RELATIONS if group_holds(name, lo, hi))

    def _supported_safely(self, bases: list[_Box], tops: list[_Box]) -> bool:
        """Every top's centre of mass lies over its bases' hull by the safety margin (not on a knife edge)."""
        b_lo, b_hi = _arrays(bases)
        for t in tops:
            c = (t.lo[:2] + t.hi[:2]) / 2
            under = [k for k in range(len(bases)) if _xy_overlap(t.lo, t.hi, b_lo[k], b_hi[k]) > 0]
            if not under:
                return False
            lo = b_lo[under, :2].min(axis=0) + _SAFE
            hi = b_hi[under, :2].max(axis=0) - _SAFE
            if np.any(c < lo) or np.any(c > hi):
                return False
        return True


def _holds_with_margin(relation: str, lo: np.ndarray, hi: np.ndarray, tiers: np.ndarray) -> bool:
    """Boxes lo..hi (tiers: 1 base, 2 top, 0 none) satisfy ``relation`` under nudges of ROBUST_MARGIN too."""
    sizes, centres = (hi - lo)[None], ((lo + hi) / 2)[None]
    return bool(robust(relation, sizes, centres, np.ones((1, len(lo)), bool), tiers[None], ROBUST_MARGIN)[0])


def _xy_overlap(a_lo, a_hi, b_lo, b_hi) -> float:
    d = np.minimum(a_hi[:2], b_hi[:2]) - np.maximum(a_lo[:2], b_lo[:2])
    return float(np.prod(np.clip(d, 0, None))) if np.all(d > 0) else 0.0


def _moved(boxes: list[_Box], offset_xy: np.ndarray) -> list[_Box]:
    d = np.array([offset_xy[0], offset_xy[1], 0.0])
    return [_Box(b.type, b.lo + d, b.hi + d) for b in boxes]


def _to_structure(boxes: list[_Box], lib: BlockLibrary) -> Structure:
    return Structure(
        [Block(k, b.type, np.array(lib[b.type].size), (b.lo + b.hi) / 2) for k, b in enumerate(boxes)]
    )


def _lp_judge(structure: Structure, library: BlockLibrary) -> bool:
    from stackitup_drake.stability.lp import lp_stability

    return lp_stability(structure, library, validate=False).stable
