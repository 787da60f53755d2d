"""Synthetic hand-drawn front-view sketches of block structures, for tests and training data.

The renderer imitates how people draw: each box edge is its own wobbly stroke whose ends overshoot the corner or
stop short of it, box sizes and positions are off by a few percent (a block is drawn sitting on the block it was
drawn on, not where it ideally belongs), shared edges are drawn twice close together or once, and the sheet is a
little rotated, noisy and JPEG-compressed.  ``boxes_px`` records the boxes as intended (``boxes_m`` at one exact
scale), before the sheet rotation, like the manifest of the development sketches; ``drawn_px`` records the
jittered boxes the strokes follow.

Pixel sizes below (pen widths, overshoots, margins) are for a typical sketch of a few hundred pixels; ``k``
scales them when the caller asks for a larger ``px_per_m``, i.e. a higher-resolution image of the same drawing.
All randomness comes from one ``numpy.random.default_rng(seed)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from stackitup_drake.blocks import BlockLibrary, BlockType
from stackitup_drake.io import write_bytes_atomic

STYLES = ("marker", "marker-fill", "ink", "pencil")
PAPERS = ("plain", "lined", "photo")
# More hands and surfaces (the generalisation benchmark, benchmarks/generalisation.py); the styles and papers
# above draw exactly as they did before these were added.
EXTRA_STYLES = ("ballpoint", "tablet", "tablet-ink", "whiteboard", "whiteboard-ink", "sloppy", "sloppy-ink")
EXTRA_PAPERS = ("grid", "screen", "whiteboard")
ALL_STYLES = STYLES + EXTRA_STYLES
ALL_PAPERS = PAPERS + EXTRA_PAPERS
LABELLED_STYLES = ("marker", "marker-fill", "tablet", "whiteboard", "sloppy")  # stroke colours carry the types
# The surface a style is drawn on when the caller leaves the paper at "plain".
STYLE_SURFACE = {"tablet": "screen", "tablet-ink": "screen", "whiteboard": "whiteboard", "whiteboard-ink": "whiteboard"}
PAGE_PX = (300, 4000)  # the long side a caller may ask for (page_px)

SS = 2  # strokes are drawn at SS x resolution, then area-downsampled, for smooth anti-aliased edges
_SHIFT = 3  # fixed-point bits for cv2 drawing coordinates
_CONTACT_TOL_PX = 0.5
_MIN_SIDE_PX = 360  # the development sketches are never smaller than this
_REF_EXTENT = (110.0, 460.0)  # the structure's larger extent, in pixels, that the default scale aims for
_LABELS = ("bridge", "tower", "v2", "idea", "test 3", "fig. 1", "A", "draft", "ok?", "#4", "try this", "B2")
_ARROW_WORDS = ("glue", "heavy!", "top", "wood", "this one", "roof", "hidden?", "door", "check", "x2")
_SLOPPY = 1.25  # the sloppy hands' size and position errors, times the caller's sloppiness
_DISTRACTOR_PAD = 45.0  # px (times k) more margin on every side when arrows or a dimension line are drawn


@dataclass
class RenderedSketch:
    """A rendered sketch: the BGR image and the boxes it shows.

    ``boxes_px`` are the intended boxes [type, x0, y0, x1, y1] (pixels, y down, before the sheet rotation);
    ``drawn_px`` the jittered boxes actually drawn (same frame); ``rotation_matrix`` (2 x 3) maps that frame
    to the final image.
    """

    image: np.ndarray
    boxes_px: list[list[Any]]
    boxes_m: list[list[Any]]
    drawn_px: list[list[Any]]
    style: str
    seed: int
    paper: str
    px_per_m: float
    rotation_deg: float
    rotation_matrix: np.ndarray
    jpeg_quality: int  # 100: not compressed (a tablet's screenshot)
    extras: dict[str, Any] = field(default_factory=dict)  # the options of EXTRA_STYLES and the distractors

    @property
    def labelled(self) -> bool:
        """Whether stroke colours carry the block types."""
        return self.style in LABELLED_STYLES

    def manifest_entry(self, file: str, case: str = "", note: str = "") -> dict[str, Any]:
        """This sketch as one entry of a manifest like ``shared/sketches/dev/manifest.json``."""
        return {
            "file": file,
            "case": case,
            "style": self.style,
            "labelled": self.labelled,
            "boxes_px": self.boxes_px,
            "boxes_m": self.boxes_m,
            "note": note,
            "seed": self.seed,
            "paper": self.paper,
            "px_per_m": round(self.px_per_m, 3),
            "rotation_deg": round(self.rotation_deg, 3),
        } | ({"drawn_px": self.drawn_px, "extras": self.extras} if self.extras else {})


@dataclass
class _Layer:
    """Everything drawn in one colour at one opacity: a supersampled coverage mask."""

    bgr: tuple[float, float, float]
    alpha: float
    mask: np.ndarray
    kind: str
    grain: bool


@dataclass
class _Pen:
    bgr: tuple[float, float, float]
    width: float
    alpha: float
    grain: bool = False
    constant: bool = False  # every stroke the same width (a tablet), not pressed harder or lighter


@dataclass(frozen=True)
class _Hand:
    """How one hand draws a stroke: per end, overshoot past the corner (r < over_below), stop short of it
    (r < short_below) or land about on it; how often an edge is traced twice; how much strokes wobble."""

    over_below: float = 0.5
    short_below: float = 0.7
    over_px: tuple[float, float] = (1.5, 8.0)
    short_px: tuple[float, float] = (1.0, 5.0)
    retrace: float = 0.1
    retrace_px: tuple[float, float] = (0.8, 2.0)
    wobble: float = 1.0
    max_over_rel: float | None = None  # an overshoot is at most this fraction of the stroke (None: no bound)


_HAND = _Hand()
_HANDS = {  # the hands of EXTRA_STYLES that differ from the default
    "tablet": _Hand(wobble=0.5, retrace=0.0),  # the app smooths the strokes
    # overshoots and gaps at the corners, edges traced twice, shaky lines
    "sloppy": _Hand(over_below=0.55, short_below=0.85, over_px=(3.0, 10.0), short_px=(2.0, 7.0), retrace=0.4,
                    retrace_px=(1.0, 3.5), wobble=1.4, max_over_rel=0.3),
}


@dataclass
class _Sheet:
    """The drawing in progress: layers in drawing order, plus where marks may not go."""

    width: int
    height: int
    k: float
    slop: float
    rng: np.random.Generator
    layers: dict[tuple, _Layer] = field(default_factory=dict)
    obstacles: list[np.ndarray] = field(default_factory=list)
    hand: _Hand = _HAND
    ground: np.ndarray | None = None  # the drawn ground line's obstacle, if any

    def mask(self, pen: _Pen, kind: str = "stroke") -> np.ndarray:
        key = (kind, pen.bgr, pen.alpha)
        if key not in self.layers:
            shape = (self.height * SS, self.width * SS)
            self.layers[key] = _Layer(pen.bgr, pen.alpha, np.zeros(shape, np.uint8), kind, pen.grain)
        return self.layers[key].mask


def render_sketch(
    boxes_m: Sequence[Sequence[Any]],
    library: BlockLibrary,
    style: str = "marker",
    seed: int = 0,
    px_per_m: float | None = None,
    paper: str = "plain",
    rotation_deg: float | None = None,
    *,
    ground_line: bool | None = None,
    label: bool | None = None,
    stray_marks: bool | None = None,
    sloppiness: float = 1.0,
    jpeg_quality: int | None = None,
    arrows: bool | None = False,
    dimensions: bool | None = False,
    hatching: bool | None = None,
    page_px: int | None = None,
) -> RenderedSketch:
    """Draw ``boxes_m`` ([type, x0, z0, x1, z1] in metres, z up, table at z = 0) as a hand-drawn sketch.

    ``None`` options are drawn at random: ``px_per_m`` so the structure is a few hundred pixels across,
    ``rotation_deg`` within +-3 degrees, the ground line (always there in ``marker-fill``), a handwritten
    label, stray marks and the JPEG quality (70-90).  ``sloppiness`` scales every hand error (0: clean lines).

    Options for EXTRA_STYLES and EXTRA_PAPERS, and distractors (off unless asked for; ``None`` draws them at
    random): ``arrows`` pointing at the structure, some with a word at the tail; ``dimensions``, a dimension
    line (end ticks and the length in cm) under or beside the structure; ``hatching`` of some blocks'
    interiors (sloppy styles only; None: half the sketches); ``page_px``, the long side of the image in pixels
    (PAGE_PX), the structure drawn at a matching scale and pen width. A whiteboard photo is taken at a slant
    (a perspective warp before the sheet rotation: its ``boxes_px`` are the warped boxes' bounding boxes),
    with glare and low contrast; a tablet draws on a clean screen with constant-width strokes, uncompressed.
    """
    boxes = _validated(boxes_m, library, style, paper)
    if paper == "plain" and style in STYLE_SURFACE:
        paper = STYLE_SURFACE[style]
    rng = np.random.default_rng(seed)
    new = style in EXTRA_STYLES or paper in EXTRA_PAPERS or page_px is not None or arrows is not False \
        or dimensions is not False
    if page_px is not None and not (PAGE_PX[0] <= page_px <= PAGE_PX[1]):
        raise ValueError(f"page_px must be {PAGE_PX[0]}-{PAGE_PX[1]}, got {page_px!r}")
    slop = float(sloppiness) * (_SLOPPY if style.startswith("sloppy") else 1.0)
    if page_px is not None and px_per_m is None:
        s, k = _page_scale(boxes, page_px, rng)
    else:
        s, k = _scale(boxes, px_per_m, rng)
    left = min(b[1] for b in boxes)
    # local frame: u from the structure's left edge, v up from the table, both in pixels
    intended = np.array([[(b[1] - left) * s, b[2] * s, (b[3] - left) * s, b[4] * s] for b in boxes])
    drawn, shared = _drawn_boxes(intended, rng, k, slop)
    extras: dict[str, Any] = {}
    if new:
        arrows = bool(rng.random() < 0.35) if arrows is None else bool(arrows)
        dimensions = bool(rng.random() < 0.35) if dimensions is None else bool(dimensions)
    pad = _DISTRACTOR_PAD * k if (arrows or dimensions) else 0.0
    width, height, to_image = _frame(intended, drawn, rng, k, pad)
    intended_img, drawn_img = to_image(intended), to_image(drawn)

    angle = float(rng.uniform(-3.0, 3.0) if rotation_deg is None else rotation_deg)
    slant = _slant(rng) if paper == "whiteboard" else None
    rot = cv2.getRotationMatrix2D((width / 2.0, height / 2.0), angle, 1.0)
    warp = None
    if new or abs(angle) > 3.0:  # a steeper turn or a slanted camera: make room so nothing leaves the page
        width, height, shift, rot, warp = _room_to_turn([intended_img, drawn_img], width, height, angle, slant, k)
        intended_img, drawn_img = intended_img + np.tile(shift, 2), drawn_img + np.tile(shift, 2)
    sheet = _Sheet(width, height, k, slop, rng, hand=_HANDS.get(style.removesuffix("-ink"), _HAND))
    # notes and stray marks keep off the structure, including the open space under a bridge
    bounds = np.array([*drawn_img[:, :2].min(axis=0), *drawn_img[:, 2:].max(axis=0)])
    sheet.obstacles = [bounds + np.array([-12, -12, 12, 12]) * k]
    pens = _pens(style, [library[b[0]] for b in boxes], rng)
    one_dark = _dark_pen(style, rng) if style in EXTRA_STYLES else None  # one pen for the notes

    def dark() -> _Pen:
        return one_dark if one_dark is not None else _dark_pen(style, rng)

    if style == "marker-fill":
        _draw_fills(sheet, drawn_img, pens)
    _draw_boxes(sheet, drawn_img, pens, shared)
    if style.startswith("sloppy") and (hatching or (hatching is None and rng.random() < 0.5)):
        extras["hatched"] = _draw_hatching(sheet, drawn_img, pens)
    if ground_line or (ground_line is None and (style == "marker-fill" or rng.random() < 0.3)):
        _draw_ground(sheet, drawn_img, dark())
    if label or (label is None and rng.random() < 0.3):
        _draw_label(sheet, dark())
    if stray_marks or (stray_marks is None and rng.random() < 0.35):
        _draw_stray_marks(sheet, dark())
    if arrows:
        extras["arrows"] = _draw_arrows(sheet, bounds, dark())
    if dimensions:
        extras["dimension"] = _draw_dimension(sheet, drawn_img, bounds, s, dark())

    image = _paper(sheet, paper, rot)
    if warp is None:
        drawing = cv2.warpAffine(_composite(sheet), rot, (width, height), flags=cv2.INTER_LINEAR)
    else:
        camera = np.vstack([rot, [0.0, 0.0, 1.0]]) @ warp
        drawing = cv2.warpPerspective(_composite(sheet), camera, (width, height), flags=cv2.INTER_LINEAR)
        intended_img, drawn_img = _warped_boxes(intended_img, warp), _warped_boxes(drawn_img, warp)
        extras["slant"] = [round(float(v), 4) for v in slant.ravel()]
    image = image * (1.0 - drawing[:, :, 3:]) + drawing[:, :, :3]
    if page_px is not None:
        image, scale_xy, rot = _resized(image, page_px, rot)
        intended_img, drawn_img = intended_img * np.tile(scale_xy, 2), drawn_img * np.tile(scale_xy, 2)
        s *= float(scale_xy.mean())
        extras["page_px"] = int(page_px)
    if paper == "photo":
        image = _photo_effects(image, rng)
    elif paper == "whiteboard":
        image = _whiteboard_photo(image, rng)
    elif paper != "screen":  # a tablet's screen has no grain
        image = image + _noise(rng, image.shape, 1.0)
    if paper == "screen" and jpeg_quality is None:
        quality = 100
        image = np.clip(np.round(image), 0, 255).astype(np.uint8)
    else:
        low, high = (55, 86) if paper == "whiteboard" else (70, 91)
        quality = int(rng.integers(low, high) if jpeg_quality is None else jpeg_quality)
        image = _jpeg(np.clip(image, 0, 255).astype(np.uint8), quality)
    if style in EXTRA_STYLES:
        extras["pen"] = _pen_name(pens[0] if style in LABELLED_STYLES else dark())

    def rows(arr: np.ndarray) -> list[list[Any]]:
        return [[b[0], *(round(float(v), 1) for v in row)] for b, row in zip(boxes, arr)]

    return RenderedSketch(
        image=image,
        boxes_px=rows(intended_img),
        boxes_m=[[b[0], *b[1:]] for b in boxes],
        drawn_px=rows(drawn_img),
        style=style,
        seed=seed,
        paper=paper,
        px_per_m=s,
        rotation_deg=angle,
        rotation_matrix=rot,
        jpeg_quality=quality,
        extras=extras if new else {},
    )


def save_sketch(rendered: RenderedSketch, path: str | Path) -> None:
    """Write the image as PNG or JPEG (chosen by the extension), atomically."""
    path = Path(path)
    ext = path.suffix.lower()
    if ext not in (".png", ".jpg", ".jpeg"):
        raise ValueError(f"{path}: unknown image extension {ext!r}; use .png, .jpg or .jpeg")
    params = [cv2.IMWRITE_JPEG_QUALITY, 95] if ext != ".png" else []
    ok, data = cv2.imencode(ext, rendered.image, params)
    if not ok:
        raise ValueError(f"{path}: cv2 could not encode the image")
    write_bytes_atomic(path, data.tobytes())


# --- input and layout -------------------------------------------------------------------------------------------


def _validated(boxes_m, library: BlockLibrary, style: str, paper: str) -> list[tuple]:
    if style not in ALL_STYLES:
        raise ValueError(f"unknown style {style!r}; choose from {', '.join(ALL_STYLES)}")
    if paper not in ALL_PAPERS:
        raise ValueError(f"unknown paper {paper!r}; choose from {', '.join(ALL_PAPERS)}")
    if not boxes_m:
        raise ValueError("nothing to draw: boxes_m is empty")
    boxes = []
    for i, raw in enumerate(boxes_m):
        if len(raw) != 5:
            raise ValueError(f"boxes_m[{i}]: expected (type, x0, z0, x1, z1), got {raw!r}")
        name, *coords = raw
        library[name]  # raises LibraryError naming the known types
        x0, z0, x1, z1 = (float(v) for v in coords)
        if not all(math.isfinite(v) for v in (x0, z0, x1, z1)) or x1 <= x0 or z1 <= z0:
            raise ValueError(f"boxes_m[{i}]: need finite x0 < x1 and z0 < z1, got {raw!r}")
        if z0 < -1e-9:
            raise ValueError(f"boxes_m[{i}]: z0 = {z0} is below the table (z = 0)")
        boxes.append((name, x0, z0, x1, z1))
    return boxes


def _scale(boxes: list[tuple], px_per_m: float | None, rng: np.random.Generator) -> tuple[float, float]:
    """Pixels per metre, and the pen scale k: 1 at a typical scale, more for a caller's zoomed-in one."""
    extent = max(max(b[3] for b in boxes) - min(b[1] for b in boxes), max(b[4] for b in boxes))
    lo, hi = _REF_EXTENT[0] / extent, _REF_EXTENT[1] / extent
    drawn = float(np.clip(rng.uniform(1300.0, 1600.0), lo, hi))  # drawn even when unused: same seed, same hand
    if px_per_m is None:
        return drawn, 1.0
    if not (math.isfinite(px_per_m) and px_per_m > 0):
        raise ValueError(f"px_per_m must be a positive number, got {px_per_m!r}")
    return float(px_per_m), float(np.clip(px_per_m / np.clip(1450.0, lo, hi), 1.0, 4.0))


def _frame(intended: np.ndarray, drawn: np.ndarray, rng: np.random.Generator, k: float, pad: float = 0.0):
    """Image size, and a map from the local frame (v up from the table) to image pixels (y down).

    Margins are random per side (not always centred) and wrap the drawn boxes too, which may stick out;
    ``pad`` pixels more on every side leave room for distractors.
    """
    both = np.vstack([intended, drawn])
    u0, u1, v1 = both[:, 0].min(), both[:, 2].max(), both[:, 3].max()
    margins = rng.uniform(50.0, 90.0, 4) * k  # left, right, top, bottom
    if pad:
        margins = margins + pad
    width = math.ceil(max(_MIN_SIDE_PX * k, u1 - u0 + margins[0] + margins[1]))
    height = math.ceil(max(_MIN_SIDE_PX * k, v1 + margins[2] + margins[3]))
    left = rng.uniform(margins[0], width - margins[1] - (u1 - u0)) - u0
    ground = height - margins[3]

    def to_image(local: np.ndarray) -> np.ndarray:
        return np.stack([left + local[:, 0], ground - local[:, 3], left + local[:, 2], ground - local[:, 1]], axis=1)

    return width, height, to_image


# --- the hand's geometry ----------------------------------------------------------------------------------------


def _contacts(boxes: np.ndarray) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """(below, above) pairs of boxes resting on each other and (left, right) pairs touching side by side."""

    def overlap(a0, a1, b0, b1) -> bool:
        return min(a1, b1) - max(a0, b0) > _CONTACT_TOL_PX

    stacked, beside = [], []
    for i, a in enumerate(boxes):
        for j, b in enumerate(boxes):
            if abs(a[3] - b[1]) < _CONTACT_TOL_PX and overlap(a[0], a[2], b[0], b[2]):
                stacked.append((i, j))
            if abs(a[2] - b[0]) < _CONTACT_TOL_PX and overlap(a[1], a[3], b[1], b[3]):
                beside.append((i, j))
    return stacked, beside


def _drawn_boxes(intended: np.ndarray, rng: np.random.Generator, k: float, slop: float):
    """The boxes as the hand draws them, and the shared edges drawn once: {(box, side)} to skip.

    Sizes and x positions are off by a few percent; a block resting on others is drawn on the tallest of
    them, blocks side by side keep a small gap (or share one stroke), and a floating block keeps its height
    roughly.
    """
    n = len(intended)
    size = intended[:, 2:] - intended[:, :2]
    # about the spread of the development sketches: 7 % standard deviation, rarely more than 15 %
    scale = 1.0 + np.clip(rng.normal(0.0, 0.065 * slop, (n, 2)), -0.16 * slop, 0.16 * slop)
    w, h = size[:, 0] * scale[:, 0], size[:, 1] * scale[:, 1]
    cx = (intended[:, 0] + intended[:, 2]) / 2 + rng.normal(0.0, 0.02 * slop, n) * size[:, 0]
    drawn = np.zeros_like(intended)
    drawn[:, 0], drawn[:, 2] = cx - w / 2, cx + w / 2
    stacked, beside = _contacts(intended)

    single = []
    for left, right in sorted(beside, key=lambda p: intended[p[0], 0]):
        one_stroke = rng.random() < 0.35
        gap = 0.0 if one_stroke else rng.uniform(0.5, 3.5) * k * slop
        drawn[right, [0, 2]] += drawn[left, 2] + gap - drawn[right, 0]
        if one_stroke:
            single.append((left, right))

    for i in np.lexsort((intended[:, 0], intended[:, 1])):
        supports = [j for j, above in stacked if above == i]
        if intended[i, 1] < _CONTACT_TOL_PX:
            bottom = 0.0
        elif supports:
            bottom = max(drawn[j, 3] for j in supports)
        else:
            bottom = intended[i, 1] * (1.0 + rng.normal(0.0, 0.03 * slop))
        drawn[i, 1], drawn[i, 3] = bottom, bottom + h[i]

    skip: set[tuple[int, str]] = set()
    for below, above in stacked:
        if rng.random() < 0.4 and drawn[below, 3] == drawn[above, 1]:  # only the support it was drawn on
            _skip_covered(drawn[:, [0, 2]], (below, "top"), (above, "bottom"), skip)
    for left, right in single:
        _skip_covered(drawn[:, [1, 3]], (left, "right"), (right, "left"), skip)
    return drawn, skip


def _skip_covered(spans: np.ndarray, edge_a: tuple[int, str], edge_b: tuple[int, str], skip: set) -> None:
    """Draw an edge two boxes share once: drop the shorter stroke when the longer one, still drawn, covers it."""
    (a0, a1), (b0, b1) = spans[edge_a[0]], spans[edge_b[0]]
    if b0 >= a0 - 2 and b1 <= a1 + 2 and edge_a not in skip:
        skip.add(edge_b)
    elif a0 >= b0 - 2 and a1 <= b1 + 2 and edge_b not in skip:
        skip.add(edge_a)


def _stroke(
    a: np.ndarray, b: np.ndarray, rng: np.random.Generator, k: float, slop: float, hand: _Hand = _HAND
) -> np.ndarray:
    """Points of one hand-drawn straight stroke from a to b: corner overshoot or gap, bow, slow wobble."""
    length = float(np.hypot(*(b - a)))
    if length < 1e-6:
        return np.array([a, b])
    d = (b - a) / length
    normal = np.array([-d[1], d[0]])
    # per end: overshoot past the corner (half the time), stop short of it (a fifth), or land about on it
    r = rng.random(2)
    over, short, near = rng.uniform(*hand.over_px, 2), -rng.uniform(*hand.short_px, 2), rng.uniform(-1.0, 1.5, 2)
    ext = np.maximum(np.select([r < hand.over_below, r < hand.short_below], [over, short], near) * k * slop,
                     -0.3 * length)
    if hand.max_over_rel is not None:
        ext = np.minimum(ext, hand.max_over_rel * length)
    t = np.linspace(0.0, 1.0, max(4, int(length / (4 * k)) + 2))
    along = -ext[0] + t * (length + ext.sum())
    offset = rng.normal(0.0, 0.7, 2) * k * slop  # endpoint error: the stroke's angle is a little off
    across = offset[0] + (offset[1] - offset[0]) * t
    across += rng.normal(0.0, 0.3 * k + 0.006 * length) * slop * hand.wobble * 4 * t * (1 - t)  # bow
    for _ in range(2):
        cycles = length / (rng.uniform(80.0, 300.0) * k)
        amp = rng.uniform(0.1, 0.45) * k * slop * hand.wobble * min(1.5, math.sqrt(length / (100 * k)))
        across += amp * np.sin(2 * np.pi * cycles * t + rng.uniform(0, 2 * np.pi))
    if rng.random() < 0.15 * slop:  # a flick at the end of the stroke
        tail = along > along[-1] - rng.uniform(3, 7) * k
        across[tail] += rng.choice([-1, 1]) * rng.uniform(1.0, 2.5) * k * np.linspace(0, 1, tail.sum())
    return a + np.outer(along, d) + np.outer(across, normal)


# --- drawing ----------------------------------------------------------------------------------------------------


def _fixed(points: np.ndarray) -> np.ndarray:
    return np.round(np.asarray(points) * (SS * (1 << _SHIFT))).astype(np.int32).reshape(-1, 1, 2)


def _ink_polyline(mask: np.ndarray, points: np.ndarray, pen: _Pen, rng: np.random.Generator, k: float) -> None:
    """Lay down one stroke; its width varies from stroke to stroke as the hand presses more or less."""
    thickness = max(1, round(pen.width * k * (1.0 if pen.constant else rng.normal(1.0, 0.1)) * SS))
    cv2.polylines(mask, [_fixed(points)], False, 255, thickness, cv2.LINE_AA, _SHIFT)


def _draw_boxes(sheet: _Sheet, boxes: np.ndarray, pens: list[_Pen], skip: set[tuple[int, str]]) -> None:
    rng, k, slop, hand = sheet.rng, sheet.k, sheet.slop, sheet.hand
    for i, ((x0, y0, x1, y1), pen) in enumerate(zip(boxes, pens)):
        corners = np.array([[x0, y1], [x1, y1], [x1, y0], [x0, y0]])  # bottom-left, bottom-right, top-right, top-left
        mask = sheet.mask(pen)
        for side, (p, q) in zip(("bottom", "right", "top", "left"), ((0, 1), (1, 2), (3, 2), (0, 3))):
            if (i, side) in skip:
                continue
            a, b = (corners[p], corners[q]) if rng.random() < 0.5 else (corners[q], corners[p])
            _ink_polyline(mask, _stroke(a, b, rng, k, slop, hand), pen, rng, k)
            if rng.random() < hand.retrace * slop:  # the edge traced a second time
                shift = rng.uniform(*hand.retrace_px) * k * rng.choice([-1, 1])
                normal = np.array([b[1] - a[1], a[0] - b[0]]) / max(1e-9, float(np.hypot(*(b - a))))
                _ink_polyline(mask, _stroke(a + shift * normal, b + shift * normal, rng, k, slop, hand), pen, rng, k)


def _draw_fills(sheet: _Sheet, boxes: np.ndarray, pens: list[_Pen]) -> None:
    """Light fills of each outline's hue, a little off the outline like a hand-coloured area."""
    alpha = float(sheet.rng.uniform(0.18, 0.32))
    for (x0, y0, x1, y1), pen in zip(boxes, pens):
        l, t, r, b = (
            np.array([x0, y0, x1, y1]) + sheet.rng.uniform(-1.0, 2.0, 4) * [1, 1, -1, -1] * sheet.k * sheet.slop
        )
        quad = np.array([[l, t], [r, t], [r, b], [l, b]])
        quad += sheet.rng.normal(0.0, 0.8, quad.shape) * sheet.k * sheet.slop
        fill_pen = _Pen(pen.bgr, 0.0, alpha)
        cv2.fillPoly(sheet.mask(fill_pen, "fill"), [_fixed(quad)], 255, cv2.LINE_AA, _SHIFT)


def _draw_ground(sheet: _Sheet, boxes: np.ndarray, pen: _Pen) -> None:
    """A long, slightly tilted line under the structure, in one or two strokes."""
    rng, k = sheet.rng, sheet.k
    x0 = boxes[:, 0].min() - rng.uniform(15, 60) * k
    x1 = boxes[:, 2].max() + rng.uniform(15, 60) * k
    y = boxes[:, 3].max() + rng.uniform(0.0, 2.5) * k
    tilt = math.tan(math.radians(rng.normal(0.0, 0.5))) * (x1 - x0) / 2
    ends = np.array([[x0, y - tilt], [x1, y + tilt]])
    sheet.obstacles.append(np.array([x0, y - abs(tilt), x1, y + abs(tilt)]) + np.array([-6, -6, 6, 6]) * k)
    sheet.ground = sheet.obstacles[-1]
    thin = _Pen(pen.bgr, min(pen.width, 2.4) * rng.uniform(0.8, 1.0), pen.alpha, pen.grain)
    pieces = [ends]
    if rng.random() < 0.4:  # two strokes meeting (or overlapping a little) near the middle
        mid = ends[0] + (ends[1] - ends[0]) * rng.uniform(0.35, 0.65)
        pieces = [np.array([ends[0], mid + [rng.uniform(-3, 6) * k, 0]]), np.array([mid, ends[1]])]
    for a, b in pieces:
        _ink_polyline(sheet.mask(thin), _stroke(a, b, rng, k, sheet.slop, sheet.hand), thin, rng, k)


def _free_spot(sheet: _Sheet, w: float, h: float) -> np.ndarray | None:
    """Top-left corner of a w x h rectangle clear of the blocks and earlier marks, or None."""
    pad = 8 * sheet.k
    if sheet.width - w - 2 * pad <= 0 or sheet.height - h - 2 * pad <= 0:
        return None
    for _ in range(30):
        x, y = sheet.rng.uniform(pad, sheet.width - w - pad), sheet.rng.uniform(pad, sheet.height - h - pad)
        rect = np.array([x, y, x + w, y + h])
        if all(rect[2] < o[0] or rect[0] > o[2] or rect[3] < o[1] or rect[1] > o[3] for o in sheet.obstacles):
            sheet.obstacles.append(rect)
            return rect[:2]
    return None


def _draw_label(sheet: _Sheet, pen: _Pen) -> None:
    """A short handwritten-looking word in a free spot: slanted, wobbly and a little rotated."""
    rng, k = sheet.rng, sheet.k
    text, height, weight = str(rng.choice(_LABELS)), rng.uniform(12.0, 18.0) * k * SS, rng.uniform(1.0, 1.6) * k * SS
    patch = _handwriting(text, height, weight, rng)
    spot = _free_spot(sheet, patch.shape[1] / SS, patch.shape[0] / SS)
    if spot is None:
        return
    x, y = (spot * SS).astype(int)
    region = sheet.mask(pen)[y : y + patch.shape[0], x : x + patch.shape[1]]
    np.maximum(region, patch[: region.shape[0], : region.shape[1]], out=region)


def _handwriting(text: str, height: float, weight: float, rng: np.random.Generator) -> np.ndarray:
    """A coverage patch of ``text``: cv2's font, slanted, warped by a slow random wobble, and rotated.

    cv2's fonts are upright print; the slant and the wobble make the letters look written by hand.
    """
    font = cv2.FONT_HERSHEY_SCRIPT_SIMPLEX
    scale = height / cv2.getTextSize(text, font, 1.0, 1)[0][1]
    thickness = max(1, round(weight))
    (tw, th), base = cv2.getTextSize(text, font, scale, thickness)
    pad = int(thickness + 0.3 * th) + 4
    patch = np.zeros((th + base + 2 * pad, tw + 2 * pad + int(0.4 * th)), np.uint8)
    cv2.putText(patch, text, (pad, pad + th), font, scale, 255, thickness, cv2.LINE_AA)
    h, w = patch.shape
    slant = rng.uniform(0.15, 0.35)
    turn = cv2.getRotationMatrix2D((w / 2, h / 2), rng.uniform(-8, 8), 1.0)
    turn[:, :2] = turn[:, :2] @ np.array([[1.0, -slant], [0.0, 1.0]])
    turn[0, 2] += slant * h / 2
    patch = cv2.warpAffine(patch, turn, (w, h))
    xx, yy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    wobble = height / 38
    dx = wobble * _smooth_noise(rng, h, w, height / 2)
    dy = wobble * _smooth_noise(rng, h, w, height / 2) + 2 * wobble * _smooth_noise(rng, h, w, 1.6 * height)
    return cv2.remap(patch, xx + dx, yy + dy, cv2.INTER_LINEAR)


def _draw_stray_marks(sheet: _Sheet, pen: _Pen) -> None:
    """One to three small marks away from the blocks: short strokes and dots."""
    rng, k = sheet.rng, sheet.k
    faint = _Pen(pen.bgr, pen.width * rng.uniform(0.5, 0.9), pen.alpha * rng.uniform(0.4, 0.8), pen.grain)
    for _ in range(int(rng.integers(1, 4))):
        length = rng.uniform(4.0, 22.0) * k
        spot = _free_spot(sheet, length, length)
        if spot is None:
            return
        if rng.random() < 0.3:
            centre = tuple(int(v) for v in _fixed(spot + length / 2).reshape(2))
            radius = int(rng.uniform(1.0, 2.5) * k * SS * (1 << _SHIFT))
            cv2.circle(sheet.mask(faint), centre, radius, 255, -1, cv2.LINE_AA, _SHIFT)
            continue
        angle = rng.uniform(0, np.pi)
        a = spot + length / 2 * (1 - np.array([math.cos(angle), math.sin(angle)]))
        b = spot + length / 2 * (1 + np.array([math.cos(angle), math.sin(angle)]))
        _ink_polyline(sheet.mask(faint), _stroke(a, b, rng, k, 2 * sheet.slop, sheet.hand), faint, rng, k)  # idle scribbles


def _pens(style: str, types: list[BlockType], rng: np.random.Generator) -> list[_Pen]:
    """The pen of each box: its type's colour for marker styles, one dark pen otherwise."""
    if style in EXTRA_STYLES:
        return _extra_pens(style, types, rng)
    if style in ("ink", "pencil"):
        return [_dark_pen(style, rng)] * len(types)
    width = rng.uniform(3.4, 5.0)
    return [_Pen((float(t.rgb[2]), float(t.rgb[1]), float(t.rgb[0])), width, 0.95) for t in types]


def _dark_pen(style: str, rng: np.random.Generator) -> _Pen:
    """The dark pen for ink drawings, ground lines and notes; graphite grey for pencil."""
    if style in EXTRA_STYLES:
        return _extra_dark_pen(style, rng)
    if style == "pencil":
        grey = rng.uniform(80.0, 125.0)
        return _Pen((grey + 4, grey, grey - 2), rng.uniform(1.3, 2.0), rng.uniform(0.55, 0.8), grain=True)
    grey = rng.uniform(25.0, 60.0)
    return _Pen((grey + rng.uniform(0, 12), grey, grey), rng.uniform(2.4, 3.6), 0.95)


# --- paper, compositing and the camera --------------------------------------------------------------------------


def _smooth_noise(rng: np.random.Generator, height: int, width: int, cell: float) -> np.ndarray:
    """Low-frequency noise, about unit variance, varying over ``cell`` pixels."""
    grid = rng.standard_normal((int(height / cell) + 2, int(width / cell) + 2)).astype(np.float32)
    return cv2.resize(grid, (width, height), interpolation=cv2.INTER_CUBIC)


def _composite(sheet: _Sheet) -> np.ndarray:
    """All layers 'over' each other: H x W x 4, premultiplied colour then coverage.

    Each layer is blended only inside the bounding box of what it holds, which keeps rendering fast.
    """
    h, w = sheet.height, sheet.width
    out = np.zeros((h, w, 4), np.float32)
    streaks = 1.0 + 0.05 * _smooth_noise(sheet.rng, h, w, 40.0)[:, :, None]  # hand-coloured fills are uneven
    for layer in sheet.layers.values():
        x, y, bw, bh = cv2.boundingRect(layer.mask)
        if bw == 0:
            continue
        x0, y0, x1, y1 = x // SS, y // SS, -(-(x + bw) // SS), -(-(y + bh) // SS)
        sub = layer.mask[y0 * SS : y1 * SS, x0 * SS : x1 * SS]
        a = cv2.resize(sub, (x1 - x0, y1 - y0), interpolation=cv2.INTER_AREA).astype(np.float32)[:, :, None]
        a *= layer.alpha / 255.0
        if layer.kind == "fill":
            a *= streaks[y0:y1, x0:x1]
        if layer.grain:
            a *= sheet.rng.uniform(0.45, 1.0, a.shape).astype(np.float32)
        roi = out[y0:y1, x0:x1]
        roi *= 1.0 - a
        roi += a * np.array([*layer.bgr, 1.0], np.float32)
    return out


def _paper(sheet: _Sheet, paper: str, rot: np.ndarray) -> np.ndarray:
    """The blank sheet: off-white with grain and faint unevenness; ruled lines turn with the sheet."""
    rng, h, w, k = sheet.rng, sheet.height, sheet.width, sheet.k
    if paper in ("screen", "whiteboard"):
        return _surface(sheet, paper)
    base = rng.uniform(236.0, 252.0) + np.array([rng.uniform(-5, 0), rng.uniform(-1, 1), rng.uniform(0, 2)])  # warm
    image = np.empty((h, w, 3), np.float32)
    image[:] = base.astype(np.float32)
    image += 1.5 * _smooth_noise(rng, h, w, 60.0)[:, :, None]
    if paper == "lined":
        image = _rule_lines(image, rng, rot, k)
    if paper == "grid":
        image = _grid_lines(image, rng, rot, k)
    return image


def _rule_lines(image: np.ndarray, rng: np.random.Generator, rot: np.ndarray, k: float) -> np.ndarray:
    """Light-blue horizontal rules and, often, a red margin line, drawn in the rotated sheet's frame."""
    h, w = image.shape[:2]
    mask = np.zeros((h, w), np.uint8)
    spacing = rng.uniform(22.0, 32.0) * k
    span = max(h, w)
    for y in np.arange(rng.uniform(0, spacing) - span, 2 * span, spacing):
        ends = np.array([[-span, y, 1.0], [2 * span, y, 1.0]]) @ rot.T
        cv2.line(mask, tuple(np.round(ends[0]).astype(int)), tuple(np.round(ends[1]).astype(int)), 255, 1, cv2.LINE_AA)
    a = mask.astype(np.float32)[:, :, None] / 255.0 * rng.uniform(0.5, 0.8)
    image = image * (1 - a) + a * np.array([235.0, 200.0, 160.0], np.float32)
    if rng.random() < 0.6:
        mask[:] = 0
        x = rng.uniform(25.0, 60.0) * k
        ends = np.array([[x, -span, 1.0], [x, 2 * span, 1.0]]) @ rot.T
        cv2.line(mask, tuple(np.round(ends[0]).astype(int)), tuple(np.round(ends[1]).astype(int)), 255, 1, cv2.LINE_AA)
        a = mask.astype(np.float32)[:, :, None] / 255.0 * rng.uniform(0.5, 0.8)
        image = image * (1 - a) + a * np.array([130.0, 120.0, 225.0], np.float32)
    return image


def _photo_effects(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A phone photo of the sheet: uneven light and vignette, a colour cast, sensor noise and a little blur."""
    h, w = image.shape[:2]
    xx = (np.arange(w, dtype=np.float32) / w - 0.5)[None, :]
    yy = (np.arange(h, dtype=np.float32) / h - 0.5)[:, None]
    angle = rng.uniform(0, 2 * np.pi)
    light = 1.0 - rng.uniform(0.05, 0.22) * (0.5 + math.cos(angle) * xx + math.sin(angle) * yy)
    light -= rng.uniform(0.1, 0.3) * (xx**2 + yy**2) * 2
    cast = (rng.uniform(0.82, 1.0) * (1.0 + rng.uniform(-0.04, 0.04, 3))).astype(np.float32)
    image = image * (light[:, :, None] * cast) + _noise(rng, image.shape, rng.uniform(2.5, 5.0))
    return cv2.GaussianBlur(image, (0, 0), rng.uniform(0.5, 1.0))


def _noise(rng: np.random.Generator, shape: tuple[int, ...], sigma: float) -> np.ndarray:
    return rng.standard_normal(shape, dtype=np.float32) * np.float32(sigma)


def _jpeg(image: np.ndarray, quality: int) -> np.ndarray:
    ok, data = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("cv2 could not JPEG-encode the sketch")
    return cv2.imdecode(data, cv2.IMREAD_COLOR)


# --- more hands, surfaces, cameras and distractors (EXTRA_STYLES, EXTRA_PAPERS) ------------------------------


def _page_scale(boxes: list[tuple], page_px: int, rng: np.random.Generator) -> tuple[float, float]:
    """Pixels per metre so the structure fills about half to three quarters of a ``page_px`` page, and the
    pen scale k that goes with it (pens as wide, relative to the drawing, as at the typical scale)."""
    extent = max(max(b[3] for b in boxes) - min(b[1] for b in boxes), max(b[4] for b in boxes))
    s = page_px * float(rng.uniform(0.45, 0.75)) / extent
    typical = float(np.clip(1450.0, _REF_EXTENT[0] / extent, _REF_EXTENT[1] / extent))
    return s, float(np.clip(s / typical, 1.0, 8.0))


def _slant(rng: np.random.Generator) -> np.ndarray:
    """A camera slant: how far each page corner (tl, tr, br, bl) moves inwards, as fractions of the side."""
    return rng.uniform(0.0, 0.06, (4, 2)) * rng.uniform(0.4, 1.0)


def _camera(width: int, height: int, angle: float, slant: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """The sheet rotation (2 x 3, about the image centre) and the slant's perspective warp (3 x 3), applied
    first, about the same centre (so it moves along with the drawing when the page grows)."""
    rot = cv2.getRotationMatrix2D((width / 2.0, height / 2.0), angle, 1.0)
    if slant is None:
        return rot, None
    side, c = float(max(width, height)), np.array([width / 2.0, height / 2.0])
    src = c + side / 2 * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    dst = src - np.sign(src - c) * slant * side
    return rot, cv2.getPerspectiveTransform(src.astype(np.float32), dst.astype(np.float32))


def _box_corners(boxes: np.ndarray) -> np.ndarray:
    b = np.asarray(boxes, float).reshape(-1, 4)
    return np.stack([b[:, [0, 1]], b[:, [2, 1]], b[:, [2, 3]], b[:, [0, 3]]], axis=1)  # (N, 4, 2)


def _warped_boxes(boxes: np.ndarray, warp: np.ndarray) -> np.ndarray:
    """Axis-aligned bounding boxes of the boxes after the perspective warp."""
    c = _box_corners(boxes)
    moved = cv2.perspectiveTransform(c.reshape(-1, 1, 2).astype(np.float64), warp).reshape(c.shape)
    return np.concatenate([moved.min(axis=1), moved.max(axis=1)], axis=1)


def _room_to_turn(box_sets: list[np.ndarray], width: int, height: int, angle: float, slant, k: float):
    """Grow the page evenly on opposite sides until every box corner, warped and turned, lies 12 px (times
    k) inside it: a steep sheet rotation would otherwise turn corners off the page. Returns the new size,
    the shift of the drawing, the rotation and the warp."""
    shift = np.zeros(2)
    margin = 12.0 * k
    for _ in range(4):
        rot, warp = _camera(width, height, angle, slant)
        pts = np.concatenate([_box_corners(b + np.tile(shift, 2)).reshape(-1, 2) for b in box_sets])
        if warp is not None:
            pts = cv2.perspectiveTransform(pts.reshape(-1, 1, 2).astype(np.float64), warp).reshape(-1, 2)
        pts = pts @ rot[:, :2].T + rot[:, 2]
        grow_x = max(0.0, margin - pts[:, 0].min(), pts[:, 0].max() - (width - margin))
        grow_y = max(0.0, margin - pts[:, 1].min(), pts[:, 1].max() - (height - margin))
        if grow_x <= 0 and grow_y <= 0:
            break
        gx, gy = math.ceil(grow_x), math.ceil(grow_y)
        width, height, shift = width + 2 * gx, height + 2 * gy, shift + [gx, gy]
    return width, height, shift, rot, warp


def _resized(image: np.ndarray, page_px: int, rot: np.ndarray):
    """The image with its long side ``page_px``; the x and y scale, and the rotation in the new pixels."""
    h, w = image.shape[:2]
    f = page_px / max(h, w)
    nw, nh = max(1, round(w * f)), max(1, round(h * f))
    image = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA if f < 1 else cv2.INTER_CUBIC)
    scale = np.array([nw / w, nh / h])
    s = np.diag(scale)
    new_rot = np.hstack([s @ rot[:, :2] @ np.linalg.inv(s), (s @ rot[:, 2])[:, None]])
    return image, scale, new_rot


def _extra_pens(style: str, types: list[BlockType], rng: np.random.Generator) -> list[_Pen]:
    def colour(t: BlockType, fade: float = 0.0) -> tuple[float, float, float]:
        return tuple(float(c + (255.0 - c) * fade) for c in (t.rgb[2], t.rgb[1], t.rgb[0]))  # type: ignore

    if style == "tablet":
        width = rng.uniform(2.0, 3.5)
        return [_Pen(colour(t), width, 1.0, constant=True) for t in types]
    if style == "whiteboard":  # wide, a little dried out: lighter than the nominal colour, less opaque
        width, fade, alpha = rng.uniform(4.5, 7.0), rng.uniform(0.0, 0.15), rng.uniform(0.7, 0.9)
        return [_Pen(colour(t, fade), width * rng.uniform(0.9, 1.1), alpha) for t in types]
    if style == "sloppy":
        width = rng.uniform(3.0, 5.0)
        return [_Pen(colour(t), width, 0.95) for t in types]
    return [_extra_dark_pen(style, rng)] * len(types)


def _extra_dark_pen(style: str, rng: np.random.Generator) -> _Pen:
    """The one dark pen of an extra style: its ink drawings, ground lines and notes."""
    if style == "ballpoint":  # blue or black ballpoint: thin, a little uneven
        if rng.random() < 0.5:
            bgr = (rng.uniform(120, 165), rng.uniform(45, 80), rng.uniform(15, 45))
        else:
            g = rng.uniform(25.0, 55.0)
            bgr = (g + rng.uniform(0, 10), g, g)
        return _Pen(bgr, rng.uniform(1.1, 1.7), rng.uniform(0.8, 0.92))
    if style in ("tablet", "tablet-ink"):
        g = rng.uniform(0.0, 40.0)
        return _Pen((g, g, g), rng.uniform(2.0, 3.2), 1.0, constant=True)
    if style in ("whiteboard", "whiteboard-ink"):
        g = rng.uniform(20.0, 50.0)
        bgr = (g + 40, g, g) if rng.random() < 0.3 else (g, g, g)  # black, or a dark blue board marker
        return _Pen(bgr, rng.uniform(4.0, 6.0), rng.uniform(0.75, 0.9))
    g = rng.uniform(25.0, 60.0)  # sloppy: a felt-tip
    return _Pen((g + rng.uniform(0, 12), g, g), rng.uniform(2.4, 3.6), 0.95)


def _pen_name(pen: _Pen) -> str:
    b, g, r = (int(round(v)) for v in pen.bgr)
    return f"#{r:02x}{g:02x}{b:02x}"


def _surface(sheet: _Sheet, paper: str) -> np.ndarray:
    """A tablet's screen (one flat colour, no grain) or a whiteboard (glossy grey-white, ghosts of old
    drawings wiped off)."""
    rng, h, w, k = sheet.rng, sheet.height, sheet.width, sheet.k
    image = np.empty((h, w, 3), np.float32)
    if paper == "screen":
        image[:] = rng.uniform(246.0, 255.0) if rng.random() < 0.5 else 255.0
        return image
    base = rng.uniform(228.0, 245.0) + np.array([rng.uniform(0, 4), rng.uniform(-1, 1), rng.uniform(-3, 0)])
    image[:] = base.astype(np.float32)
    image += 2.5 * _smooth_noise(rng, h, w, 80.0)[:, :, None]
    ghosts = np.zeros((h, w), np.uint8)
    for _ in range(int(rng.integers(0, 5))):  # wiped-off strokes: broad, faint, blurred
        a = rng.uniform([0, 0], [w, h])
        b = a + rng.normal(0, 80.0 * k, 2)
        cv2.line(ghosts, tuple(int(v) for v in a), tuple(int(v) for v in b), 255, max(2, int(8 * k)), cv2.LINE_AA)
    if ghosts.any():
        g = cv2.GaussianBlur(ghosts.astype(np.float32) / 255.0, (0, 0), 4.0 * k)[:, :, None] * rng.uniform(0.03, 0.07)
        image = image * (1 - g) + g * np.array([120.0, 120.0, 125.0], np.float32)
    return image


def _whiteboard_photo(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A phone photo of a whiteboard: glare from the room's lights, uneven light, low contrast (the exposure
    squeezed between a grey black and a grey white), a colour cast, sensor noise and blur."""
    h, w = image.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    for _ in range(int(rng.integers(1, 3))):
        cx, cy = rng.uniform(0.1, 0.9) * w, rng.uniform(0.1, 0.9) * h
        sx = rng.uniform(0.08, 0.3) * max(w, h)
        sy = sx * rng.uniform(0.25, 1.0)
        t = rng.uniform(0, np.pi)
        u = (xx - cx) * math.cos(t) + (yy - cy) * math.sin(t)
        v = -(xx - cx) * math.sin(t) + (yy - cy) * math.cos(t)
        g = (rng.uniform(0.3, 0.65) * np.exp(-0.5 * ((u / sx) ** 2 + (v / sy) ** 2)))[:, :, None]
        image = image * (1 - g) + 255.0 * g
    light = 1.0 - rng.uniform(0.05, 0.2) * ((xx / w - 0.5) ** 2 + (yy / h - 0.5) ** 2) * 4
    image = image * light[:, :, None]
    lo, hi = rng.uniform(25.0, 55.0), rng.uniform(215.0, 240.0)
    image = lo + image * ((hi - lo) / 255.0)
    image = image * (1.0 + rng.uniform(-0.04, 0.04, 3)).astype(np.float32) + _noise(rng, image.shape, rng.uniform(2.0, 4.5))
    return cv2.GaussianBlur(image, (0, 0), rng.uniform(0.6, 1.2))


def _grid_lines(image: np.ndarray, rng: np.random.Generator, rot: np.ndarray, k: float) -> np.ndarray:
    """Graph paper: a square grid of light lines (blue, green or grey), often every fifth one stronger,
    drawn in the rotated sheet's frame."""
    h, w = image.shape[:2]
    spacing = rng.uniform(14.0, 24.0) * k
    colour = [np.array([235.0, 195.0, 150.0]), np.array([170.0, 210.0, 160.0]), np.array([175.0, 175.0, 175.0])][
        int(rng.integers(3))]
    span = max(h, w)
    alpha = rng.uniform(0.35, 0.6)
    major = rng.random() < 0.5
    masks = [np.zeros((h, w), np.uint8), np.zeros((h, w), np.uint8)]
    offset = rng.uniform(0, spacing, 2)
    for axis in (0, 1):
        for i, c in enumerate(np.arange(offset[axis] - span, 2 * span, spacing)):
            ends = np.array([[c, -span, 1.0], [c, 2 * span, 1.0]]) if axis == 0 else np.array(
                [[-span, c, 1.0], [2 * span, c, 1.0]])
            ends = ends @ rot.T
            strong = major and i % 5 == 0
            cv2.line(masks[strong], tuple(np.round(ends[0]).astype(int)), tuple(np.round(ends[1]).astype(int)), 255,
                     1 + int(strong and k > 1.5), cv2.LINE_AA)
    for mask, level in zip(masks, (alpha, min(1.0, alpha * 1.6))):
        a = mask.astype(np.float32)[:, :, None] / 255.0 * level
        image = image * (1 - a) + a * colour.astype(np.float32)
    return image


def _clip_line(p0: np.ndarray, d: np.ndarray, rect: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The part of the line p0 + t d inside rect [x0, y0, x1, y1], or None."""
    t0, t1 = -np.inf, np.inf
    for axis in (0, 1):
        lo, hi = rect[axis], rect[axis + 2]
        if abs(d[axis]) < 1e-12:
            if not lo <= p0[axis] <= hi:
                return None
            continue
        a, b = (lo - p0[axis]) / d[axis], (hi - p0[axis]) / d[axis]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
    if t1 - t0 <= 1e-6:
        return None
    return p0 + t0 * d, p0 + t1 * d


def _draw_hatching(sheet: _Sheet, boxes: np.ndarray, pens: list[_Pen]) -> list[int]:
    """Hatch the interiors of one to a third of the blocks with parallel strokes (45 degrees either way, or
    level), in each block's pen, a little inside its outline or reaching it. Returns the hatched blocks."""
    rng, k = sheet.rng, sheet.k
    n = len(boxes)
    chosen = sorted(int(i) for i in rng.choice(n, int(rng.integers(1, max(1, n // 3) + 1)), replace=False))
    for i in chosen:
        x0, y0, x1, y1 = boxes[i]
        inset = rng.uniform(-0.5, 3.0) * k
        rect = np.array([x0 + inset, y0 + inset, x1 - inset, y1 - inset])
        if rect[2] - rect[0] < 4 * k or rect[3] - rect[1] < 4 * k:
            continue
        theta = float(rng.choice([np.pi / 4, -np.pi / 4, 0.0]))
        d = np.array([math.cos(theta), math.sin(theta)])
        normal = np.array([-d[1], d[0]])
        centre = (rect[:2] + rect[2:]) / 2
        reach = float(np.hypot(rect[2] - rect[0], rect[3] - rect[1])) / 2
        spacing = rng.uniform(5.0, 10.0) * k
        pen = _Pen(pens[i].bgr, pens[i].width * rng.uniform(0.5, 0.75), pens[i].alpha * 0.9, pens[i].grain)
        for c in np.arange(-reach + spacing / 2, reach, spacing):
            seg = _clip_line(centre + c * normal, d, rect)
            if seg is not None and np.hypot(*(seg[1] - seg[0])) > 2 * k:
                _ink_polyline(sheet.mask(pen), _stroke(seg[0], seg[1], rng, k, 0.5 * sheet.slop), pen, rng, k)
    return chosen


def _clear(sheet: _Sheet, rect: np.ndarray, near_structure: bool = False) -> bool:
    """Whether rect lies on the page and off every obstacle; ``near_structure``: it may come into the pad
    around the structure and cross the ground line (a mark pointing at or measuring the structure)."""
    pad = 6 * sheet.k
    if rect[0] < pad or rect[1] < pad or rect[2] > sheet.width - pad or rect[3] > sheet.height - pad:
        return False
    others = [o for o in sheet.obstacles[1:] if not (near_structure and o is sheet.ground)]
    if not near_structure:
        others.append(sheet.obstacles[0])
    return all(rect[2] < o[0] or rect[0] > o[2] or rect[3] < o[1] or rect[1] > o[3] for o in others)


def _put_text(sheet: _Sheet, text: str, at: np.ndarray, pen: _Pen, height: float, anchor=(0.5, 0.5)) -> bool:
    """Handwrite ``text`` with the point ``anchor`` (fractions of its width and height: (0.5, 0.5) its
    centre, (0.5, 0) its top middle) at ``at``, if it fits on the page off the other marks."""
    rng, k = sheet.rng, sheet.k
    patch = _handwriting(text, height * k * SS, rng.uniform(1.0, 1.5) * k * SS, rng)
    w, h = patch.shape[1] / SS, patch.shape[0] / SS
    x0, y0 = at[0] - anchor[0] * w, at[1] - anchor[1] * h
    rect = np.array([x0, y0, x0 + w, y0 + h])
    if not _clear(sheet, rect):
        return False
    sheet.obstacles.append(rect)
    x, y = (rect[:2] * SS).astype(int)
    region = sheet.mask(pen)[y : y + patch.shape[0], x : x + patch.shape[1]]
    np.maximum(region, patch[: region.shape[0], : region.shape[1]], out=region)
    return True


def _draw_arrows(sheet: _Sheet, bounds: np.ndarray, pen: _Pen) -> int:
    """One or two arrows pointing at the structure from the left, right or above, their tips a little off
    it, some with a word at the tail. Returns how many were drawn."""
    rng, k = sheet.rng, sheet.k
    drawn = 0
    for _ in range(int(rng.integers(1, 3))):
        for _attempt in range(20):
            side = int(rng.integers(3))  # left, right, top
            gap = rng.uniform(8.0, 25.0) * k
            along = rng.uniform(0.15, 0.85)
            if side == 2:
                tip = np.array([bounds[0] + along * (bounds[2] - bounds[0]), bounds[1] - gap])
                out = np.array([0.0, -1.0])
            else:
                tip = np.array([bounds[2] + gap if side else bounds[0] - gap, bounds[1] + along * (bounds[3] - bounds[1])])
                out = np.array([1.0 if side else -1.0, 0.0])
            turn = math.radians(rng.uniform(-50, 50))
            d = np.array([out[0] * math.cos(turn) - out[1] * math.sin(turn), out[0] * math.sin(turn) + out[1] * math.cos(turn)])
            tail = tip + d * rng.uniform(35.0, 80.0) * k
            head = rng.uniform(7.0, 12.0) * k
            rect = np.array([min(tip[0], tail[0]), min(tip[1], tail[1]), max(tip[0], tail[0]), max(tip[1], tail[1])])
            rect += np.array([-head, -head, head, head])
            if not _clear(sheet, rect, near_structure=True):
                continue
            sheet.obstacles.append(rect)
            _ink_polyline(sheet.mask(pen), _stroke(tail, tip, rng, k, sheet.slop, sheet.hand), pen, rng, k)
            back = -d
            for s in (-1, 1):
                a = math.radians(rng.uniform(22, 35)) * s
                wing = np.array([back[0] * math.cos(a) - back[1] * math.sin(a), back[0] * math.sin(a) + back[1] * math.cos(a)])
                _ink_polyline(sheet.mask(pen), _stroke(tip, tip + wing * head, rng, k, 0.5 * sheet.slop), pen, rng, k)
            if rng.random() < 0.6:
                word = str(rng.choice(_ARROW_WORDS))
                at = tail + d * rng.uniform(3.0, 8.0) * k
                _put_text(sheet, word, at, pen, rng.uniform(11.0, 16.0), (0.5 - 0.5 * d[0], 0.5 - 0.5 * d[1]))
            drawn += 1
            break
    return drawn


def _draw_dimension(sheet: _Sheet, boxes: np.ndarray, bounds: np.ndarray, px_per_m: float, pen: _Pen) -> str:
    """A dimension line: parallel to the structure's width (under it) or height (beside it), a little off
    it, with a tick across each end and the length in centimetres written by its middle. Returns where it
    went ("below", "left", "right") or "" when it did not fit."""
    rng, k = sheet.rng, sheet.k
    bottom = float(boxes[:, 3].max()) if sheet.ground is None else float(sheet.ground[3])  # under the ground line
    thin = _Pen(pen.bgr, pen.width * rng.uniform(0.6, 0.9), pen.alpha, pen.grain, pen.constant)
    for place in rng.permutation(["below", "left", "right"]):
        gap, tick = rng.uniform(16.0, 30.0) * k, rng.uniform(5.0, 8.0) * k
        if place == "below":
            y = bottom + gap
            a, b = np.array([bounds[0], y]), np.array([bounds[2], y])
            length_px, text_at, anchor = bounds[2] - bounds[0], np.array([(bounds[0] + bounds[2]) / 2, y + tick]), (0.5, 0)
        else:
            x = bounds[0] - gap if place == "left" else bounds[2] + gap
            a, b = np.array([x, bounds[1]]), np.array([x, bounds[3]])
            length_px = bounds[3] - bounds[1]
            text_at = np.array([x + (-1 if place == "left" else 1) * (tick + 2 * k), (bounds[1] + bounds[3]) / 2])
            anchor = (1.0 if place == "left" else 0.0, 0.5)
        rect = np.array([min(a[0], b[0]) - tick, min(a[1], b[1]) - tick, max(a[0], b[0]) + tick, max(a[1], b[1]) + tick])
        if not _clear(sheet, rect, near_structure=True):
            continue
        cm = length_px / px_per_m * 100
        text = str(rng.choice([f"{cm:.0f}", f"{cm:.0f} cm", f"{cm / 100:.2f} m", f"~{cm:.0f}"]))
        sheet.obstacles.append(rect)
        if not _put_text(sheet, text, text_at, pen, rng.uniform(11.0, 15.0), anchor):
            sheet.obstacles.pop()
            continue
        sheet.obstacles.append(rect)
        _ink_polyline(sheet.mask(thin), _stroke(a, b, rng, k, 0.5 * sheet.slop, sheet.hand), thin, rng, k)
        across = np.array([0.0, 1.0]) if place == "below" else np.array([1.0, 0.0])
        for end in (a, b):
            _ink_polyline(sheet.mask(thin), _stroke(end - across * tick, end + across * tick, rng, k, 0.3), thin, rng, k)
        return str(place)
    return ""
