"""Fresh material for the generalisation benchmark (benchmarks/generalisation.py): random block libraries and
structures built from them, never the development sketches or their library.

* :func:`random_library`: 3-10 types, every side 1-30 cm, aspect ratios up to 15:1, masses from one wood
  density; distinct colours, some of them near hues of another, but never closer than the reader can resolve
  (:data:`MIN_COLOUR_DE`, measured as the reader measures it), and distinct front views.
* :func:`generator_structure`: a stable structure of the project's generator, projected to the front view:
  the boxes a person would draw are the blocks visible from the front
  (:func:`stackitup_drake.baselines.e2e.visible_blocks`).
* :data:`DESIGNS`: hand-written landmark-like designs (arches, a temple, a lighthouse, twin towers with a
  skybridge, a crane, a step pyramid, trilithons, a gate) and designs that need hidden supports (a plank
  overhanging too far, a block floating above a gap, an overhanging roof), laid out in units of the library's
  block sizes, so they adapt to any library.

Every structure comes as :class:`FreshStructure`: the drawn front-view boxes ``boxes_m`` [[type, x0, z0, x1,
z1], ...] (metres, z up, table at z = 0, x centred) and the note "hidden" where the drawn blocks alone do not
stand (judged by :func:`stackitup_drake.stability.lp.lp_stability` with the blocks at y = 0 and their types'
depths), as in the development manifest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.errors import StackitupError
from stackitup_drake.sketch.block_types import LIB_NEUTRAL_CHROMA, ciede2000, hex_to_lab, lab_hex

N_TYPES = (3, 10)
SIDE_RANGE = (0.01, 0.30)  # m, every side of every type
MAX_ASPECT = 15.0  # longest side over shortest side of a type
WOOD_DENSITY = (400.0, 800.0)  # kg/m^3: pine to oak; one density per library
# Colours: at least this CIEDE2000 distance (k_L = 2, the reader's measure, sketch/block_types.py) apart. The
# reader finds outlines within ~8 of their type's colour (filled boards in photos up to ~19 against a match
# bound of 22), so two library colours 2 x 8 apart are never confused by an outline read that well.
MIN_COLOUR_DE = 16.0
NEAR_HUE_SHARE = 0.4  # this share of a library's colours (after the first) is a near hue of an earlier one
NEAR_HUE_DEG = (10.0, 28.0)  # ... turned this far in hue from it
# Colours are chromatic (no library colour can label dark ink: the reader's LIB_NEUTRAL_CHROMA) and dark
# enough in one channel to read as ink on paper (the reader's ink score is 1 - min(R, G, B)).
MIN_CHROMA = LIB_NEUTRAL_CHROMA + 10.0
MAX_MIN_CHANNEL = 150
LIGHTNESS = (30.0, 75.0)
# Two types' front views (width, height) differ by at least this log ratio in one of the two (22 %): types a
# drawing cannot tell apart would make ink-only sketches ambiguous by construction.
MIN_FRONT_LOG = 0.2
_KINDS = ("cube", "brick", "bar", "plank", "column", "post", "slab")


# ----------------------------------------------------------------------------------------------- libraries


def random_library(seed: int | np.random.Generator, n_types: int | None = None, name: str | None = None) -> BlockLibrary:
    """A random block library (see the module docstring); the same seed gives the same library."""
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    n = int(rng.integers(N_TYPES[0], N_TYPES[1] + 1)) if n_types is None else int(n_types)
    if not N_TYPES[0] <= n <= N_TYPES[1]:
        raise ValueError(f"n_types must be {N_TYPES[0]}-{N_TYPES[1]}, got {n}")
    density = float(rng.uniform(*WOOD_DENSITY))
    base = float(np.exp(rng.uniform(np.log(0.015), np.log(0.07))))  # the set's typical short side
    depths = np.exp(rng.uniform(np.log(0.01), np.log(0.12), int(rng.integers(1, 4)))) if rng.random() < 0.7 else None
    kinds = [str(rng.choice(("cube", "brick")))] + [str(k) for k in rng.choice(_KINDS, n - 1)]
    sizes: list[tuple[float, float, float]] = []
    names: list[str] = []
    for kind in kinds:
        for _ in range(200):
            size = _type_size(kind, base, depths, rng)
            if size is not None and all(_front_distance(size, s) >= MIN_FRONT_LOG for s in sizes):
                break
        else:
            continue  # this kind does not fit beside the others: the library has one type fewer
        sizes.append(size)
        names.append(f"{kind}{sum(n.rstrip('0123456789') == kind for n in names) + 1}")  # plank1, plank2, ...
    colours = _random_colours(len(sizes), rng)
    types = {
        nm: {"size": list(sz), "color": c, "mass": round(density * float(np.prod(sz)), 6) or 1e-6}
        for nm, sz, c in zip(names, sizes, colours)
    }
    label = name or f"fresh-{rng.integers(1 << 30):08x}"
    return BlockLibrary.from_dict({"name": label, "units": "m", "types": types}, source=f"<fresh library {label}>")


def _type_size(kind: str, base: float, depths, rng: np.random.Generator) -> tuple[float, float, float] | None:
    """[w, l, h] of one type of ``kind``, or None when it falls outside the ranges."""
    a = base * float(np.exp(rng.uniform(np.log(0.6), np.log(1.7))))
    r = lambda lo, hi: float(np.exp(rng.uniform(np.log(lo), np.log(hi))))  # noqa: E731
    w, h = {
        "cube": (a, a),
        "brick": (a * r(1.6, 2.6), a),
        "bar": (a * r(3.0, 8.0), a),
        "plank": (a * r(4.0, 15.0), a * r(0.3, 0.7)),
        "column": (a, a * r(2.0, 5.0)),
        "post": (a * r(0.5, 0.8), a * r(4.0, 12.0)),
        "slab": (a * r(2.5, 4.0), a * r(0.5, 0.8)),
    }[kind]
    if kind == "cube":
        depth = w
    elif depths is not None and rng.random() < 0.8:
        depth = float(rng.choice(depths))
    else:
        depth = a * r(0.7, 2.5)
    size = tuple(round(float(v), 3) for v in (w, depth, h))
    if min(size) < SIDE_RANGE[0] - 1e-12 or max(size) > SIDE_RANGE[1] + 1e-12 or max(size) / min(size) > MAX_ASPECT:
        return None
    return size  # type: ignore[return-value]


def _front_distance(a, b) -> float:
    return max(abs(math.log(a[0] / b[0])), abs(math.log(a[2] / b[2])))


def colour_distance_matrix(colours: list[str]) -> np.ndarray:
    """(N, N) CIEDE2000 (k_L = 2) distances between '#rrggbb' colours, as the reader compares them."""
    lab = hex_to_lab(colours)
    return ciede2000(lab[:, None, :], lab[None, :, :])


def _lch_hex(lightness: float, chroma: float, hue_deg: float) -> str:
    h = math.radians(hue_deg)
    return lab_hex(np.array([lightness, chroma * math.cos(h), chroma * math.sin(h)]))


def _usable(colour: str, chosen: list[str]) -> bool:
    lab = hex_to_lab([colour])[0]
    rgb = [int(colour[i : i + 2], 16) for i in (1, 3, 5)]
    if math.hypot(lab[1], lab[2]) < MIN_CHROMA or min(rgb) > MAX_MIN_CHANNEL or colour in chosen:
        return False
    if chosen and ciede2000(lab[None, :], hex_to_lab(chosen)).min() < MIN_COLOUR_DE:
        return False
    return True


def _random_colours(n: int, rng: np.random.Generator) -> list[str]:
    chosen: list[str] = []
    lch: list[tuple[float, float, float]] = []
    while len(chosen) < n:
        for attempt in range(2000):
            if lch and attempt < 200 and rng.random() < NEAR_HUE_SHARE:  # a near hue of an earlier colour
                L, C, H = lch[int(rng.integers(len(lch)))]
                turn = rng.uniform(*NEAR_HUE_DEG) * rng.choice([-1, 1])
                cand = (float(np.clip(L + rng.uniform(-8, 8), *LIGHTNESS)), C * rng.uniform(0.85, 1.15), (H + turn) % 360)
            else:
                cand = (rng.uniform(*LIGHTNESS), rng.uniform(40.0, 95.0), rng.uniform(0.0, 360.0))
            colour = _lch_hex(*cand)
            if _usable(colour, chosen):
                chosen.append(colour)
                lch.append(cand)
                break
        else:
            raise RuntimeError(f"found only {len(chosen)} distinct colours of {n}")
    return chosen


# ----------------------------------------------------------------------------------------------- structures


@dataclass
class FreshStructure:
    """A structure to draw: its front-view boxes, whether the drawn blocks need hidden supports, and where
    it came from (``source``: "generator" or a design's name)."""

    source: str
    boxes_m: list[list]
    note: str  # "hidden" where the drawn blocks alone do not stand, else ""
    structure: Structure  # the 3D structure (the generator's, hidden blocks included) or the drawn blocks at y = 0

    @property
    def hidden_needed(self) -> bool:
        return self.note == "hidden"


def drawn_structure(boxes_m, library: BlockLibrary) -> Structure:
    """The drawn front-view boxes as blocks at y = 0 with their types' depths."""
    blocks = []
    for k, (name, x0, z0, x1, z1) in enumerate(boxes_m):
        w, l, h = library[name].size
        blocks.append(Block(k, name, (w, l, h), ((x0 + x1) / 2, 0.0, (z0 + z1) / 2)))
    return Structure(blocks)


def drawn_blocks_stand(boxes_m, library: BlockLibrary) -> bool:
    """Whether the drawn blocks stand on their own (the LP judge), i.e. no hidden support is needed."""
    from stackitup_drake.stability.lp import lp_stability

    return lp_stability(drawn_structure(boxes_m, library), library).stable


def _centred(boxes: list[list]) -> list[list]:
    x_mid = (min(b[1] for b in boxes) + max(b[3] for b in boxes)) / 2
    return [[b[0], round(b[1] - x_mid, 6), round(b[2], 6), round(b[3] - x_mid, 6), round(b[4], 6)] for b in boxes]


def _fresh(source: str, boxes: list[list], library: BlockLibrary, structure: Structure | None = None) -> FreshStructure:
    boxes = _centred(boxes)
    note = "" if drawn_blocks_stand(boxes, library) else "hidden"
    return FreshStructure(source, boxes, note, structure if structure is not None else drawn_structure(boxes, library))


def generator_structure(library: BlockLibrary, seed: int, n_blocks: int | None = None) -> FreshStructure:
    """A stable structure of the project's generator, drawn as its visible blocks' front faces. RuntimeError
    when the generator finds none for this library and seed."""
    from stackitup_drake.baselines.e2e import visible_blocks
    from stackitup_drake.synth.generator import StructureGenerator

    structure = StructureGenerator(library).generate(seed, n_blocks)
    lo, hi = structure.lo_hi()
    shown = visible_blocks(structure)
    boxes = [[structure.blocks[i].type, float(lo[i, 0]), float(lo[i, 2]), float(hi[i, 0]), float(hi[i, 2])]
             for i in sorted(shown)]
    return _fresh("generator", boxes, library, structure)


# --- designs ----------------------------------------------------------------------------------------------


class _Parts:
    """The library's types by the role they can play in a design, and a list of placed boxes."""

    def __init__(self, library: BlockLibrary, rng: np.random.Generator):
        self.lib, self.rng = library, rng
        self.wh = {t.name: (t.size[0], t.size[2]) for t in library}
        ratio = {n: h / w for n, (w, h) in self.wh.items()}
        self.tall = sorted((n for n in self.wh if ratio[n] >= 1.5), key=lambda n: -ratio[n])
        self.flat = sorted((n for n in self.wh if ratio[n] <= 0.5), key=lambda n: -self.wh[n][0])
        self.chunky = sorted((n for n in self.wh if 0.45 <= ratio[n] <= 2.2), key=lambda n: -self.wh[n][0] * self.wh[n][1])
        self.boxes: list[list] = []

    def w(self, name: str) -> float:
        return self.wh[name][0]

    def h(self, name: str) -> float:
        return self.wh[name][1]

    def pick(self, names: list[str]) -> str:
        return names[int(self.rng.integers(len(names)))]

    def put(self, name: str, x0: float, z0: float) -> list:
        box = [name, x0, z0, x0 + self.w(name), z0 + self.h(name)]
        self.boxes.append(box)
        return box

    def centred(self, name: str, x_mid: float, z0: float) -> list:
        return self.put(name, x_mid - self.w(name) / 2, z0)

    def pillar(self, name: str, x_mid: float, z0: float, levels: int) -> float:
        """``levels`` blocks of ``name`` stacked at x_mid from z0; returns the top."""
        for _ in range(levels):
            z0 = self.centred(name, x_mid, z0)[4]
        return z0

    def levels_for(self, name: str, height: float) -> int:
        return max(1, round(height / self.h(name)))

    def narrow(self, max_width: float, pool: list[str] | None = None) -> list[str]:
        return [n for n in (pool if pool is not None else list(self.wh)) if self.w(n) <= max_width]


def _arch(p: _Parts):
    """Two pillars of stacked blocks, a lintel across them, and a keystone on top."""
    for lintel in p.flat:
        posts = p.narrow(p.w(lintel) / 3.2, p.tall + p.chunky)
        if posts:
            break
    else:
        return None
    post = p.pick(posts)
    levels = int(p.rng.integers(1, 4)) if p.h(post) < 3 * p.w(post) else int(p.rng.integers(1, 3))
    inset = p.rng.uniform(0.0, 0.25) * p.w(post)
    left, right = inset + p.w(post) / 2, p.w(lintel) - inset - p.w(post) / 2
    top = p.pillar(post, left, 0.0, levels)
    p.pillar(post, right, 0.0, levels)
    p.put(lintel, 0.0, top)
    keys = p.narrow(0.6 * p.w(lintel), p.chunky)
    if keys and p.rng.random() < 0.8:
        p.centred(p.pick(keys), p.w(lintel) / 2, top + p.h(lintel))
    return p.boxes


def _temple(p: _Parts):
    """A stylobate, a row of columns, an architrave, and a pediment of stacked, narrowing blocks."""
    for beam in p.flat:
        cols = [c for c in p.narrow(p.w(beam) / 5.0, p.tall + p.chunky)]
        if cols:
            break
    else:
        return None
    col = p.pick(cols)
    wb, wc = p.w(beam), p.w(col)
    n = int(min(5, (wb - 0.1 * wb + 1.4 * wc) // (2.4 * wc)))
    n = int(p.rng.integers(3, max(3, n) + 1)) if n >= 3 else n
    if n < 2:
        return None
    margin = 0.05 * wb
    xs = np.linspace(margin + wc / 2, wb - margin - wc / 2, n)
    p.put(beam, 0.0, 0.0)  # the stylobate
    base = p.h(beam)
    levels = p.levels_for(col, max(2.5 * wc, 0.35 * wb)) if p.h(col) < 2 * wc else int(p.rng.integers(1, 3))
    for x in xs:
        top = p.pillar(col, float(x), base, levels)
    z = p.put(beam, 0.0, top)[4]  # the architrave
    width = wb
    for _ in range(int(p.rng.integers(2, 4))):  # the pediment
        smaller = [n for n in p.flat + p.chunky if 0.3 * width <= p.w(n) <= 0.85 * width]
        if not smaller:
            break
        name = max(smaller, key=p.w) if p.rng.random() < 0.6 else p.pick(smaller)
        z = p.centred(name, wb / 2, z)[4]
        width = p.w(name)
    return p.boxes


def _lighthouse(p: _Parts):
    """A tower narrowing upwards: a wide base, shaft sections, a lantern, a roof overhanging it, a tip."""
    shaft = sorted(set(p.chunky + p.tall), key=lambda n: -p.w(n))
    if len(shaft) < 2:
        return None
    z, x = 0.0, 0.0
    width = math.inf
    sections = 0
    for name in shaft:
        if p.w(name) >= width * 0.98:
            continue
        z = p.pillar(name, x, z, int(p.rng.integers(1, 3)) if p.h(name) < 2 * p.w(name) else 1)
        width, sections = p.w(name), sections + 1
        if sections >= 4:
            break
    roofs = [n for n in p.flat if 1.3 * width <= p.w(n) <= 3.5 * width]
    if roofs:
        z = p.centred(p.pick(roofs), x, z)[4]
        tips = p.narrow(0.8 * width, p.chunky)
        if tips:
            p.centred(p.pick(tips), x, z)
    return p.boxes if len(p.boxes) >= 3 else None


def _twin_towers(p: _Parts):
    """Two towers joined by a skybridge plank that rests on both, with the towers going on above it."""
    for bridge in p.flat:
        towers = p.narrow(p.w(bridge) / 3.2, p.chunky + p.tall)
        if towers:
            break
    else:
        return None
    t = p.pick(towers)
    below = int(p.rng.integers(1, 4)) if p.h(t) < 2.5 * p.w(t) else int(p.rng.integers(1, 3))
    above = int(p.rng.integers(1, 3))
    left, right = p.w(t) / 2, p.w(bridge) - p.w(t) / 2
    z = p.pillar(t, left, 0.0, below)
    p.pillar(t, right, 0.0, below)
    z = p.put(bridge, 0.0, z)[4]
    p.pillar(t, left, z, above)
    p.pillar(t, right, z, above)
    return p.boxes


def _crane(p: _Parts):
    """A mast, a long jib on top reaching out to one side, a counterweight on the short arm, a load."""
    if not p.flat:
        return None
    jib = p.flat[0]
    masts = p.narrow(0.3 * p.w(jib), p.tall + p.chunky)
    if not masts:
        return None
    mast = p.pick(masts)
    levels = p.levels_for(mast, max(p.h(mast), 0.4 * p.w(jib)))
    short = p.rng.uniform(0.2, 0.35) * p.w(jib)  # the short arm's length, to the mast's centre
    top = p.pillar(mast, short, 0.0, min(levels, 4))
    p.put(jib, 0.0, top)
    weights = p.narrow(short * 1.6, p.chunky)
    if weights:
        cw = max(weights, key=lambda n: p.w(n) * p.h(n))
        p.put(cw, 0.0, top + p.h(jib))
    loads = p.narrow(0.25 * p.w(jib), p.chunky)
    if loads and p.rng.random() < 0.6:
        small = min(loads, key=lambda n: p.w(n) * p.h(n))
        p.put(small, p.w(jib) - p.w(small), top + p.h(jib))
    return p.boxes


def _step_pyramid(p: _Parts):
    """Rows of one block type, one block fewer per row, each row centred on the one below."""
    pool = [n for n in p.chunky + p.flat if p.h(n) <= 1.2 * p.w(n)] or list(p.wh)
    name = p.pick(pool)
    rows = int(p.rng.integers(2, 5))
    gap = p.w(name) * (p.rng.uniform(0.1, 0.4) if p.rng.random() < 0.3 else 0.0)
    for r in range(rows):
        k = rows - r
        pitch = p.w(name) + gap
        x0 = r * pitch / 2
        for i in range(k):
            p.put(name, x0 + i * pitch, r * p.h(name))
    return p.boxes


def _trilithons(p: _Parts):
    """Two or three trilithons side by side: two upright stones and a lintel across them."""
    posts = p.tall or p.chunky
    if not posts:
        return None
    post = posts[0]
    lintels = [n for n in p.flat if 2.6 * p.w(post) <= p.w(n) <= 8 * p.w(post)]
    if not lintels:
        return None
    lintel = p.pick(lintels)
    x = 0.0
    for _ in range(int(p.rng.integers(2, 4))):
        p.centred(post, x + p.w(post) / 2, 0.0)
        p.centred(post, x + p.w(lintel) - p.w(post) / 2, 0.0)
        p.put(lintel, x, p.h(post))
        x += p.w(lintel) + p.rng.uniform(0.3, 1.0) * p.w(post)
    return p.boxes


def _gate(p: _Parts):
    """Two gate towers, a lintel over the passage, and merlons (crenellation) along the top."""
    for lintel in p.flat:
        towers = p.narrow(p.w(lintel) / 3.0, p.chunky + p.tall)
        if towers:
            break
    else:
        return None
    t = max(towers, key=p.w)
    levels = p.levels_for(t, max(p.h(t), 0.5 * p.w(lintel)))
    levels = min(levels, 5)
    top = p.pillar(t, p.w(t) / 2, 0.0, levels)
    p.pillar(t, p.w(lintel) - p.w(t) / 2, 0.0, levels)
    z = p.put(lintel, 0.0, top)[4]
    merlons = p.narrow(p.w(lintel) / 5.0, p.chunky)
    if merlons:
        m = p.pick(merlons)
        count = int(min(5, (p.w(lintel) + p.w(m)) // (2 * p.w(m))))
        if count >= 2:
            for x in np.linspace(0.0, p.w(lintel) - p.w(m), count):
                p.put(m, float(x), z)
    return p.boxes


def _overhang(p: _Parts):
    """A plank on a short pillar, reaching far out to one side: it needs a hidden support."""
    if not p.flat:
        return None
    plank = p.pick(p.flat[: max(1, len(p.flat) // 2 + 1)])
    posts = p.narrow(0.3 * p.w(plank), p.chunky + p.tall)
    if not posts:
        return None
    post = p.pick(posts)
    top = p.pillar(post, p.w(post) / 2, 0.0, int(p.rng.integers(1, 3)))
    p.put(plank, 0.0, top)
    ends = p.narrow(0.3 * p.w(plank), p.chunky)
    if ends and p.rng.random() < 0.5:
        e = p.pick(ends)
        p.put(e, p.w(plank) - p.w(e), top + p.h(plank))
    return p.boxes


def _floating(p: _Parts):
    """A tower, and a block drawn floating beside it or above a gap on it: it needs hidden supports."""
    base = p.pick(p.chunky or list(p.wh))
    top = p.pillar(base, 0.0, 0.0, int(p.rng.integers(1, 3)))
    block = p.pick(p.narrow(1.2 * p.w(base), p.chunky) or [base])
    gap = p.rng.uniform(0.4, 1.2) * p.h(block)
    if p.rng.random() < 0.5:  # above the tower, a gap under it
        p.centred(block, 0.0, top + gap)
    else:  # beside the tower, off the table
        p.put(block, p.w(base) / 2 + p.rng.uniform(0.5, 1.5) * p.w(block), gap + p.rng.uniform(0.0, 1.0) * top)
    return p.boxes


def _porch_roof(p: _Parts):
    """A house of two walls with a roof plank overhanging far past one of them: it needs a hidden post."""
    for roof in p.flat:
        walls = p.narrow(p.w(roof) / 7.5, p.tall + p.chunky)
        if walls:
            break
    else:
        return None
    wall = p.pick(walls)
    levels = p.levels_for(wall, max(p.h(wall), 0.25 * p.w(roof)))
    span = p.rng.uniform(0.28, 0.4) * p.w(roof)  # from the roof's left end to the right wall's right face
    top = p.pillar(wall, p.w(wall) / 2, 0.0, min(levels, 4))
    p.pillar(wall, span - p.w(wall) / 2, 0.0, min(levels, 4))
    p.put(roof, 0.0, top)
    return p.boxes


# name -> design; the last three are drawn so that they need hidden supports
DESIGNS: dict[str, Callable[[_Parts], list | None]] = {
    "arch": _arch,
    "temple": _temple,
    "lighthouse": _lighthouse,
    "twin-towers": _twin_towers,
    "crane": _crane,
    "step-pyramid": _step_pyramid,
    "trilithons": _trilithons,
    "gate": _gate,
    "overhang": _overhang,
    "floating": _floating,
    "porch-roof": _porch_roof,
}
HIDDEN_DESIGNS = ("overhang", "floating", "porch-roof")


def design_structure(name: str, library: BlockLibrary, seed: int | np.random.Generator) -> FreshStructure | None:
    """Design ``name`` laid out with ``library``'s blocks, or None when the library lacks the blocks it needs."""
    if name not in DESIGNS:
        raise ValueError(f"unknown design {name!r}; choose from {', '.join(DESIGNS)}")
    rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
    parts = _Parts(library, rng)
    boxes = DESIGNS[name](parts)
    if not boxes or _overlapping(boxes):
        return None
    return _fresh(name, boxes, library)


def _overlapping(boxes: list[list], tol: float = 1e-9) -> bool:
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            if min(a[3], b[3]) - max(a[1], b[1]) > tol and min(a[4], b[4]) - max(a[2], b[2]) > tol:
                return True
    return False


def fresh_structure(library: BlockLibrary, seed: int, source: str | None = None, n_blocks: int | None = None,
                    tries: int = 20) -> FreshStructure:
    """One structure for ``library``: from ``source`` ("generator" or a design name; None: drawn at random,
    half generator and half designs), falling back to other seeds and then other designs where the library
    cannot make it."""
    rng = np.random.default_rng(seed)
    names = list(DESIGNS)
    if source is None:
        source = "generator" if rng.random() < 0.5 else names[int(rng.integers(len(names)))]
    order = [source] + [n for n in rng.permutation(["generator", *names]).tolist() if n != source]
    for src in order:
        for attempt in range(tries if src == source else 3):
            sub = int(rng.integers(1 << 31))
            try:
                if src == "generator":
                    target = n_blocks or int(rng.integers(3, 13))
                    got = generator_structure(library, sub, target)
                    if len(got.boxes_m) >= 2:
                        return got
                else:
                    got = design_structure(src, library, sub)
                    if got is not None:
                        return got
            except (RuntimeError, StackitupError):
                continue
    raise RuntimeError(f"no structure could be made from library {library.name}")
