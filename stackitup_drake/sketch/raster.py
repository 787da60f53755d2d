"""Raster sketches: an image (scan or photo) -> axis-aligned block boxes in pixels, with each box's ink colour.

Pipeline (every length is relative to the image, the drawing or the measured stroke width):

1. Check the header size, decode at a working resolution (large JPEGs decoded reduced); thick strokes
   move the work to a coarser scale where they are a few pixels wide.
2. Divide by a background estimate (a large grey dilation of a downscaled copy): uneven light and the
   paper's tint go.
3. Deskew: the dominant stroke direction (4-fold gradient-orientation average, plus one residual pass)
   within +-12 degrees, turning about the image centre.
4. Ink score = 1 - min(R, G, B) of the normalised image: high for dark *and* for saturated strokes. A white
   top-hat wider than the strokes drops flat fills and shading; the threshold is relative to the strongest
   stroke nearby, above the paper's noise.
5. Remove ruled lines of lined paper (families of page-spanning thin lines, a lone margin rule), keeping
   stronger or differently coloured ink drawn on them.
6. Holes of the ink mask (regions not connected to the page border) = block interiors, found at several
   gap-closing sizes; a coarser level only adds blocks a finer level missed, or splits a finer hole that was
   two blocks joined through a gap in their shared edge, never squares off a closed non-rectangular region.
   A hatched block is closed by its outline alone: thinner hatching opened away, or, however wide it is drawn,
   the family of parallel cells its lines leave joined across those lines.
7. Each hole -> a box out to the stroke centre line (interior grown by half the local stroke width). Holes
   that are small (letters), not rectangular (text, curves), unfilled in a filled sketch, or the gaps
   between pillars closed by a drawn ground line are rejected; thin strips along blocks (edges drawn twice,
   overlaps) are merged into the blocks or flagged for the reader to judge against the library, and so are
   slots between two blocks drawn apart (walled by their sides, closed by an edge of theirs running on).
8. Outline colour per box: median Lab of the strongest stroke pixels per side, medoid over the sides not
   shared with another block or the ground line.

Output frame: boxes are axis-aligned in the *deskewed* frame: the image turned about its centre by minus the
measured page rotation (the inverse of a sheet rotated about the image centre, as the development manifest
and the renderer define their boxes), scaled back to the original image's pixels (pixel centres at
integers). For a straight page that is simply the image's own frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import networkx as nx
import numpy as np

from stackitup_drake.errors import SketchError
from stackitup_drake.sketch.model import iou_matrix

# Every threshold of the reader is one of the constants below; lengths in stroke widths ("_STROKES") are
# multiples of the measured stroke width, "_REL" fractions of the reference named in the comment.

# ---- decoding
MAX_SIDE = 8000  # larger images are refused before decoding
MIN_SIDE = 16  # smaller images are refused: too few pixels for a closed outline around an interior
WORK_SIDE = 1000  # long side of the working resolution
RETRY_ENLARGE = 2.0  # a page where no outline closes is read once more at this many times the working scale
MAX_WORK_STROKE, WORK_STROKE, MIN_WORK_SIDE = 5.5, 4.0, 800  # thicker strokes: work at a coarser scale, never under 800 px (small blocks)

# ---- light normalisation
LIGHT_SIDE = 96.0  # the paper's light is estimated at this long side: it varies slowly, so this is plenty
LIGHT_WINDOWS_PER_SIDE = 6  # dilation window = 1/6 of the page: wider than any block, so no fill is paper
MIN_PAPER_LEVEL = 8.0  # 8-bit floor of the paper estimate: no division by ~0 on a black region

# ---- ink
INK_BLUR_SIGMA = 0.8  # px: smooths paper grain and sensor noise, not the strokes (a few px wide)
MIN_INK_SCORE = 0.08  # pixels scoring above this (paper noise stays below) feed the rough Otsu threshold
MIN_INK_PIXELS = 20  # fewer candidate ink pixels than this: an empty page
OTSU_RANGE = (0.15, 0.6)  # the rough threshold is clipped to this: never paper noise, never only the darkest ink
ROUGH_SPECK_STROKES = 2.0  # stroke width assumed when dropping specks from the rough mask (not yet measured)
INK_LEVEL_PERCENTILE = 75  # the strokes' typical ink score: their strong core, not the anti-aliased rim
TOPHAT_STROKES = 3  # white top-hat (and local background) width: wider than a stroke, narrower than a fill
# Ink threshold relative to the strongest stroke nearby: low enough for a faint pencil line next to a dark
# one, high enough that a light fill next to its own dark outline stays paper.
LOCAL_REL = 0.35
LOCAL_STROKES = 4  # "nearby" for LOCAL_REL: a couple of stroke widths either side of a stroke
MIN_INK_FLOOR = 0.06  # the ink floor is at least this top-hat value, however clean the paper
NOISE_SIGMAS = 12  # ... and this many robust standard deviations of the top-hat above its median (paper)
MAD_TO_SIGMA = 1.4826  # median absolute deviation -> standard deviation of a normal distribution
MIN_SPECK_PX = 4.0  # ink components smaller than this many pixels are noise (JPEG speckle) ...
SPECK_STROKE_SQUARES = 3.0  # ... or than this many stroke-width squares (a stroke is far longer than wide)

# ---- deskew
MAX_DESKEW_DEG = 12.0  # a larger turn is taken as drawn (a tilted block), not as a turned page
MIN_DESKEW_DEG = 0.25  # a smaller turn is left alone: resampling would blur more than it straightens
ROTATION_SIDE = 600.0  # the page angle is measured at this long side at most: enough for an angle, fast
PROJECTION_RANGE_DEG, PROJECTION_STEP_DEG = 1.5, 0.05  # the projection refinement: how far and how finely
# ... taken only where it sharpens the projection by this factor: printed rules (long, straight, many) do; on
# plain paper the hand's own strokes, each a little off, pull it away from the page (gradients do better there)
PROJECTION_MIN_GAIN = 1.1
MIN_DESKEW_STRENGTH = 0.1  # the strokes' 4-fold orientation coherence (0..1) below which no angle is trusted

# ---- ruled lines
RULE_BAND_STROKES, RULE_BAND_MIN = 1.5, 5  # rows joined across a rule: tolerates a residual slope of ~0.5 deg
RULE_MARGIN_REL = 0.12  # a rule reaches into both margins: the outer 12 % of the page width on each side
RULE_FLOOR_REL = 0.4  # fraction of the ink floor: a faint rule dips under the floor in places, paper stays far below
MIN_RULE_FAMILY = 3  # at least this many evenly spaced lines make lined paper
RULE_SPACING_REL = 0.2  # "evenly": each spacing within 20 % (+1 px) of the median spacing ...
RULE_EVEN_SHARE = 0.6  # ... for at least this share of the spacings (a block edge may fall between rules)
MIN_RULE_PIXELS = 10  # ink pixels a rule needs for its level and colour to be measured
RULE_FAINT_PERCENTILE = 25  # a rule's own level and colour: its faintest quarter (block ink on it is stronger)
LONE_RULE_MAX_REL = 0.6  # a lone vertical line fainter than this fraction of the drawing's ink is a margin rule
RULE_LEVEL_MARGIN, RULE_LEVEL_MARGIN_REL = 0.05, 0.5  # ink above the rule's level by more is drawn on it ...
# ... unless it is still this faint beside the drawing's ink: a photo's light makes a rule's strength vary along
# it, and the stronger stretches of a rule left behind join two blocks into a box of empty paper (seed 97, 081)
RULE_INK_SHARE = 0.3
# A rule's stretch whose drawn-over dashes (ink stronger or of another colour than the rule) cover this share of a window
# of RULE_OVERDRAWN_STROKES stroke widths (at least RULE_OVERDRAWN_MIN_PX) is a block edge along the line; a
# stroke crossing the line keeps about one stroke width of a window, far less.
RULE_OVERDRAWN_STROKES, RULE_OVERDRAWN_MIN_PX, RULE_OVERDRAWN_SHARE = 10.0, 15, 0.3
RULE_ALONG_SHARE = 0.6  # a dash along the rule covers under this share of the rule's band across (a crossing stroke all of it)
RULE_CORE_PX = 1.0  # grid paper's major lines go by colour only within their own half width (+1 px) of their centre
RULE_COLOUR_TOL = 0.12  # ink whose colour differs from the rule's by more (per channel, 0..1) is drawn on it
# Bent rules (a photographed page tilts and bows its printed lines by a degree or more across the page, which
# the row-wise search cannot follow): straight runs of ink at least this share of the page side long (an
# opening with a 1 px line: a line a pixel or two thick keeps runs that long up to a slope of ~2 degrees at
# 1000 px) ...
BENT_RUN_REL = 0.08
BENT_STEP_PX = 7  # ... (thickened across by this many pixels first: a tilted hairline steps from row to row)
BENT_GAP_REL = 0.15  # ... joined across gaps this share of the page side (a faint or glared stretch)
BENT_SPAN_REL = 0.8  # ... into one line this share of the page side long at least, from margin to margin
BENT_ACROSS_REL = 0.05  # ... bowing across by at most this share of the page side
BENT_THICK_STROKES = 1.5  # ... and no thicker than this many stroke widths (a rule is a hairline)

# ---- holes (block interiors)
# Rectangularity: a hole must overlap its robust box at IoU >= this; a disc (a letter o) gets ~0.8 against
# its robust box, hand-drawn boxes >= 0.9 (thin ones, which wobble more, are judged by edge deviation).
MIN_RECT_IOU = 0.86
THIN_ASPECT = 3  # a hole this many times longer than wide is thin: judged by its edges' deviation instead
MIN_THIN_RECT_IOU = 0.5  # ... but a thin hole under this IoU is no box at all (a curve, a letter)
THIN_MAX_DEV_PX, THIN_MAX_DEV_STROKES = 1.0, 0.5  # ... its mean edge deviation: at most half a stroke (>= 1 px)
MAIN_RUN_REL, MAIN_RUN_PERCENTILE = 0.5, 90  # a robust box's rows/columns: over half the typical (90th pct) count
# When a gap had to be closed, each side of the hole must still be drawn along at least this fraction.
MIN_SIDE_DRAWN = 0.6
# A slot between two blocks closes at its end only where their edges overshoot towards each other: at most two
# overshoots across, so it is far longer (along the blocks' sides) than wide.
SLOT_ASPECT = 2.0
# ... and it is no slot where the boxes on both its sides are its own size (within this share, both ways): then
# it is one of a row of alike boxes (a hatched post's cells, a stack of equal bricks), not a gap between two blocks.
SLOT_ALIKE_REL = 0.25
# A hole that was one block at a finer level splits only along a mostly drawn wall (not an overshoot).
MIN_SPLIT_DRAWN = 0.75
MIN_SPLIT_AREA_REL = 0.6  # ... and only into parts covering this fraction of it (not into corner slivers)
# Inside a region closed at a finer level, a hole keeping more than this fraction of its area is that region
# squared off by the closing (a circle or a letter turned into a box), not a block cut out of it, unless it is a
# thin box (THIN_ASPECT: a post or a plank; a letter is about as wide as tall) drawn along MIN_SPLIT_DRAWN of
# each side (a circle's box is drawn only where the circle touches it).
SQUARED_OFF_REL = 0.7
# A block interior is at least this many stroke widths on its longer side (letter holes are 1-3 across).
MIN_LONG_STROKES = 3.0
MIN_LONG_PX = 6.0  # ... and at least this many pixels, however thin the strokes
# A smaller rectangular interior, down to SMALL_LONG_STROKES across, may be a small block (a cube drawn with
# a thick whiteboard marker) when its outline is part of a drawing at least SMALL_CONTEXT_STROKES long (a
# tower of cubes), not a lone mark: a letter's hole (#, o, B) sits in a glyph a few stroke widths across.
# Like a strip, it is then a block only if the library has a block of its size (hatching's cells are not).
SMALL_LONG_STROKES = 1.6
SMALL_RECT_IOU = 0.86
SMALL_CONTEXT_STROKES = 10.0
# ... and at least this fraction of the largest block's area.
MIN_AREA_REL = 0.004
# Gap-closing sizes as fractions of the image size (sqrt of its area); 0 = no closing. 2.4 % closes gaps of
# about 10 px in a 400 x 360 px scan; the coarser levels only matter for very sloppy corners.
CLOSE_LEVELS = (0.0, 0.006, 0.012, 0.018, 0.024, 0.03, 0.04, 0.05)
EXTEND_STROKES = 4.0  # a stroke this many stroke widths long has a direction to run on along (see _extended_strokes)

# ---- colour layers (coloured sketches): each outline colour's strokes alone, where blocks drawn over one
# another cut each other's interiors into pieces (a tilted plank across the tops of the crates it rests on)
LAYER_HUE_BINS = 72  # 5-degree bins of the strokes' Lab hue
LAYER_MIN_SHARE = 0.04  # a hue peak holding this share of the chromatic stroke pixels is one outline colour
LAYER_HUE_TOL = 22.0  # degrees: a pen's strokes (anti-aliased rims, light, JPEG) stay this close to its hue
LAYER_MIN_CHROMA_REL = 0.5  # a layer takes stroke pixels down to half the chroma of a coloured sketch
LAYER_MIN_PIXELS = 50  # fewer chromatic stroke-core pixels than this: no layers
LAYER_MIN_SIDE_STROKES = 1.5  # a layer's hole narrower than this is a gap inside a stroke, not a block
LAYER_SAME_IOU = 0.9  # two holes this alike are one outline
LAYER_PIECE_INSIDE = 0.8  # a hole of the whole drawing lying this much inside a layer's hole ...
LAYER_PIECE_AREA = 1.2  # ... and not larger than it is that block, or a piece cut off it by another's edge

# ---- hatching: a block's interior hatched with thinner strokes than its outline (a lighter hand), which cut it
# into strips and triangles; the outlines alone (the thin strokes opened away) close the block
HATCH_OPEN_STROKES = (0.8, 1.2, 1.6)  # openings tried, in stroke widths: the measured width is the hatching's own where it dominates the ink
HATCH_REL = 0.8  # a hatch line is at most this fraction of its block's outline width (a hatch pen is pressed lighter; outlines vary +-10 %)
HATCH_MIN_SW = 3.0  # px: under this stroke width a thin and a normal stroke are a pixel apart: no hatching is looked for
HATCH_MIN_WIDTH_REL = 0.5  # a removed line is at least half the opening wide (narrower residue is a stroke's shaved rim)
HATCH_LINE_STROKES = 3.0  # a hatch line is a thin stroke at least this many stroke widths long (not a speck)
HATCH_MIN_LINES = 2  # at least this many parallel hatch lines at distinct offsets (fragments of one weak edge are collinear)
HATCH_ANGLE_TOL = 20.0  # degrees: hatch lines of one block are parallel within this
HATCH_OFFSET_STROKES = 1.0  # two hatch lines are distinct when their offsets differ by a stroke width
# Hatching as the cells it leaves: whatever the pens' widths (at the working scale a hatch line and an outline are
# often the same pixels wide), parallel hatch lines cut an interior into a family of long, thin, parallel cells,
# each beside the next across one line; with the lines filled back in, the cells make up the block's interior.
HATCH_CELL_ELONGATION = 2.5  # a cell between two hatch lines is this many times longer than wide (ends excepted)
HATCH_CELL_MIN = 3  # cells: at least two hatch lines
HATCH_CELL_WIDTH_RATIO = 2.0  # cells of one family (and the end cells beside it) are alike wide: within 2x
HATCH_CELL_SEP_STROKES = 1.5  # two cells of a family are at most this many stroke widths (+1 px) apart: one line
HATCH_CELL_AXIS_DEG = 10.0  # a family within this of level or upright looks like thin planks drawn flush ...
HATCH_CELL_AXIS_MIN = 4  # ... so it needs this many cells,
HATCH_CELL_AXIS_STROKES = 3.0  # ... each at most this many stroke widths wide,
HATCH_CELL_PITCH_TOL, HATCH_CELL_EVEN_SHARE = 0.35, 0.7  # ... evenly spaced (70 % of the spacings within 35 % of theirs),
HATCH_CELL_INSIDE = 0.95  # ... each lying this much inside the box they make up (hatching fills its block);
HATCH_CELL_STACK_MIN = 5  # a stack of short cells (across a narrow block) needs this many,
HATCH_CELL_BOXY = 0.6  # ... each filling this share of its box (no triangle of a slanted hatching),
HATCH_CELL_SPACING_RATIO = 3.0  # ... and spaced alike within 3x
# Level or upright cells with their lines filled in are box-shaped: IoU with their robust box at least this (a
# sloppy hand's bowed sides allowed: alike cells, each on the next, make no L or T); slanted ones as any hole
HATCH_CELL_RECT_IOU = 0.7
HATCH_CELL_SAME_IOU = 0.75  # families found at two gap-closing sizes this alike are one
HATCH_CELL_OVERLAP = 0.5  # a family lying this much inside a larger one found before is a piece of it
HATCH_CELL_LEVELS = 3  # the cells are looked for at the first gap-closing sizes (hatch lines stop short of the outline)
HATCH_CELL_MAX_AREA_REL = 0.25  # a cell is at most this share of the page (not the paper around a frame)
HATCH_CELL_CLOSE_DEG = (0.0, 45.0, 90.0, 135.0)  # ... by a square, and by lines along the hatching
# Slanted hatching drawn with the outline's own pen, touching itself so that its cells break into pieces: the
# hatch lines are the ink an opening by a line at their own angle (HATCH_SLANT_STROKES stroke widths long, and
# HATCH_SLANT_SPREAD_DEG either side for a hand's uneven lines) keeps. With them taken away and the long level and
# upright strokes (HATCH_AXIS_STROKES stroke widths: the outline, where the lines crossed it) put back, the
# outline closes one hole; it is a hatched block where at least HATCH_MIN_LINES parallel lines,
# HATCH_SLANT_MIN_DEG or more off level and upright, lie inside it. The stroke width is the mask's own: the
# page's, measured on the rough first threshold, can be half of it.
HATCH_SLANT_STROKES, HATCH_AXIS_STROKES = 3.0, 6.0
HATCH_SLANT_SPREAD_DEG = (-6.0, -3.0, 0.0, 3.0, 6.0)
HATCH_SLANT_MIN_DEG = 20.0

# ---- per box
LOCAL_STROKE_PERCENTILE = 90  # an outline's width: its ridge's 90th percentile (the core, not thin ends)
MIN_OUTLINE_PIXELS = 10  # fewer outline pixels than this: the global stroke width instead
MIN_COLOUR_PIXELS = 6  # a side with fewer outline pixels gives no colour
COLOUR_CORE_PERCENTILE = 50  # a side's colour: its stronger half (the pigment, not the anti-aliased rim)
SHARED_OVERLAP_REL = 0.3  # two sides lie on one line only where the boxes overlap by 30 % of the smaller one
COLOURED_MIN_CHROMA = 15.0  # median outline chroma (Lab) from which a sketch reads as colour-labelled
# Two edges this close are one line: a stroke width and a half (both strokes' halves), plus rounding.
EDGE_TOL_STROKES, EDGE_TOL_PX = 1.5, 2.0

# ---- filled sketches, strips, ground line
FILLED_MIN_FILL = 0.06  # median interior ink score over the paper's from which a sketch can be a filled one
MIN_FILL_PIXELS = 4  # an interior's fill is measured on at least this many pixels away from the strokes
FILLED_REL, FILLED_SHARE = 0.5, 0.6  # filled: 60 % of the interiors at least half the median fill
UNFILLED_REL = 0.4  # in a filled sketch, an interior under 40 % of the median fill is a gap between blocks
STRIP_MAX_STROKES = 1.5  # a strip's interior is under this many of its stroke widths (an edge drawn twice) ...
STRIP_MAX_REL = 0.6  # ... and thinner than this fraction of the block beside it
STRIP_COVER_REL = 0.8  # the blocks beside a strip cover at least 80 % of its length
OVERLAP_MIN_FILL_REL = 0.7  # a filled strip (this fraction of the median fill) between two blocks: their overlap
GROUND_RUN_REL = 0.06  # ground line: horizontal runs of at least 6 % of the structure's width ...
GROUND_JOIN_REL = 0.05  # ... joined across gaps of 5 % of it (a wobbly or dashed line) ...
GROUND_BAND_STROKES = 2  # ... in a band about two stroke widths tall (a slightly sloping line)
GROUND_MIN_SPAN_REL = 0.6  # the joined line spans at least 60 % of the structure's width ...
GROUND_MAX_BANDS, GROUND_SLOPE_REL = 3, 0.03  # ... is at most 3 bands (+3 % of the width for a slope) tall ...
GROUND_REACH_STROKES, GROUND_REACH_REL = 3, 0.05  # ... lies within 3 strokes (+5 % of the tallest box) of the bottom
GROUND_OVERHANG_STROKES = 2  # ... and reaches at least 2 stroke widths past one side of the structure
# A gap between pillars on the ground line: its neighbours reach 80 % of its height, and a block above covers
# half its width.
GAP_NEIGHBOUR_REL, GAP_COVER_REL = 0.8, 0.5


@dataclass
class RasterBox:
    """One detected block outline. ``box_px`` = [x0, y0, x1, y1] in original pixels (deskewed frame)."""

    box_px: np.ndarray
    color_lab: np.ndarray  # median Lab (L 0..100) of the outline's stroke pixels, after light normalisation
    color_hex: str
    stroke_px: float  # the outline's stroke width in original pixels
    rect_iou: float  # hole vs its box: how rectangular the interior is
    fill: float  # mean ink score of the interior (0 = paper)
    level: int = 0  # the gap-closing level at which the outline first closed (0 = closed as drawn)
    drawn: float = 1.0  # fraction of the outline drawn (the rest was bridged by gap closing)
    strip: bool = False  # a thin strip between blocks: a gap or overlap, unless the library has such a block
    small: bool = False  # a small hole (SMALL_LONG_STROKES): a block only if the library has one about its size


@dataclass
class RasterResult:
    """Everything read from one image."""

    boxes: list[RasterBox]
    coloured: bool  # the outlines are chromatic (colour-labelled sketch) rather than dark ink
    image_size: tuple[int, int]  # (width, height) of the original image
    angle_deg: float  # the page rotation that was removed
    stroke_px: float
    ground_y_px: float | None = None  # a drawn ground line (original pixels, deskewed frame), if any
    filled: bool = False
    work_scale: float = 1.0  # original pixels per working pixel


# ----------------------------------------------------------------------------------------------- decoding


def _image_size(path: Path) -> tuple[int, int, bool]:
    """(width, height, has_alpha) from the header only; SketchError if the file is not an image."""
    try:
        from PIL import Image, UnidentifiedImageError
    except ImportError:  # pragma: no cover - Pillow is optional; fall back to a cheap reduced decode
        img = cv2.imread(str(path), cv2.IMREAD_REDUCED_COLOR_8)
        if img is None:
            raise SketchError(f"{path}: not an image that can be read (PNG, JPEG, ...)") from None
        return img.shape[1] * 8, img.shape[0] * 8, False
    Image.MAX_IMAGE_PIXELS = None  # we check the size ourselves, from the header
    try:
        with Image.open(path) as im:
            w, h = im.size
            alpha = im.mode in ("RGBA", "LA", "PA", "La") or "transparency" in im.info
    except UnidentifiedImageError:
        raise SketchError(f"{path}: not an image that can be read (PNG, JPEG, ...)") from None
    except OSError as exc:
        raise SketchError(f"{path}: cannot read image: {exc}") from None
    return w, h, alpha


def load_image(path: str | Path, work_side: int = WORK_SIDE) -> tuple[np.ndarray, float, tuple[int, int]]:
    """Decode an image at a working resolution: (BGR uint8, original pixels per working pixel, (W, H))."""
    path = Path(path)
    if not path.is_file():
        raise SketchError(f"{path}: no such file")
    w, h, alpha = _image_size(path)
    if max(w, h) > MAX_SIDE:
        raise SketchError(f"{path}: image is {w}x{h} px; the largest side allowed is {MAX_SIDE} px")
    if min(w, h) < MIN_SIDE:
        raise SketchError(f"{path}: image is only {w}x{h} px")
    reduce = 1
    while reduce < 8 and max(w, h) / (reduce * 2) >= work_side:
        reduce *= 2
    flag = {1: cv2.IMREAD_COLOR, 2: cv2.IMREAD_REDUCED_COLOR_2, 4: cv2.IMREAD_REDUCED_COLOR_4,
            8: cv2.IMREAD_REDUCED_COLOR_8}[reduce]
    if alpha:
        raw = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
        img = None if raw is None else _composite_on_white(raw)
    else:
        img = cv2.imread(str(path), flag)
    if img is None:
        raise SketchError(f"{path}: cannot decode the image")
    # cv2 applies the EXIF orientation; the original frame is the decoded one at full size.
    if (img.shape[1] > img.shape[0]) != (w > h) and w != h:
        w, h = h, w
    if max(img.shape[:2]) > work_side:
        f = work_side / max(img.shape[:2])
        img = cv2.resize(img, (max(1, round(img.shape[1] * f)), max(1, round(img.shape[0] * f))),
                         interpolation=cv2.INTER_AREA)
    return img, w / img.shape[1], (w, h)


def _composite_on_white(raw: np.ndarray) -> np.ndarray:
    """Any decoded image (grey, BGR, BGRA, 16-bit) -> BGR uint8, transparent areas white."""
    if raw.dtype != np.uint8:
        raw = (raw.astype(np.float32) * (255.0 / np.iinfo(raw.dtype).max)).astype(np.uint8)
    if raw.ndim == 2:
        return cv2.cvtColor(raw, cv2.COLOR_GRAY2BGR)
    if raw.shape[2] == 4:
        a = raw[..., 3:4].astype(np.float32) / 255.0
        return (raw[..., :3].astype(np.float32) * a + 255.0 * (1 - a)).astype(np.uint8)
    if raw.shape[2] == 2:
        g = raw[..., :1].astype(np.float32)
        a = raw[..., 1:2].astype(np.float32) / 255.0
        return np.repeat(g * a + 255.0 * (1 - a), 3, axis=2).astype(np.uint8)
    return raw[..., :3]


# ----------------------------------------------------------------------------------------------- ink maps


def _square(k: int) -> np.ndarray:
    """A k x k structuring element (square kernels are separable, hence fast at any size)."""
    return np.ones((int(k), int(k)), np.uint8)


def normalise_light(bgr: np.ndarray) -> np.ndarray:
    """Divide by the paper's brightness, estimated per channel by a large grey dilation at low resolution.

    The dilation window (a sixth of the page) is wider than any block, so a block's light fill is not taken
    for paper; the result is float32 with paper ~ 1 and the paper's tint removed (a white balance).
    """
    h, w = bgr.shape[:2]
    f = LIGHT_SIDE / max(h, w)
    small = cv2.resize(bgr, (max(8, round(w * f)), max(8, round(h * f))), interpolation=cv2.INTER_AREA)
    k = max(3, int(round(max(small.shape[:2]) / LIGHT_WINDOWS_PER_SIDE)) | 1)
    bg = cv2.dilate(small, _square(k))
    bg = cv2.GaussianBlur(bg.astype(np.float32), (0, 0), k / 2)
    bg = cv2.resize(bg, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(bgr.astype(np.float32) / np.maximum(bg, MIN_PAPER_LEVEL), 0.0, 1.0)


def ink_score(norm: np.ndarray) -> np.ndarray:
    """1 - min(B, G, R): 0 on paper, high for dark ink and for saturated colour alike."""
    return 1.0 - norm.min(axis=2)


def _otsu(values: np.ndarray) -> float:
    """Otsu threshold of values in [0, 1]."""
    hist, edges = np.histogram(values, bins=128, range=(0.0, 1.0))
    p = hist.astype(float) / max(1, hist.sum())
    omega = np.cumsum(p)
    mu = np.cumsum(p * (edges[:-1] + edges[1:]) / 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        sigma_b = (mu[-1] * omega - mu) ** 2 / (omega * (1 - omega))
    sigma_b = np.nan_to_num(sigma_b)
    return float(edges[int(np.argmax(sigma_b)) + 1])


def stroke_width(mask: np.ndarray) -> float:
    """Typical stroke width of a binary mask: twice the distance transform along the strokes' ridges."""
    dist = cv2.distanceTransform(mask.astype(np.uint8), cv2.DIST_L2, 3)
    ridge = (dist >= cv2.dilate(dist, np.ones((3, 3), np.uint8))) & (dist > 0)
    if not ridge.any():
        return 1.0
    return max(1.0, 2.0 * float(np.median(dist[ridge])) - 1.0)


@dataclass
class Ink:
    """The ink maps of one (deskewed) working image."""

    mask: np.ndarray  # uint8 0/1
    top: np.ndarray  # white top-hat of the smoothed ink score
    floor: float  # the top-hat value above which a pixel can be ink
    sw: float  # typical stroke width, pixels
    level: float  # typical ink score of the strokes


def ink_mask(score: np.ndarray) -> Ink:
    """Thin strokes that stand out from their surroundings.

    A white top-hat wider than the strokes removes flat regions (fills, shading). The threshold is local:
    a fraction of the strongest top-hat value within a couple of stroke widths, so a light (yellow, pencil)
    stroke counts as fully as a black one, while a light fill next to its own dark outline does not; a floor
    above the paper's top-hat noise keeps bare paper out.
    """
    score = cv2.GaussianBlur(score, (0, 0), INK_BLUR_SIGMA)  # paper grain and sensor noise
    strong = score[score > MIN_INK_SCORE]
    if strong.size < MIN_INK_PIXELS:
        raise SketchError("empty page: no drawing found")
    rough_thr = float(np.clip(_otsu(strong), *OTSU_RANGE))
    rough = _drop_specks((score >= rough_thr).astype(np.uint8), ROUGH_SPECK_STROKES) > 0
    if rough.sum() < MIN_INK_PIXELS:
        raise SketchError("empty page: no drawing found")
    sw = stroke_width(rough)
    level = float(np.percentile(score[rough], INK_LEVEL_PERCENTILE))
    k = int(round(TOPHAT_STROKES * sw + 3)) | 1
    top = cv2.morphologyEx(score, cv2.MORPH_TOPHAT, _square(k))
    kl = int(round(LOCAL_STROKES * sw + 3)) | 1
    local = cv2.dilate(top, _square(kl))
    # Noise floor from the top-hat itself (it is ~0 on paper, whatever the light did to the page).
    sub = top[::3, ::3]  # robust statistics need no more
    med = float(np.median(sub))
    floor = max(MIN_INK_FLOOR, med + NOISE_SIGMAS * MAD_TO_SIGMA * float(np.median(np.abs(sub - med))))
    mask = ((top >= floor) & (top >= LOCAL_REL * local)).astype(np.uint8)
    return Ink(_drop_specks(mask, sw), top, floor, sw, level)


def _drop_specks(mask: np.ndarray, sw: float) -> np.ndarray:
    """Remove ink components smaller than a few stroke-width squares (paper noise, JPEG speckle)."""
    _, lab, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= max(MIN_SPECK_PX, SPECK_STROKE_SQUARES * sw * sw)
    keep[0] = False
    return keep[lab].astype(np.uint8)


# ----------------------------------------------------------------------------------------------- deskew


def dominant_angle(score: np.ndarray, mask: np.ndarray) -> tuple[float, float]:
    """(angle in degrees, strength in 0..1) of the strokes' dominant direction modulo 90 degrees.

    Gradient orientations phi are averaged as exp(4 i phi), so horizontal and vertical strokes agree; the
    angle is how far the page's axes are turned (positive = counter-clockwise as seen on screen).
    """
    g = cv2.GaussianBlur(score, (0, 0), 1.0)
    gx = cv2.Sobel(g, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(g, cv2.CV_32F, 0, 1, ksize=3)
    near = cv2.dilate(mask, np.ones((3, 3), np.uint8)).astype(bool)
    gx, gy = gx[near], gy[near]
    w = gx * gx + gy * gy
    if w.sum() <= 0:
        return 0.0, 0.0
    phi = np.arctan2(gy, gx)
    c, s = float((w * np.cos(4 * phi)).sum()), float((w * np.sin(4 * phi)).sum())
    strength = math.hypot(c, s) / float(w.sum())
    # Image y points down, so a counter-clockwise page turn shows as a negative image-frame angle.
    return -math.degrees(math.atan2(s, c) / 4), strength


def estimate_rotation(norm: np.ndarray) -> tuple[float, float]:
    """(page rotation in degrees, stroke width in pixels of ``norm``); the rotation is 0 when none is
    measurable or it is outside +-MAX_DESKEW_DEG.

    Measured at up to ~600 px (enough for an angle) in two steps: gradient orientations on a pixel grid lean
    towards the axes, so the first estimate falls a few per cent short; the residual measured on the turned
    image is added.
    """
    f = min(1.0, ROTATION_SIDE / max(norm.shape[:2]))
    small = norm if f == 1.0 else cv2.resize(norm, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
    try:
        score = ink_score(small)
        ink = ink_mask(score)
    except SketchError:
        return 0.0, 1.0
    sw = ink.sw / f
    angle, strength = dominant_angle(score, ink.mask)
    if not (MIN_DESKEW_DEG <= abs(angle) <= MAX_DESKEW_DEG and strength >= MIN_DESKEW_STRENGTH):
        return 0.0, sw
    centre = ((small.shape[1] - 1) / 2, (small.shape[0] - 1) / 2)
    turned = cv2.warpAffine(small, _rotation(angle, centre), (small.shape[1], small.shape[0]),
                            flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    turned_score = ink_score(turned)
    try:
        residual, _ = dominant_angle(turned_score, ink_mask(turned_score).mask)
    except SketchError:
        residual = 0.0
    angle = angle + residual if abs(angle + residual) <= MAX_DESKEW_DEG else angle
    return _sharpest_projection(score * ink.mask, angle), sw


def _sharpest_projection(score: np.ndarray, angle: float) -> float:
    """``angle`` refined to the turn within +-PROJECTION_RANGE_DEG whose ink projects most sharply on the rows
    and columns (the sum of squared row and column sums): a paper's printed rules and grid project to a few
    peaks only when they are axis-aligned, to a fraction of a degree, where the gradient orientations leave up
    to a degree (and a long rule a few pixels off its row is not removed). ``score``: the ink score of the
    measuring image, paper set to 0."""
    h, w = score.shape[:2]
    centre = ((w - 1) / 2, (h - 1) / 2)

    def sharpness(a: float) -> float:
        turned = cv2.warpAffine(score, _rotation(a, centre), (w, h), flags=cv2.INTER_LINEAR,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        return float((turned.sum(axis=1) ** 2).sum() + (turned.sum(axis=0) ** 2).sum())

    tried = [float(a) for a in angle + np.arange(-PROJECTION_RANGE_DEG, PROJECTION_RANGE_DEG + 1e-9, PROJECTION_STEP_DEG)
             if abs(a) <= MAX_DESKEW_DEG]
    values = [sharpness(a) for a in tried]
    best = tried[int(np.argmax(values))]
    if max(values) < PROJECTION_MIN_GAIN * sharpness(angle):
        return angle  # no printed lines to align: a hand's strokes, each a little off, say less than gradients
    return best if abs(best) >= MIN_DESKEW_DEG else 0.0


def _rotation(angle_deg: float, centre: tuple[float, float]) -> np.ndarray:
    """2x3 affine matrix that turns the image by -angle about centre (undoing a page turn of +angle)."""
    return cv2.getRotationMatrix2D(centre, -angle_deg, 1.0)


# ----------------------------------------------------------------------------------------------- ruled lines


def remove_ruled_lines(ink: Ink, norm: np.ndarray, by_colour: bool = False) -> tuple[np.ndarray, int]:
    """Erase lined-paper rules from the ink mask; returns (mask, number of rules removed).

    A rule is a thin line present along most of a row (the row's median top-hat is ink), reaching into both
    margins, and either one of a family of >= 3 evenly spaced such lines or a lone vertical one (a margin
    rule) fainter than the drawing. Only the rule's own ink goes: a pixel on it survives when it is clearly stronger or of
    another colour (a block edge drawn along it, a stroke crossing it). Vertical rules likewise.
    ``by_colour``: a rule's pixels go by their colour alone (within twice the usual tolerance), whatever their
    strength: grid paper's major lines, whose strength varies along them.
    """
    removed = 0
    out = ink.mask.copy()
    ink_rgb = None
    band = int(max(RULE_BAND_MIN, round(RULE_BAND_STROKES * ink.sw))) | 1  # tolerates a residual slope of ~0.5 degrees
    for axis in (0, 1):  # 0: horizontal rules, 1: vertical rules
        m = np.ascontiguousarray(out if axis == 0 else out.T)
        t = ink.top if axis == 0 else ink.top.T
        h, w = m.shape
        tb = cv2.dilate(t, np.ones((band, 1), np.uint8))  # tolerate a little residual slope
        edge = max(3, int(RULE_MARGIN_REL * w))
        lo = RULE_FLOOR_REL * ink.floor  # a faint rule may dip under the ink floor in places; paper stays far below
        on_row = ((np.median(tb, axis=1) >= lo) & (np.median(tb[:, :edge], axis=1) >= lo)
                  & (np.median(tb[:, -edge:], axis=1) >= lo))
        if not on_row.any():
            continue
        idx = np.flatnonzero(on_row)
        thin = band + 2 * max(2.0, ink.sw) + 2  # rows a thin line covers after the band dilation
        groups = [g for g in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if len(g) <= thin]
        if not groups:
            continue
        family = False
        if len(groups) >= MIN_RULE_FAMILY:
            gaps = np.diff([g.mean() for g in groups])
            even = np.abs(gaps - np.median(gaps)) <= RULE_SPACING_REL * np.median(gaps) + 1
            family = even.mean() >= RULE_EVEN_SHARE
        spans = [slice(max(0, g[0] - band // 2), min(h, g[-1] + band // 2 + 1)) for g in groups]
        # The rules are one pen: their level and colour come from the faintest part of every rule (block
        # ink along a rule is stronger, and may cover most of one rule but not all of them). Both are taken
        # relative to the local background (top-hat; colour divided by the local paper or fill colour), so a
        # rule seen through a block's translucent fill still reads as the rule.
        if ink_rgb is None:
            k = int(round(TOPHAT_STROKES * ink.sw + 3)) | 1
            local_bg = cv2.morphologyEx(norm, cv2.MORPH_CLOSE, _square(k))
            ink_rgb = np.clip(norm / np.maximum(local_bg, 1e-3), 0.0, 1.0)
        col = ink_rgb if axis == 0 else ink_rgb.transpose(1, 0, 2)
        levels, colours = [], []
        for rows in spans:
            on = m[rows] > 0
            if on.sum() >= MIN_RULE_PIXELS:
                tv = t[rows][on]
                faint = tv <= np.percentile(tv, RULE_FAINT_PERCENTILE)
                levels.append(float(np.median(tv[faint])))
                colours.append(np.median(col[rows][on][faint], axis=0))
        if not levels:
            continue
        rule_level = float(np.median(levels))
        if not family and (axis == 0 or rule_level > LONE_RULE_MAX_REL * ink.level):
            continue  # a lone horizontal line (a ground line) or one as strong as the drawing: no rule
        rule_col = np.median(np.array(colours), axis=0)
        for g, rows in zip(groups, spans):
            d = np.abs(col[rows] - rule_col).max(axis=2)
            if by_colour:
                same = d <= 2 * RULE_COLOUR_TOL
                # only the rule's own width about its centre: a block edge drawn a little off it stays
                across = (m[rows] > 0).sum(axis=0)
                half = 0.5 * float(np.median(across[across > 0])) + RULE_CORE_PX if (across > 0).any() else 0.0
                offset = np.arange(rows.start, rows.stop) - float(g.mean())
                same &= (np.abs(offset) <= half)[:, None]
            else:
                same = ((t[rows] <= max(rule_level + max(RULE_LEVEL_MARGIN, RULE_LEVEL_MARGIN_REL * rule_level),
                                        RULE_INK_SHARE * ink.level))
                        & (d <= RULE_COLOUR_TOL))
            if not by_colour:  # (the colour pass: a major line's own strength and colour vary along it)
                same[:, _drawn_along(m[rows] > 0, same, ink.sw)] = False
            m[rows][same & (m[rows] > 0)] = 0
            removed += 1
        out = m if axis == 0 else np.ascontiguousarray(m.T)
    return out, removed


def remove_bent_rules(ink: Ink, mask: np.ndarray) -> tuple[np.ndarray, int]:
    """Erase printed rules that remove_ruled_lines, which looks along pixel rows, misses because the page
    photo tilts or bows them; returns (mask, number of rules removed).

    Such a rule is a hairline (BENT_THICK_STROKES) of long straight runs (BENT_RUN_REL of the page side),
    joined across gaps into one line that runs from margin to margin (BENT_SPAN_REL, RULE_MARGIN_REL)
    bowing by little (BENT_ACROSS_REL), fainter than the drawing (LONE_RULE_MAX_REL: printed, not drawn);
    together with the others along either axis, one of at least MIN_RULE_FAMILY such lines (a lone long line
    is a ground line). A block's edge is far shorter than the page, and one drawn along a rule is stronger
    than the rules' faint ink: it stays.
    """
    found = []  # per axis: (the top-hat seen along that axis, the rules' pixels there, their count)
    for axis in (0, 1):  # 0: horizontal rules, 1: vertical rules
        m = np.ascontiguousarray(mask if axis == 0 else mask.T)
        side = m.shape[1]
        # Thickened across first, so that a run survives the steps of a tilted or bowed hairline.
        thick = cv2.dilate(m, np.ones((BENT_STEP_PX, 1), np.uint8))
        run = cv2.morphologyEx(thick, cv2.MORPH_OPEN, np.ones((1, max(3, int(BENT_RUN_REL * side))), np.uint8)) & m
        joined = cv2.dilate(run, np.ones((BENT_STEP_PX, max(3, int(BENT_GAP_REL * side))), np.uint8))
        n, lab, stats, _ = cv2.connectedComponentsWithStats(joined, connectivity=8)
        left, span, across = stats[:, cv2.CC_STAT_LEFT], stats[:, cv2.CC_STAT_WIDTH], stats[:, cv2.CC_STAT_HEIGHT]
        pixels = np.bincount(lab[run > 0], minlength=n)
        edge = RULE_MARGIN_REL * side
        rules = np.flatnonzero((span >= BENT_SPAN_REL * side) & (left <= edge) & (left + span >= side - edge)
                               & (across <= BENT_ACROSS_REL * side + BENT_STEP_PX)
                               & (pixels <= BENT_THICK_STROKES * ink.sw * span))
        # Printed, not drawn: each line fainter than the drawing (a long plank's edge is as strong as the rest).
        t = ink.top if axis == 0 else ink.top.T
        rules = [k for k in rules[rules > 0] if np.median(t[(lab == k) & (run > 0)]) <= LONE_RULE_MAX_REL * ink.level]
        found.append((t, np.isin(lab, rules) & (run > 0), len(rules)))
    count = sum(k for _, _, k in found)
    if count < MIN_RULE_FAMILY:
        return mask, 0
    tv = np.concatenate([t[on] for t, on, _ in found])
    level = float(np.median(tv[tv <= np.percentile(tv, RULE_FAINT_PERCENTILE)]))  # the rules' own faint ink
    out = mask.copy()
    for axis, (t, on, _) in enumerate(found):
        same = on & (t <= level + max(RULE_LEVEL_MARGIN, RULE_LEVEL_MARGIN_REL * level))
        (out if axis == 0 else out.T)[same] = 0
    return out, count


def _drawn_along(on: np.ndarray, rule: np.ndarray, sw: float) -> np.ndarray:
    """Positions along a rule (``on``: ink in its band, rows across it; ``rule``: what the rule's removal would
    take) where a block edge is drawn along it: it survives the removal only where stronger than the rule, in
    dashes; where they are dense, the stretch between them is the drawn edge. A stroke crossing the rule covers
    the band across; one along it, a stroke width of it."""
    drawn_on = (on & ~rule).sum(axis=0)
    kept = ((drawn_on > 0) & (drawn_on < RULE_ALONG_SHARE * on.shape[0])).astype(np.uint8)[None]
    win = int(max(RULE_OVERDRAWN_MIN_PX, RULE_OVERDRAWN_STROKES * sw)) | 1
    dense = cv2.blur(kept.astype(np.float32), (win, 1)) >= RULE_OVERDRAWN_SHARE
    between = cv2.morphologyEx(kept, cv2.MORPH_CLOSE, np.ones((1, win), np.uint8)) > 0  # not past the ends
    return (dense & between)[0]


# ----------------------------------------------------------------------------------------------- holes


@dataclass
class _Hole:
    level: int
    label: int
    interior: np.ndarray  # [x0, y0, x1, y1] interior extent (pixel centres, inclusive), working frame
    area: float
    rect_iou: float
    bbox: tuple[int, int, int, int]  # x, y, w, h of the component
    roi: np.ndarray  # the hole (islands filled) inside bbox
    drawn: float = 1.0  # fraction of its outline that is drawn ink rather than bridged by gap closing
    small: bool = False  # under MIN_LONG_STROKES across: a block only if the library has one its size
    hatched: bool = False  # closed only with the hatching inside it opened away (its fill says nothing)


def _holes(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Labels and stats of the background components that do not touch the image border."""
    bg = (mask == 0).astype(np.uint8)
    _, lab, stats, _ = cv2.connectedComponentsWithStats(bg, connectivity=4)
    x, y, w, h = (stats[:, i] for i in range(4))
    H, W = mask.shape
    inner = (x > 0) & (y > 0) & (x + w < W) & (y + h < H)
    inner[0] = False  # label 0 is the ink
    stats = stats.copy()
    stats[~inner, cv2.CC_STAT_AREA] = 0  # mark border-touching regions as "outside"
    return lab, stats


def _measure(lab: np.ndarray, stats: np.ndarray, label: int, level: int) -> _Hole:
    """Robust interior box and rectangularity of one hole (its enclosed islands count as inside)."""
    x, y, w, h, _ = stats[label]
    roi = (lab[y : y + h, x : x + w] == label).astype(np.uint8)
    cnts, _ = cv2.findContours(roi, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    filled = np.zeros_like(roi)
    cv2.drawContours(filled, cnts, -1, 1, thickness=-1)
    area = float(filled.sum())
    cols, rows = filled.sum(axis=0), filled.sum(axis=1)
    cx0, cx1 = _main_run(cols)
    ry0, ry1 = _main_run(rows)
    box_area = (cx1 - cx0 + 1) * (ry1 - ry0 + 1)
    inter = float(filled[ry0 : ry1 + 1, cx0 : cx1 + 1].sum())
    iou = inter / (area + box_area - inter)
    return _Hole(level, label, np.array([x + cx0, y + ry0, x + cx1, y + ry1], float), area, iou, (x, y, w, h),
                 filled)


def _main_run(counts: np.ndarray) -> tuple[int, int]:
    """The contiguous run of indices with counts >= half the typical count, around the peak."""
    thr = MAIN_RUN_REL * np.percentile(counts[counts > 0], MAIN_RUN_PERCENTILE)
    on = counts >= thr
    peak = int(np.argmax(counts))
    lo = peak
    while lo > 0 and on[lo - 1]:
        lo -= 1
    hi = peak
    while hi < len(on) - 1 and on[hi + 1]:
        hi += 1
    return lo, hi


def _extended_strokes(mask: np.ndarray, reach: int, sw: float) -> np.ndarray:
    """The level and upright strokes (EXTEND_STROKES stroke widths long at least) run on along their own
    direction by ``reach`` pixels at each end. A square's closing fills a gap where one stroke overshoots the
    corner, but not an open corner where both stop short of it: there a square placed outside the corner
    touches neither. Run on, the two strokes cross."""
    level, upright = _level_and_upright(mask, int(math.ceil(EXTEND_STROKES * sw)) | 1)
    return (cv2.dilate(level, np.ones((1, 2 * reach + 1), np.uint8))
            | cv2.dilate(upright, np.ones((2 * reach + 1, 1), np.uint8)))


def _candidate_holes(mask: np.ndarray, k: int, level: int, min_long: float, sw: float, extend: bool = False):
    """Holes at one gap-closing size k (with the strokes also run on by k / 2 where ``extend``).

    Returns (labels, areas per label, {label: hole}) where the dict holds the holes that look like block
    interiors: big enough, rectangular, and (when gaps had to be closed) with each side mostly drawn.
    """
    m = mask
    if k >= 2:
        m = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, _square(k))
    if extend:
        m = m | _extended_strokes(mask, k // 2, sw)
    lab, stats = _holes(m)
    areas = stats[:, cv2.CC_STAT_AREA]
    small_long = max(MIN_LONG_PX, SMALL_LONG_STROKES * sw)
    ok = (areas >= 2 * small_long) & (np.maximum(stats[:, 2], stats[:, 3]) >= small_long)
    glyphs = None  # the ink's connected components, measured only when a small hole needs them
    holes = {}
    for label in np.flatnonzero(ok):
        hole = _measure(lab, stats, int(label), level)
        iw, ih = hole.interior[2] - hole.interior[0] + 1, hole.interior[3] - hole.interior[1] + 1
        if max(iw, ih) < small_long or not _rectangular(hole, iw, ih, sw):
            continue
        if max(iw, ih) < min_long:
            if glyphs is None:
                glyphs = cv2.connectedComponentsWithStats(m, connectivity=8)
            if hole.rect_iou < SMALL_RECT_IOU or _context(glyphs, hole) < SMALL_CONTEXT_STROKES * sw:
                continue
            hole.small = True
        if k >= 2:
            hole.drawn = float(side_coverage(mask, hole.interior, k, sw).min())
            if hole.drawn < MIN_SIDE_DRAWN:
                continue
        holes[int(label)] = hole
    return lab, areas, holes


def _drawn_thin_box(hole: _Hole) -> bool:
    """Whether a hole is a thin box (a post or a plank) drawn along nearly all of each side."""
    iw, ih = hole.interior[2] - hole.interior[0] + 1, hole.interior[3] - hole.interior[1] + 1
    return max(iw, ih) >= THIN_ASPECT * min(iw, ih) and hole.drawn >= MIN_SPLIT_DRAWN


def _context(glyphs, hole: _Hole) -> float:
    """The longer side (px) of the ink component the hole's outline belongs to (the one just left of it)."""
    _, lab, stats, _ = glyphs
    x0, y0, x1, y1 = hole.interior.astype(int)
    y = (y0 + y1) // 2
    row = lab[y, max(0, x0 - 3):x0]
    ids = row[row > 0]
    if not len(ids):
        return 0.0
    return float(max(stats[ids[-1], cv2.CC_STAT_WIDTH], stats[ids[-1], cv2.CC_STAT_HEIGHT]))


def _rectangular(hole: _Hole, iw: float, ih: float, sw: float) -> bool:
    """Whether a hole is box-shaped: IoU with its robust box, or for a thin, long hole (a board drawn only a
    few stroke widths tall) a mean edge deviation of at most half a stroke width."""
    if hole.rect_iou >= MIN_RECT_IOU:
        return True
    if max(iw, ih) < THIN_ASPECT * min(iw, ih) or hole.rect_iou < MIN_THIN_RECT_IOU:
        return False
    box_area = iw * ih
    inter = hole.rect_iou * (hole.area + box_area) / (1 + hole.rect_iou)
    dev = (hole.area + box_area - 2 * inter) / (2 * (iw + ih))
    return dev <= max(THIN_MAX_DEV_PX, THIN_MAX_DEV_STROKES * sw)


def side_coverage(mask: np.ndarray, interior: np.ndarray, k: int, sw: float) -> np.ndarray:
    """For the left, right, top and bottom side of an interior box: the fraction of the side along which
    drawn ink (before gap closing) lies just outside the box. Gap closing moves a hole's edge inward by up
    to k/2, hence the band."""
    H, W = mask.shape
    x0, y0, x1, y1 = (int(round(v)) for v in interior)
    out, inn = int(math.ceil(sw + 2)), int(math.ceil(k / 2 + 1))
    cov = np.zeros(4)
    # (band of rows/cols, span along the side, axis to reduce over)
    bands = [
        (mask[y0 : y1 + 1, max(0, x0 - out) : min(W, x0 + inn)], 1),
        (mask[y0 : y1 + 1, max(0, x1 - inn + 1) : min(W, x1 + out + 1)], 1),
        (mask[max(0, y0 - out) : min(H, y0 + inn), x0 : x1 + 1], 0),
        (mask[max(0, y1 - inn + 1) : min(H, y1 + out + 1), x0 : x1 + 1], 0),
    ]
    for i, (band, axis) in enumerate(bands):
        cov[i] = band.any(axis=axis).mean() if band.size else 0.0
    return cov


def find_block_holes(mask: np.ndarray, sw: float, image_size: float) -> list[_Hole]:
    """Block interiors over several gap-closing sizes.

    The finest level's geometry wins. A coarser level (a) follows each chosen hole into the component it
    shrinks to, (b) splits a chosen hole when it falls apart into >= 2 valid holes (two blocks joined through
    a gap in their shared edge), and (c) adds valid holes that lie outside every chosen hole's descendants
    (outlines that only close once a gap is bridged, or blocks cut out of a region that was closed but not
    box-shaped).
    """
    min_long = max(MIN_LONG_PX, MIN_LONG_STROKES * sw)
    ks = sorted({max(0, int(round(f * image_size))) | (1 if f > 0 else 0) for f in CLOSE_LEVELS})
    # the last level runs the strokes on as well: it closes the open corners no square closes (_extended_strokes)
    steps = [(k, False) for k in ks] + [(ks[-1], True)]
    chosen: list[tuple[_Hole, int | None]] = []  # (representative hole, its component at the current level)
    owned: set[int] = set()  # components at the current level that descend from a chosen hole
    prev_lab = None
    for level, (k, extend) in enumerate(steps):
        lab, areas, holes = _candidate_holes(mask, k, level, min_long, sw, extend)
        if prev_lab is None:
            chosen = [(h, h.label) for h in holes.values()]
            owned = set(holes)
            prev_lab, prev_areas = lab, areas
            continue
        # Each component's parent: the previous level's component containing it (closing only adds ink).
        # All pixels of a component share one parent, so the mean parent label over it is that label.
        flat = lab.ravel()
        count = np.bincount(flat, minlength=len(areas))
        parent_of = np.rint(np.bincount(flat, weights=prev_lab.ravel(), minlength=len(areas))
                            / np.maximum(count, 1)).astype(int)
        parent = dict(enumerate(parent_of.tolist()))
        kids_of: dict[int, list[int]] = {}
        for l in np.flatnonzero(areas > 0).tolist():
            kids_of.setdefault(parent[l], []).append(l)
        nxt: list[tuple[_Hole, int | None]] = []
        for rep, cur in chosen:
            kids = kids_of.get(cur, []) if cur is not None else []
            valid = [holes[l] for l in kids if l in holes]
            if (len(valid) >= 2 and sum(h.area for h in valid) >= MIN_SPLIT_AREA_REL * rep.area
                    and min(h.drawn for h in valid) >= MIN_SPLIT_DRAWN):
                nxt.extend((h, h.label) for h in valid)  # several blocks joined through a gap
            else:
                nxt.append((rep, max(kids, key=lambda l: areas[l]) if kids else None))
        new_owned = {l for p in owned for l in kids_of.get(p, [])}
        for l, h in holes.items():
            p = parent[l]
            if p in owned:
                continue
            # Inside a region that was already closed (but no block) only a real split counts: closing
            # squares off any hole, and must not turn a circle or a letter into a box. A thin box drawn nearly
            # all along its sides is a post's outline, though: the region was the post joined, through a break
            # in its outline, to a thin gap beside it (an edge traced twice, a neighbour drawn a little apart).
            if (prev_areas[p] > 0 and areas[l] > SQUARED_OFF_REL * prev_areas[p]
                    and sum(c in holes for c in kids_of[p]) < 2 and not _drawn_thin_box(h)):
                continue
            nxt.append((h, l))  # an outline that closed only at this gap size
            new_owned.add(l)
        chosen, owned, prev_lab, prev_areas = nxt, new_owned, lab, areas
    return [h for h, _ in chosen]


def colour_layers(page: "_Page") -> list[np.ndarray]:
    """Ink masks of each outline colour of a coloured sketch (peaks of the stroke cores' hue); none for a
    sketch in dark ink."""
    lab = cv2.cvtColor(np.clip(page.norm, 0.0, 1.0).astype(np.float32), cv2.COLOR_BGR2Lab)
    chroma = np.hypot(lab[..., 1], lab[..., 2])
    hue = np.degrees(np.arctan2(lab[..., 2], lab[..., 1]))
    ink = page.mask > 0
    core = ink & (cv2.distanceTransform(page.mask, cv2.DIST_L2, 3) >= max(1.0, page.ink.sw / 3))
    chromatic = core & (chroma >= COLOURED_MIN_CHROMA)
    if chromatic.sum() < LAYER_MIN_PIXELS or chromatic.sum() < 0.5 * core.sum():
        return []
    hist, _ = np.histogram(hue[chromatic], bins=LAYER_HUE_BINS, range=(-180.0, 180.0))
    kernel = np.array([1.0, 2.0, 3.0, 2.0, 1.0]) / 9.0
    smooth = np.convolve(np.concatenate([hist[-2:], hist, hist[:2]]), kernel, mode="valid")  # circular
    width = 360.0 / LAYER_HUE_BINS
    layers = []
    for i in range(LAYER_HUE_BINS):
        if not (smooth[i] >= smooth[i - 1] and smooth[i] > smooth[(i + 1) % LAYER_HUE_BINS]
                and smooth[i] >= LAYER_MIN_SHARE * hist.sum()):
            continue
        centre = -180.0 + (i + 0.5) * width
        near = np.abs((hue - centre + 180.0) % 360.0 - 180.0) <= LAYER_HUE_TOL
        m = (ink & near & (chroma >= LAYER_MIN_CHROMA_REL * COLOURED_MIN_CHROMA)).astype(np.uint8)
        # closed over a stroke width: a marker stroke's core varies in hue, which must not open holes in it
        layers.append(cv2.morphologyEx(m, cv2.MORPH_CLOSE, _square(int(round(page.ink.sw)) | 1)))
    return layers


def _with_layer_holes(page: "_Page", holes: list[_Hole]) -> list[_Hole]:
    """``holes`` with each block that one colour layer shows closed by its own outline: where the whole
    drawing cut that block into pieces (another block's edge across it), the layer's hole replaces the
    pieces. A hole of the whole drawing that some layer also shows (nearly) as it is was closed by one
    outline, so it is a block and stays; a layer's hole that holds such blocks is the space inside a frame
    of blocks, not a block."""
    layers = colour_layers(page)
    if len(layers) < 2:  # one colour: the whole drawing is that layer
        return holes
    sw = page.ink.sw
    found = [h for m in layers for h in _holes_in_drawing(m, sw)
             if min(h.interior[2] - h.interior[0], h.interior[3] - h.interior[1]) + 1 >= LAYER_MIN_SIDE_STROKES * sw]
    if not found:
        return holes
    base = np.array([h.interior for h in holes]).reshape(-1, 4)
    layer = np.array([h.interior for h in found])
    confirmed = (iou_boxes(base, layer) >= LAYER_SAME_IOU).any(axis=1) if len(base) else np.zeros(0, bool)
    keep = np.ones(len(holes), bool)
    added = []
    for h in sorted(found, key=lambda x: -x.area):
        inside = _inside_share(base, h.interior) >= LAYER_PIECE_INSIDE
        if len(base) and ((iou_boxes(h.interior[None], base[confirmed]) >= LAYER_SAME_IOU).any()
                          or (inside & confirmed).any()):
            continue  # already a block as drawn, or a frame around blocks
        if any(iou_boxes(h.interior[None], a.interior[None])[0, 0] >= LAYER_SAME_IOU for a in added):
            continue  # the same outline found in two layers
        areas = np.array([x.area for x in holes])
        keep &= ~(inside & ~confirmed & (areas < LAYER_PIECE_AREA * h.area))
        added.append(h)
    return [h for h, k in zip(holes, keep) if k] + added


def _thin_lines(thin: np.ndarray, dist: np.ndarray, sw: float) -> np.ndarray:
    """(K, 8) the elongated components of a thin-stroke mask: centre x, y, direction (degrees mod 180), bbox
    x0, y0, x1, y1 and width (as _box_strokes measures an outline: its 90th percentile half-width)."""
    n, lab, stats, cents = cv2.connectedComponentsWithStats(thin, connectivity=8)
    lines = []
    for i in range(1, n):
        x, y, w, h, _ = stats[i]
        ys, xs = np.nonzero(lab[y : y + h, x : x + w] == i)
        if len(xs) < 3 or max(w, h) < HATCH_LINE_STROKES * sw:
            continue
        evals, evecs = np.linalg.eigh(np.cov(np.vstack([xs, ys]).astype(float)))
        if 2.0 * math.sqrt(3.0 * max(evals[1], 0.0)) < HATCH_LINE_STROKES * sw:  # a bar of length L: variance L^2 / 12
            continue
        angle = math.degrees(math.atan2(evecs[1, 1], evecs[0, 1])) % 180.0
        width = 2.0 * float(np.percentile(dist[y + ys, x + xs], LOCAL_STROKE_PERCENTILE)) - 1.0
        lines.append((cents[i][0], cents[i][1], angle, x, y, x + w - 1, y + h - 1, width))
    return np.array(lines).reshape(-1, 8)


def _hatched(lines: np.ndarray, interior: np.ndarray, outline: float, sw: float) -> bool:
    """Whether at least HATCH_MIN_LINES parallel thin lines at distinct offsets lie inside an interior (any
    line counts as thin for an infinite ``outline``)."""
    x0, y0, x1, y1 = interior
    m = sw  # a hatch line reaches the outline's inner edge, at most a stroke width past the interior
    sel = lines[(lines[:, 3] >= x0 - m) & (lines[:, 5] <= x1 + m) & (lines[:, 4] >= y0 - m) & (lines[:, 6] <= y1 + m)
                & (lines[:, 7] <= HATCH_REL * outline)]
    if len(sel) < HATCH_MIN_LINES:
        return False
    ref = float(np.median(sel[:, 2]))
    par = sel[np.abs((sel[:, 2] - ref + 90.0) % 180.0 - 90.0) <= HATCH_ANGLE_TOL]
    t = math.radians(ref)
    offsets = np.sort(-math.sin(t) * par[:, 0] + math.cos(t) * par[:, 1])
    return len(offsets) > 0 and 1 + int((np.diff(offsets) >= HATCH_OFFSET_STROKES * sw).sum()) >= HATCH_MIN_LINES


def _with_hatched_holes(page: "_Page", holes: list[_Hole]) -> list[_Hole]:
    """``holes`` with each hatched block closed by its outline alone: hatching drawn with a thinner stroke
    than the outline cuts the interior into strips (level hatching, each a rectangle) or triangles. With the
    thinner strokes opened away, the outline closes one hole; it replaces the pieces inside it when at least
    two parallel lines at distinct offsets, each thinner than that outline, lie inside it (a weak edge
    between two blocks that the opening breaks leaves collinear fragments, not parallel lines). Then, however
    wide the hatching is drawn, each family of cells it leaves (_hatch_families) closes its block the same way."""
    sw = page.ink.sw
    dist = cv2.distanceTransform(page.mask, cv2.DIST_L2, 3)
    added: list[_Hole] = []
    for f in HATCH_OPEN_STROKES if sw >= HATCH_MIN_SW else ():
        d = int(round(f * sw))
        thick = cv2.morphologyEx(page.mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (d, d)))
        # the opening also shaves a pixel off the strokes' ragged rims: those are no lines
        rimless = page.mask & (1 - cv2.dilate(thick, np.ones((3, 3), np.uint8)))
        lines = _thin_lines(_drop_specks(rimless, sw), dist, sw)
        lines = lines[lines[:, 7] >= HATCH_MIN_WIDTH_REL * d]
        if len(lines) < HATCH_MIN_LINES:
            continue
        for h in sorted(_holes_in_drawing(thick, sw), key=lambda x: -x.area):
            base = np.array([x.interior for x in holes]).reshape(-1, 4)
            if h.small or (len(base) and (iou_boxes(h.interior[None], base) >= LAYER_SAME_IOU).any()):
                continue  # closed as drawn: nothing cut it
            if any(_inside_share(a.interior[None], h.interior)[0] >= LAYER_PIECE_INSIDE for a in added):
                continue
            if not _hatched(lines, h.interior, _box_strokes(page.mask, dist, h.interior, sw)[2], sw):
                continue
            holes = _in_place_of_its_pieces(holes, h)
            added.append(h)
    for h in _slanted_hatching(page, dist):
        base = np.array([x.interior for x in holes]).reshape(-1, 4)
        if h.small or (len(base) and (iou_boxes(h.interior[None], base) >= LAYER_SAME_IOU).any()):
            continue  # closed as drawn, or with thinner hatching opened away
        if any(_inside_share(a.interior[None], h.interior)[0] >= LAYER_PIECE_INSIDE for a in added):
            continue
        holes = _in_place_of_its_pieces(holes, h)
        added.append(h)
    for h in sorted(_hatch_families(page), key=lambda x: -x.area):
        base = np.array([x.interior for x in holes]).reshape(-1, 4)
        if len(base) and (iou_boxes(h.interior[None], base) >= LAYER_SAME_IOU).any():
            continue  # the outline closed it already (as drawn, or with thinner hatching opened away)
        if any(_inside_share(h.interior[None], a.interior)[0] >= LAYER_PIECE_INSIDE for a in holes if a.area > h.area):
            continue  # cells of a block some gap closing already closed whole
        if any(_inside_share(a.interior[None], h.interior)[0] >= LAYER_PIECE_INSIDE
               or _inside_share(h.interior[None], a.interior)[0] >= HATCH_CELL_OVERLAP for a in added):
            continue  # a piece of a family found whole (a gap closing joined it to a neighbour's cells)
        holes = _in_place_of_its_pieces(holes, h)
        added.append(h)
    return holes


def _in_place_of_its_pieces(holes: list[_Hole], h: _Hole) -> list[_Hole]:
    """``holes`` with the hatched block ``h`` in place of the pieces its hatching cut it into (holes mostly
    inside it and not larger than it)."""
    base = np.array([x.interior for x in holes]).reshape(-1, 4)
    areas = np.array([x.area for x in holes])
    pieces = (_inside_share(base, h.interior) >= LAYER_PIECE_INSIDE) & (areas < LAYER_PIECE_AREA * h.area)
    h.hatched = True
    return [x for x, p in zip(holes, pieces) if not p] + [h]


def _level_and_upright(mask: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ink of level strokes, and of upright ones, at least k pixels long."""
    return (cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((1, k), np.uint8)),
            cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((k, 1), np.uint8)))


def _axis_strokes(mask: np.ndarray, k: int) -> np.ndarray:
    """The ink of level and upright strokes at least k pixels long."""
    level, upright = _level_and_upright(mask, k)
    return level | upright


def _slanted_hatching(page: "_Page", dist: np.ndarray) -> list[_Hole]:
    """Holes closed by an outline once the slanted hatching in its own pen is taken away (see
    HATCH_SLANT_STROKES), with that hatching inside them, largest first."""
    sw = max(page.ink.sw, stroke_width(page.mask))
    short = int(math.ceil(HATCH_SLANT_STROKES * sw)) | 1
    off = page.mask & (1 - cv2.dilate(_axis_strokes(page.mask, short), np.ones((3, 3), np.uint8)))
    lines = _thin_lines(_drop_specks(off, sw), dist, sw)
    lines = lines[np.minimum(lines[:, 2] % 90.0, 90.0 - lines[:, 2] % 90.0) >= HATCH_SLANT_MIN_DEG]
    if len(lines) < HATCH_MIN_LINES:
        return []
    angle = float(np.median(lines[:, 2]))
    hatching = np.zeros_like(page.mask)
    for spread in HATCH_SLANT_SPREAD_DEG:
        hatching |= cv2.morphologyEx(page.mask, cv2.MORPH_OPEN, _line_kernel(short, angle + spread))
    outline = ((page.mask & (1 - cv2.dilate(hatching, np.ones((3, 3), np.uint8))))
               | _axis_strokes(page.mask, int(math.ceil(HATCH_AXIS_STROKES * sw)) | 1))
    return [h for h in sorted(_holes_in_drawing(outline, page.ink.sw), key=lambda x: -x.area)
            if _hatched(lines, h.interior, math.inf, page.ink.sw)]


def _cell_shapes(lab: np.ndarray, stats: np.ndarray, labels: np.ndarray) -> dict[int, tuple]:
    """Per background component: (centre, direction in degrees mod 180, length, width) of its pixels, as a
    rectangle of the same second moments (a bar of length L has variance L^2 / 12 along it)."""
    shapes = {}
    for l in labels.tolist():
        x, y, w, h, _ = stats[l]
        ys, xs = np.nonzero(lab[y : y + h, x : x + w] == l)
        if len(xs) < 3:
            continue
        evals, evecs = np.linalg.eigh(np.cov(np.vstack([xs + x, ys + y]).astype(float)))
        angle = math.degrees(math.atan2(evecs[1, 1], evecs[0, 1])) % 180.0
        shapes[l] = (np.array([xs.mean() + x, ys.mean() + y]), angle,
                     math.sqrt(12.0 * max(evals[1], 0.0)), math.sqrt(12.0 * max(evals[0], 0.0)) + 1.0)
    return shapes


def _hatch_families(page: "_Page") -> list[_Hole]:
    """Hatched blocks found by the cells their hatching leaves (see HATCH_CELL_*): each family of at least
    HATCH_CELL_MIN long, parallel cells, each beside the next across a single line, whose union with the lines
    between them (and the small end cells beside them) is box-shaped. A family of level or upright cells is
    what thin planks drawn flush also look like; it counts only with many, thin, evenly spaced cells."""
    sw = page.ink.sw
    image_size = math.sqrt(page.mask.size)
    ys, xs = np.nonzero(page.mask)
    if ys.size == 0:
        return []
    pad = int(max(CLOSE_LEVELS[:HATCH_CELL_LEVELS]) * image_size) + 4  # the drawing alone, for speed
    X0, Y0 = max(0, xs.min() - pad), max(0, ys.min() - pad)
    crop = (slice(Y0, ys.max() + pad + 1), slice(X0, xs.max() + pad + 1))
    drawing = np.ascontiguousarray(page.mask[crop])
    shift = np.array([X0, Y0, X0, Y0], float)
    far = cv2.distanceTransform(1 - page.mask, cv2.DIST_L2, 3) >= 0.5 * sw + 1.5  # off the strokes' soft edges
    tint = page.score[crop] - _paper_level(page.score, far, np.zeros((0, 4))), far[crop]
    found: list[_Hole] = []
    for level, f in enumerate(CLOSE_LEVELS[:HATCH_CELL_LEVELS]):
        k = max(0, int(round(f * image_size))) | (1 if f > 0 else 0)
        # A square closes the outline's gaps but fills cells thinner than itself; a line along the hatching
        # closes the gaps where the lines meet the outline and leaves the cells open across.
        kernels = [_square(k)] + [_line_kernel(k, a) for a in HATCH_CELL_CLOSE_DEG] if k >= 2 else [None]
        for kernel in kernels:
            mask = drawing if kernel is None else cv2.morphologyEx(drawing, cv2.MORPH_CLOSE, kernel)
            for h in _hatch_families_in(mask, sw, level, HATCH_CELL_MAX_AREA_REL * page.mask.size, tint):
                h.interior = h.interior + shift
                h.bbox = (h.bbox[0] + X0, h.bbox[1] + Y0, h.bbox[2], h.bbox[3])
                # a finer level's family wins over a coarser one much like it (closing adds to its edges)
                if not any(iou_boxes(h.interior[None], g.interior[None])[0, 0] >= HATCH_CELL_SAME_IOU for g in found):
                    found.append(h)
    return found


def _line_kernel(k: int, angle_deg: float) -> np.ndarray:
    """A k x k structuring element holding a one-pixel line through its centre at angle_deg."""
    kernel = np.zeros((k, k), np.uint8)
    c, t = (k - 1) / 2.0, math.radians(angle_deg)
    d = np.array([math.cos(t), math.sin(t)]) * c
    p0, p1 = np.rint([c - d[0], c - d[1]]).astype(int), np.rint([c + d[0], c + d[1]]).astype(int)
    cv2.line(kernel, tuple(int(v) for v in p0), tuple(int(v) for v in p1), 1, 1)
    return kernel


def _hatch_families_in(mask: np.ndarray, sw: float, level: int, max_area: float,
                       tint: tuple[np.ndarray, np.ndarray]) -> list[_Hole]:
    """_hatch_families on one (gap-closed) ink mask; cells up to max_area pixels; ``tint``: the ink score over
    the paper's, and where it can be measured (away from the strokes)."""
    lab, stats = _holes(mask)
    areas = stats[:, cv2.CC_STAT_AREA]
    cand = np.flatnonzero((areas >= max(4.0, sw * sw)) & (areas <= max_area))
    shapes = _cell_shapes(lab, stats, cand)
    long_ = {l for l, (_, _, L, W) in shapes.items() if L >= HATCH_CELL_ELONGATION * W}
    if len(shapes) < HATCH_CELL_MIN:
        return []
    r = int(math.ceil(HATCH_CELL_SEP_STROKES * sw + 1.0))
    disc = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * r + 1, 2 * r + 1))
    H, W_ = mask.shape
    near: dict[int, set[int]] = {}
    for l in shapes:
        x, y, w, h, _ = stats[l]
        X0, Y0, X1, Y1 = max(0, x - r), max(0, y - r), min(W_, x + w + r), min(H, y + h + r)
        grown = cv2.dilate((lab[Y0:Y1, X0:X1] == l).astype(np.uint8), disc) > 0
        near[l] = {int(v) for v in np.unique(lab[Y0:Y1, X0:X1][grown]) if v != l and v in shapes}
    families = [(cells, _mean_direction([shapes[c][1] for c in cells]))
                for cells in _groups(long_, near, lambda a, b: _parallel_alike(shapes[a], shapes[b]))]
    # Across a narrow block hatched level (upright) the cells are short: a stack of alike cells, one on the next
    boxy = {l for l in shapes if areas[l] >= HATCH_CELL_BOXY * stats[l][2] * stats[l][3]}  # not a triangle
    for upright in (False, True):
        stacked = _groups(boxy, near, lambda a, b: _stacked_alike(stats[a], stats[b], upright))
        families += [(cells, 90.0 if upright else 0.0) for cells in stacked if len(cells) >= HATCH_CELL_STACK_MIN]
    found = []
    for cells, angle in families:
        axis = min(angle % 90.0, 90.0 - angle % 90.0) <= HATCH_CELL_AXIS_DEG
        if len(cells) < (HATCH_CELL_AXIS_MIN if axis else HATCH_CELL_MIN):
            continue
        if not axis and np.median([shapes[c][2] / shapes[c][3] for c in cells]) < HATCH_CELL_ELONGATION:
            continue
        biggest, width = max(areas[c] for c in cells), float(np.median([shapes[c][3] for c in cells]))
        # the end cells (triangles, or what is left by the outline) beside them: no bigger or wider
        members = set(cells) | {e for c in cells for e in near[c]
                                if areas[e] <= biggest and shapes[e][3] <= HATCH_CELL_WIDTH_RATIO * width}
        x0 = max(0, min(stats[m][0] for m in members) - r)
        y0 = max(0, min(stats[m][1] for m in members) - r)
        x1 = min(W_, max(stats[m][0] + stats[m][2] for m in members) + r)
        y1 = min(H, max(stats[m][1] + stats[m][3] for m in members) + r)
        cells_roi = np.isin(lab[y0:y1, x0:x1], list(members)).astype(np.uint8)
        measured = (cells_roi > 0) & tint[1][y0:y1, x0:x1]
        if measured.sum() >= MIN_FILL_PIXELS and np.median(tint[0][y0:y1, x0:x1][measured]) >= FILLED_MIN_FILL:
            continue  # tinted cells: filled blocks drawn side by side (hatching leaves the paper bare)
        # the lines between the cells filled in: level or upright ones by a closing straight across them (a disc
        # would cut the corners of a narrow block), slanted ones (crossing its corners anyway) by a disc
        across = _line_kernel(2 * r + 1, angle + 90.0) if axis else disc
        union = cv2.morphologyEx(cells_roi, cv2.MORPH_CLOSE, across) | cells_roi
        n, ulab, ustats, _ = cv2.connectedComponentsWithStats(union, connectivity=4)
        if n < 2:
            continue
        big = 1 + int(np.argmax(ustats[1:, cv2.CC_STAT_AREA]))
        hole = _measure(ulab, ustats, big, level)
        if hole.rect_iou < (HATCH_CELL_RECT_IOU if axis else MIN_RECT_IOU):
            continue
        # hatching fills its block: every cell lies in the box (blocks side by side stick out at their ends)
        inner = hole.interior + np.array([x0 - r, y0 - r, x0 + r, y0 + r], float)
        cell_boxes = np.array([[stats[c][0], stats[c][1], stats[c][0] + stats[c][2] - 1, stats[c][1] + stats[c][3] - 1]
                               for c in cells], float)
        if (_inside_share(cell_boxes, inner) < (HATCH_CELL_INSIDE if axis else LAYER_PIECE_INSIDE)).any():
            continue
        if axis and not _even_lines(
                cells_roi, hole.interior, upright=abs(angle - 90.0) <= HATCH_CELL_AXIS_DEG, sw=sw):
            continue
        hole.interior = hole.interior + np.array([x0, y0, x0, y0], float)
        hole.bbox = (hole.bbox[0] + x0, hole.bbox[1] + y0, hole.bbox[2], hole.bbox[3])
        hole.hatched = True
        if not any(iou_boxes(hole.interior[None], g.interior[None])[0, 0] >= LAYER_SAME_IOU for g in found):
            found.append(hole)
    return found


def _groups(nodes: set[int], near: dict[int, set[int]], joined) -> list[list[int]]:
    """Connected groups of ``nodes`` under ``joined(a, b)`` between neighbours (each in ``nodes``' order)."""
    graph = nx.Graph()
    graph.add_nodes_from(nodes)
    graph.add_edges_from((a, b) for a in nodes for b in near[a] & nodes if b > a and joined(a, b))
    rank = {l: i for i, l in enumerate(nodes)}
    return [sorted(group, key=rank.__getitem__) for group in nx.connected_components(graph)]


def _mean_direction(angles: list[float]) -> float:
    """Mean of directions modulo 180 degrees (the mean of the doubled angles, halved)."""
    doubled = np.radians(2.0 * np.asarray(angles))
    return math.degrees(math.atan2(np.sin(doubled).sum(), np.cos(doubled).sum())) / 2.0 % 180.0


def _parallel_alike(a: tuple, b: tuple) -> bool:
    """Two cell shapes (centre, direction, length, width) parallel and alike wide."""
    return (abs((a[1] - b[1] + 90.0) % 180.0 - 90.0) <= HATCH_ANGLE_TOL
            and max(a[3], b[3]) <= HATCH_CELL_WIDTH_RATIO * min(a[3], b[3]))


def _stacked_alike(a: np.ndarray, b: np.ndarray, upright: bool) -> bool:
    """Two cells' (x, y, w, h) boxes one on the other (``upright``: one beside the other), overlapping along
    the lines by half the shorter, alike long and, as a sloppy hand spaces its lines, not too unlike wide."""
    (pa, la), (pb, lb) = ((0, 2), (1, 3)) if not upright else ((1, 3), (0, 2))  # along the lines, across them
    overlap = min(a[pa] + a[la], b[pa] + b[la]) - max(a[pa], b[pa])
    return (overlap >= 0.5 * min(a[la], b[la])
            and max(a[la], b[la]) <= HATCH_CELL_WIDTH_RATIO * min(a[la], b[la])
            and max(a[lb], b[lb]) <= HATCH_CELL_SPACING_RATIO * min(a[lb], b[lb]))


def _even_lines(cells: np.ndarray, interior: np.ndarray, upright: bool, sw: float) -> bool:
    """Whether level (or upright) lines cut a box into many thin, evenly spaced cells: the rows (columns)
    mostly ink, not cell, are the lines; at least HATCH_CELL_AXIS_MIN - 1 of them, spaced evenly, the cells
    between them at most HATCH_CELL_AXIS_STROKES stroke widths wide."""
    x0, y0, x1, y1 = interior.astype(int)
    box = cells[y0 : y1 + 1, x0 : x1 + 1]
    share = box.mean(axis=0 if upright else 1)
    ink = np.concatenate([[False], share < 0.5, [False]])
    starts, ends = np.flatnonzero(ink[1:] & ~ink[:-1]), np.flatnonzero(~ink[1:] & ink[:-1])
    if len(starts) < HATCH_CELL_AXIS_MIN - 1:
        return False
    pitch = np.diff((starts + ends) / 2.0)
    if len(pitch) and np.median(pitch) - np.median(ends - starts) > HATCH_CELL_AXIS_STROKES * sw:
        return False
    even = np.abs(pitch - np.median(pitch)) <= HATCH_CELL_PITCH_TOL * np.median(pitch)
    return bool(even.mean() >= HATCH_CELL_EVEN_SHARE)


def iou_boxes(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) IoU of inclusive pixel boxes [x0, y0, x1, y1] (pixel centres at both ends)."""
    one = np.array([0.0, 0.0, 1.0, 1.0])
    return iou_matrix(np.asarray(a, float) + one, np.asarray(b, float) + one)


def _inside_share(boxes: np.ndarray, outer: np.ndarray) -> np.ndarray:
    """(N,) the share of each inclusive pixel box's area inside ``outer``."""
    ix = np.clip(np.minimum(boxes[:, 2], outer[2]) - np.maximum(boxes[:, 0], outer[0]) + 1, 0, None)
    iy = np.clip(np.minimum(boxes[:, 3], outer[3]) - np.maximum(boxes[:, 1], outer[1]) + 1, 0, None)
    area = (boxes[:, 2] - boxes[:, 0] + 1) * (boxes[:, 3] - boxes[:, 1] + 1)
    return ix * iy / np.maximum(area, 1e-9)


def _holes_in_drawing(mask: np.ndarray, sw: float) -> list[_Hole]:
    """find_block_holes on the drawing's bounding box (plus room for the largest gap closing), for speed;
    closing sizes stay relative to the whole image."""
    image_size = math.sqrt(mask.shape[0] * mask.shape[1])
    ys, xs = np.nonzero(mask)
    if ys.size == 0:
        return []
    pad = int(max(CLOSE_LEVELS) * image_size) + 4
    x0, y0 = max(0, xs.min() - pad), max(0, ys.min() - pad)
    x1, y1 = min(mask.shape[1], xs.max() + pad + 1), min(mask.shape[0], ys.max() + pad + 1)
    holes = find_block_holes(np.ascontiguousarray(mask[y0:y1, x0:x1]), sw, image_size)
    for h in holes:
        h.interior = h.interior + np.array([x0, y0, x0, y0], float)
        h.bbox = (h.bbox[0] + x0, h.bbox[1] + y0, h.bbox[2], h.bbox[3])
    return holes


# ----------------------------------------------------------------------------------------------- per box


def _box_strokes(mask: np.ndarray, dist: np.ndarray, interior: np.ndarray, sw: float):
    """Pixels of the outline around an interior box: (ring mask in the ROI, ROI offset, local stroke width)."""
    H, W = mask.shape
    pad = int(math.ceil(2 * sw + 3))
    x0, y0, x1, y1 = interior.astype(int)
    X0, Y0, X1, Y1 = max(0, x0 - pad), max(0, y0 - pad), min(W, x1 + pad + 1), min(H, y1 + pad + 1)
    inside = np.zeros((Y1 - Y0, X1 - X0), bool)
    inside[y0 - Y0 : y1 - Y0 + 1, x0 - X0 : x1 - X0 + 1] = True
    ring = ~inside & (mask[Y0:Y1, X0:X1] > 0)
    d = dist[Y0:Y1, X0:X1][ring]
    local_sw = 2.0 * float(np.percentile(d, LOCAL_STROKE_PERCENTILE)) - 1.0 if d.size >= MIN_OUTLINE_PIXELS else sw
    return ring, (X0, Y0), max(1.0, local_sw)


def _outline_colour(norm: np.ndarray, score: np.ndarray, ring: np.ndarray, off: tuple[int, int],
                    interior: np.ndarray, sides_shared: list[bool]) -> np.ndarray:
    """The outline's colour in Lab: per side, the median of its strongest pixels beside it (the pigment, not
    the anti-aliased rim); then the medoid of the sides not shared with another block or the ground line (or
    of all sides if every side is shared), so one side drawn over by a neighbour cannot decide it."""
    X0, Y0 = off
    h, w = ring.shape
    yy, xx = np.mgrid[Y0 : Y0 + h, X0 : X0 + w]
    x0, y0, x1, y1 = interior
    side = np.argmax(np.stack([x0 - xx, xx - x1, y0 - yy, yy - y1]), axis=0)  # nearest interior edge
    # Only beside the side itself, not past its corners, where a neighbour's stroke (the block it stands on)
    # lies as close to a small block's side as its own.
    along = np.stack([(yy >= y0) & (yy <= y1)] * 2 + [(xx >= x0) & (xx <= x1)] * 2)
    side = np.where(np.take_along_axis(along, side[None], axis=0)[0], side, -1)
    sc_roi = score[Y0 : Y0 + h, X0 : X0 + w]
    px_roi = norm[Y0 : Y0 + h, X0 : X0 + w]
    colours, own = [], []
    for k in range(4):
        sel = ring & (side == k)
        if sel.sum() < MIN_COLOUR_PIXELS:
            continue
        sc = sc_roi[sel]
        core = px_roi[sel][sc >= np.percentile(sc, COLOUR_CORE_PERCENTILE)]
        lab = cv2.cvtColor(core.reshape(-1, 1, 3).astype(np.float32), cv2.COLOR_BGR2Lab).reshape(-1, 3)
        colours.append(np.median(lab, axis=0))
        own.append(not sides_shared[k])
    if not colours:
        return np.array([50.0, 0.0, 0.0])
    cand = np.array([c for c, o in zip(colours, own) if o] or colours)
    dist = np.linalg.norm(cand[:, None, :] - cand[None, :, :], axis=2).sum(axis=1)
    chroma = np.hypot(cand[:, 1], cand[:, 2])
    return cand[np.lexsort((-chroma, np.round(dist, 1)))[0]]


def _shared_sides(boxes: np.ndarray, tol: np.ndarray) -> list[list[bool]]:
    """For each box: whether its left, right, top, bottom side lies on another box's opposite side."""
    out = []
    for i, b in enumerate(boxes):
        flags = [False] * 4
        for j, c in enumerate(boxes):
            if i == j:
                continue
            t = max(tol[i], tol[j])
            yov = min(b[3], c[3]) - max(b[1], c[1]) > SHARED_OVERLAP_REL * min(b[3] - b[1], c[3] - c[1])
            xov = min(b[2], c[2]) - max(b[0], c[0]) > SHARED_OVERLAP_REL * min(b[2] - b[0], c[2] - c[0])
            flags[0] |= yov and abs(b[0] - c[2]) <= t
            flags[1] |= yov and abs(b[2] - c[0]) <= t
            flags[2] |= xov and abs(b[1] - c[3]) <= t
            flags[3] |= xov and abs(b[3] - c[1]) <= t
        out.append(flags)
    return out


def lab_to_hex(lab: np.ndarray) -> str:
    bgr = cv2.cvtColor(np.asarray(lab, np.float32).reshape(1, 1, 3), cv2.COLOR_Lab2BGR).reshape(3)
    r, g, b = (int(round(float(np.clip(v, 0, 1)) * 255)) for v in bgr[::-1])
    return f"#{r:02x}{g:02x}{b:02x}"


# ----------------------------------------------------------------------------------------------- ground line


def find_ground_line(mask: np.ndarray, boxes: np.ndarray, sw: float) -> float | None:
    """y of a drawn ground line: a long, roughly horizontal stroke at the structure's bottom that reaches
    past its sides. Short horizontal runs are joined along a band a few stroke widths tall, so a wobbly or
    slightly sloping line still counts."""
    if len(boxes) == 0:
        return None
    x_lo, x_hi = boxes[:, 0].min(), boxes[:, 2].max()
    width = x_hi - x_lo
    seg = cv2.morphologyEx(mask, cv2.MORPH_OPEN, np.ones((1, max(5, int(GROUND_RUN_REL * width))), np.uint8))
    band = int(GROUND_BAND_STROKES * sw + 3) | 1
    joined = cv2.morphologyEx(seg, cv2.MORPH_CLOSE, np.ones((band, max(5, int(GROUND_JOIN_REL * width))), np.uint8))
    n, _, stats, _ = cv2.connectedComponentsWithStats(joined, connectivity=8)
    bottom = boxes[:, 3].max()
    reach = GROUND_REACH_STROKES * sw + GROUND_REACH_REL * (boxes[:, 3] - boxes[:, 1]).max()
    best = None
    for i in range(1, n):
        x, y, w, h, _ = stats[i]
        if w < GROUND_MIN_SPAN_REL * width or h > GROUND_MAX_BANDS * band + GROUND_SLOPE_REL * width:
            continue
        rows = np.flatnonzero(seg[y : y + h, x : x + w].any(axis=1))
        yc = y + float(np.median(np.nonzero(seg[y : y + h, x : x + w])[0])) if rows.size else y + h / 2
        if abs(yc - bottom) > reach:
            continue
        if max(x_lo - x, x + w - 1 - x_hi) >= GROUND_OVERHANG_STROKES * sw:
            best = yc if best is None else max(best, yc)
    return best


def _interior_fill(score: np.ndarray, far: np.ndarray, interior: np.ndarray) -> float:
    """Median ink score inside a box, away from the strokes (0 = bare paper); NaN where no pixel of it is
    far enough from them (a thin interior, all anti-aliased rim)."""
    x0, y0, x1, y1 = interior.astype(int)
    sc = score[y0 : y1 + 1, x0 : x1 + 1]
    sel = far[y0 : y1 + 1, x0 : x1 + 1]
    return float(np.median(sc[sel])) if sel.sum() >= MIN_FILL_PIXELS else math.nan


def _medial_fill(score: np.ndarray, off_ink: np.ndarray, interior: np.ndarray) -> float:
    """Median ink score along an interior's medial line (its pixels farthest from the strokes): a rougher
    fill for interiors too thin for :func:`_interior_fill` (a small page, where every interior is thin)."""
    x0, y0, x1, y1 = interior.astype(int)
    d = off_ink[y0 : y1 + 1, x0 : x1 + 1]
    return float(np.median(score[y0 : y1 + 1, x0 : x1 + 1][d >= d.max() - 0.5]))


def _paper_level(score: np.ndarray, far: np.ndarray, interiors: np.ndarray) -> float:
    """The paper's own ink score: the median far from every stroke and outside every interior."""
    out = far.copy()
    for x0, y0, x1, y1 in interiors.astype(int):
        out[y0 : y1 + 1, x0 : x1 + 1] = False
    return float(np.median(score[out])) if out.sum() >= MIN_FILL_PIXELS else 0.0


def _resolve_strips(
    boxes: np.ndarray, fills: np.ndarray, strokes: np.ndarray, filled: bool, tol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin strips along blocks: an edge drawn twice, or the sliver where rough neighbours overlap or
    nearly touch.

    A strip is thin (its interior under 1.5 of its stroke widths, and thinner than 0.6 of the block beside
    it) and lies along a block's side (one block or several side by side covering >= 80 % of it). In a filled
    sketch a filled strip between exactly two blocks whose ends line up with its own is their overlap: each
    neighbour is extended across it (its real edge is the strip's far side) and the strip goes. Any other
    strip is only flagged: whether it is a gap or a thin block (a plank on a crate) depends on the library.
    Returns (boxes, keep, strip).
    """
    boxes = boxes.copy()
    keep = np.ones(len(boxes), bool)
    strip = np.zeros(len(boxes), bool)
    ref_fill = float(np.nanmedian(fills)) if (~np.isnan(fills)).any() else 0.0
    for axis in (0, 1):  # 0: a vertical strip beside blocks on its left/right; 1: a horizontal strip
        lo, hi, plo, phi = (0, 2, 1, 3) if axis == 0 else (1, 3, 0, 2)
        for s in range(len(boxes)):
            S = boxes[s]
            t, plen = S[hi] - S[lo], S[phi] - S[plo]
            if not keep[s] or strip[s] or t - strokes[s] >= STRIP_MAX_STROKES * strokes[s]:
                continue
            before, after = [], []
            for j in np.flatnonzero(keep & ~strip):
                C = boxes[j]
                if j == s or t >= STRIP_MAX_REL * (C[hi] - C[lo]) or min(S[phi], C[phi]) - max(S[plo], C[plo]) <= 0:
                    continue
                if abs(C[hi] - S[lo]) <= tol:
                    before.append(j)
                elif abs(C[lo] - S[hi]) <= tol:
                    after.append(j)
            cover_b = _covered(S[plo], S[phi], boxes[before][:, [plo, phi]]) >= STRIP_COVER_REL * plen
            cover_a = _covered(S[plo], S[phi], boxes[after][:, [plo, phi]]) >= STRIP_COVER_REL * plen
            if not (cover_b or cover_a):
                continue
            strip[s] = True
            if (cover_a and cover_b and len(before) == 1 and len(after) == 1 and filled
                    and fills[s] >= OVERLAP_MIN_FILL_REL * ref_fill):
                A, B = boxes[before[0]], boxes[after[0]]
                if all(min(abs(S[e] - A[e]), abs(S[e] - B[e])) <= tol for e in (plo, phi)):
                    A[hi], B[lo] = S[hi], S[lo]
                    keep[s] = False
    return boxes, keep, strip


def _covered(a: float, b: float, spans: np.ndarray) -> float:
    """Length of [a, b] covered by the union of spans (K, 2)."""
    if len(spans) == 0:
        return 0.0
    sp = np.clip(spans, a, b)
    sp = sp[np.argsort(sp[:, 0])]
    total, end = 0.0, a
    for s0, s1 in sp:
        if s1 > end:
            total += s1 - max(s0, end)
            end = s1
    return total


def _ground_gaps(boxes: np.ndarray, ground_y: float, tol: float) -> np.ndarray:
    """Holes that are the space between blocks standing on a drawn ground line, closed by it.

    On the ground, side by side, pillars and the gaps between them form a chain of touching holes in which
    gaps and blocks alternate (two gaps side by side would be one hole) and the chain's ends are blocks.
    A gap is bounded left and right by holes about as tall and from above by a block covering most of it;
    it is *spanned* when one block above reaches over both of its neighbours (the lintel of a bridge). Of
    the two alternating readings of a chain, the one whose every gap is bounded like one and at least one
    is spanned is taken (if both are, the one with more gaps: blocks and gaps alternating all along). A row of blocks with several blocks
    on top spans nothing, so it stays blocks; a wall of three blocks under one lintel reads the same as a
    two-pillar bridge, and the bridge is taken.
    """
    gap = np.zeros(len(boxes), bool)
    on = np.flatnonzero(np.abs(boxes[:, 3] - ground_y) <= tol)
    on = on[np.argsort(boxes[on, 0])]
    chains: list[list[int]] = []
    for i in on:
        if chains and abs(boxes[i, 0] - boxes[chains[-1][-1], 2]) <= tol:
            chains[-1].append(int(i))
        else:
            chains.append([int(i)])

    def overlap_x(a: np.ndarray, b: np.ndarray) -> float:
        return min(a[2], b[2]) - max(a[0], b[0])

    def bounded_spanned(chain: list[int], pos: int) -> tuple[bool, bool]:
        prev, cur, nxt = (boxes[chain[pos + d]] for d in (-1, 0, 1))
        h, w = cur[3] - cur[1], cur[2] - cur[0]
        tall = (prev[3] - max(prev[1], cur[1]) >= GAP_NEIGHBOUR_REL * h
                and nxt[3] - max(nxt[1], cur[1]) >= GAP_NEIGHBOUR_REL * h)
        above = [b for b in boxes if abs(b[3] - cur[1]) <= tol and overlap_x(b, cur) >= GAP_COVER_REL * w]
        spanned = any(overlap_x(b, prev) > tol and overlap_x(b, nxt) > tol for b in above)
        return tall and bool(above), tall and spanned

    for chain in chains:
        best, best_key = None, (0, 0)
        for parity in (1, 2):
            positions = list(range(parity, len(chain) - 1, 2))
            flags = [bounded_spanned(chain, p) for p in positions]
            key = (len(positions), sum(sp for _, sp in flags))
            if positions and all(b for b, _ in flags) and key[1] > 0 and key > best_key:
                best, best_key = positions, key
        for p in best or []:
            gap[chain[p]] = True
    return gap


# ----------------------------------------------------------------------------------------------- main


@dataclass
class _Page:
    """A decoded, normalised and deskewed working image with its ink."""

    norm: np.ndarray  # BGR float32, paper ~ 1
    score: np.ndarray
    ink: Ink
    mask: np.ndarray  # ink without ruled lines
    f: float  # original pixels per working pixel
    size: tuple[int, int]  # original (width, height)
    angle: float


def _prepare(path: Path, enlarge: float = 1.0) -> _Page:
    """Decode, normalise the light, pick the working scale, deskew, find the ink, drop ruled lines.
    ``enlarge``: work at that many times the usual scale (the second reading of a page where nothing closed)."""
    bgr, f, (W, H) = load_image(path)
    if enlarge != 1.0:
        bgr = cv2.resize(bgr, None, fx=enlarge, fy=enlarge, interpolation=cv2.INTER_CUBIC)
        f = W / bgr.shape[1]
    norm = normalise_light(bgr)
    angle, sw0 = estimate_rotation(norm)
    if enlarge == 1.0 and sw0 > MAX_WORK_STROKE and max(norm.shape[:2]) > MIN_WORK_SIDE:
        # Thick strokes carry no detail a coarser image lacks: work where they are ~WORK_STROKE px wide.
        g = max(WORK_STROKE / sw0, MIN_WORK_SIDE / max(norm.shape[:2]))
        norm = cv2.resize(norm, None, fx=g, fy=g, interpolation=cv2.INTER_AREA)
        f = W / norm.shape[1]
    if angle:  # about the image centre: the exact inverse of a sheet turned about it
        h, w = norm.shape[:2]
        norm = cv2.warpAffine(norm, _rotation(angle, ((w - 1) / 2, (h - 1) / 2)), (w, h),
                              flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    score = ink_score(norm)
    try:
        ink = ink_mask(score)
    except SketchError as exc:
        raise SketchError(f"{path}: {exc}") from None
    mask, removed = remove_ruled_lines(ink, norm)
    if removed:  # grid paper: the stronger major lines (every fifth) are a family of their own among the ink the
        # first pass left (its rules' rows no longer read as lines), told from the drawing by their colour
        mask, _ = remove_ruled_lines(replace(ink, mask=mask, top=ink.top * mask), norm, by_colour=True)
    mask, _ = remove_bent_rules(ink, mask)
    if not mask.any():
        raise SketchError(f"{path}: empty page: no drawing found")
    return _Page(norm, score, ink, mask, f, (W, H), float(angle))


@dataclass
class _Candidates:
    """Per hole: its box out to the stroke centre line, interior, local stroke width and fill."""

    holes: list[_Hole]
    boxes: np.ndarray
    interiors: np.ndarray
    strokes: np.ndarray
    fills: np.ndarray  # over the paper's level; NaN where too thin to measure away from the strokes
    medial: np.ndarray  # the rougher fill along each interior's medial line


def _candidates(page: _Page, holes: list[_Hole]) -> _Candidates:
    sw = page.ink.sw
    dist = cv2.distanceTransform(page.mask, cv2.DIST_L2, 3)
    interiors = np.array([h.interior for h in holes])
    strokes = np.array([min(_box_strokes(page.mask, dist, h.interior, sw)[2], 3 * sw) for h in holes])
    half = 0.5 + strokes / 2  # interior edge (a pixel centre) -> stroke centre line
    boxes = interiors + np.column_stack([-half, -half, half, half])
    off_ink = cv2.distanceTransform(1 - page.mask, cv2.DIST_L2, 3)
    far = off_ink >= 0.5 * sw + 1.5  # off the strokes' soft edges
    # a fill is how much an interior is tinted over the paper around it (a photo's paper is not quite white)
    paper = _paper_level(page.score, far, interiors)
    fills = np.array([_interior_fill(page.score, far, b) for b in interiors]) - paper
    medial = np.array([_medial_fill(page.score, off_ink, b) for b in interiors]) - paper
    hatched = np.array([h.hatched for h in holes], bool)
    fills[hatched] = medial[hatched] = math.nan  # hatching is no fill
    return _Candidates(holes, boxes, interiors, strokes, fills, medial)


def _select(page: _Page, c: _Candidates) -> tuple[np.ndarray, np.ndarray, np.ndarray, float | None, bool]:
    """Which candidates are blocks. Returns (boxes, kept indices, strip flags of those, ground y, filled)."""
    areas = np.array([h.area for h in c.holes])
    keep = areas >= MIN_AREA_REL * areas.max()  # letters and specks beside real blocks
    filled = False
    # Only interiors whose fill could be measured away from the strokes vote; where none could (a small page),
    # the medial-line fill of every interior.
    fills = c.fills if (keep & ~np.isnan(c.fills)).any() else c.medial
    known = keep & ~np.isnan(fills)
    if keep.sum() >= 2 and known.any():  # a filled sketch: most interiors tinted; an untinted hole is a gap
        ref = np.median(fills[known])
        filled = bool(ref >= FILLED_MIN_FILL and (fills[known] >= FILLED_REL * ref).mean() >= FILLED_SHARE)
        if filled:
            keep &= ~(fills < UNFILLED_REL * ref)  # (an unmeasured fill is no gap)
    tol = _tolerance(c.strokes)
    ground = find_ground_line(page.mask, c.boxes[keep], page.ink.sw)
    idx = np.flatnonzero(keep)
    # Strips, then slots; the ground line takes part as a very wide pseudo-block reaching down past the page.
    span = page.mask.shape[1]
    floor = np.array([[-span, ground, 2 * span, ground + span]]) if ground is not None else np.zeros((0, 4))
    ext, fills, strokes = c.boxes[idx], c.fills[idx], c.strokes[idx]
    if ground is not None:
        ext = np.vstack([ext, floor])
        ref = np.nanmedian(fills) if (~np.isnan(fills)).any() else 0.0
        fills, strokes = np.append(fills, ref), np.append(strokes, page.ink.sw)
    ext, strip_keep, is_strip = _resolve_strips(ext, fills, strokes, filled, tol)
    boxes = c.boxes.copy()
    boxes[idx] = ext[: len(idx)]
    strips = np.zeros(len(boxes), bool)
    strips[idx] = is_strip[: len(idx)]
    idx = idx[strip_keep[: len(idx)]]
    if ground is not None and len(idx) >= 3:
        solid = idx[~strips[idx]]
        idx = np.setdiff1d(idx, solid[_ground_gaps(boxes[solid], ground, tol)])
    strips[idx] |= _slots(boxes[idx], ~strips[idx], floor, tol) | _enclosed(boxes[idx], ground, tol)
    return boxes, idx, strips[idx], ground, filled


def _slots(boxes: np.ndarray, solid: np.ndarray, floor: np.ndarray, tol: float) -> np.ndarray:
    """Holes that may be the slot between two neighbours, closed at an end by their edges running on.

    Two blocks drawn a little apart leave a slot between them, walled by their sides; where an edge of
    theirs overshoots its corner across the slot (or two edges nearly meet across it, and a gap closing
    joins them), the slot closes and reads as a block. A slot is walled along both its long sides by other
    blocks' sides (``solid`` boxes: a strip is no block; or the ground line ``floor``), each along at least
    STRIP_COVER_REL of it; it is SLOT_ASPECT times longer than wide (overshoots bridge little); and an end of
    it lies on the same end of a wall (that wall's edge run on); and it is not one of a row of boxes its own
    size (SLOT_ALIKE_REL: hatching's cells, equal bricks). Such a hole reads exactly like a thin block
    drawn flush between two others with an end lined up with theirs, so, like a strip, it is flagged for the
    reader to judge against the library."""
    walls = np.vstack([boxes, floor])
    solid = np.append(solid, np.ones(len(floor), bool))
    slot = np.zeros(len(boxes), bool)
    for i, b in enumerate(boxes):
        for end in range(4):  # left, right, top, bottom
            lo, hi, plo, phi = (1, 3, 0, 2) if end >= 2 else (0, 2, 1, 3)  # walls at plo, phi along lo..hi
            if b[hi] - b[lo] < SLOT_ASPECT * (b[phi] - b[plo]):
                continue
            others = solid & (np.arange(len(walls)) != i)
            beside = [others & (np.abs(walls[:, phi] - b[plo]) <= tol), others & (np.abs(walls[:, plo] - b[phi]) <= tol)]
            if all(_alike(walls[w], b).any() for w in beside):
                continue  # one of a row of alike boxes (SLOT_ALIKE_REL)
            e = (0, 2, 1, 3)[end]  # the end's coordinate
            running_on = (np.abs(walls[beside[0] | beside[1], e] - b[e]) <= tol).any()
            slot[i] |= running_on and all(
                _covered(b[lo], b[hi], walls[w][:, [lo, hi]]) >= STRIP_COVER_REL * (b[hi] - b[lo]) for w in beside)
    return slot


def _alike(boxes: np.ndarray, box: np.ndarray) -> np.ndarray:
    """Which of ``boxes`` (K, 4) are the size of ``box``, within SLOT_ALIKE_REL both ways."""
    size, sizes = box[2:] - box[:2], boxes[:, 2:] - boxes[:, :2]
    return (np.abs(sizes - size) <= SLOT_ALIKE_REL * size).all(axis=1)


def _enclosed(boxes: np.ndarray, ground: float | None, tol: float) -> np.ndarray:
    """Holes whose four sides are all other boxes' sides (or the ground line): the space walled in by
    blocks (between two towers under a roof) reads exactly like a block drawn flush with all its
    neighbours, so, like a strip, it is a block only if it has the size of one (the reader judges)."""
    if len(boxes) < 3:
        return np.zeros(len(boxes), bool)
    shared = np.array(_shared_sides(boxes, np.full(len(boxes), tol)))
    if ground is not None:
        shared[:, 3] |= np.abs(boxes[:, 3] - ground) <= tol
    return shared.all(axis=1)


def _tolerance(strokes: np.ndarray) -> float:
    """How far apart two edges may be and still be one line: a stroke width and a half, plus a little."""
    return EDGE_TOL_STROKES * float(np.median(strokes)) + EDGE_TOL_PX


def _colours(page: _Page, boxes: np.ndarray, interiors: np.ndarray, ground: float | None, tol: float) -> np.ndarray:
    """(N, 3) Lab outline colour per box, from the sides it does not share with a neighbour or the ground."""
    dist = cv2.distanceTransform(page.mask, cv2.DIST_L2, 3)
    shared = _shared_sides(boxes, np.full(len(boxes), tol))
    if ground is not None:  # a bottom on the drawn ground line is drawn over by it
        for b, sh in zip(boxes, shared):
            sh[3] |= abs(b[3] - ground) <= tol
    out = []
    for inter, sh in zip(interiors, shared):
        ring, off, _ = _box_strokes(page.mask, dist, inter, page.ink.sw)
        out.append(_outline_colour(page.norm, page.score, ring, off, inter, sh))
    return np.array(out)


def _blocks(page: _Page) -> tuple[_Candidates, np.ndarray, np.ndarray, np.ndarray, float | None, bool] | None:
    """The page's candidate holes and which are blocks (see _select), or None where no outline closes."""
    holes = _with_hatched_holes(page, _with_layer_holes(page, _holes_in_drawing(page.mask, page.ink.sw)))
    if not holes:
        return None
    cand = _candidates(page, holes)
    boxes, idx, strips, ground, filled = _select(page, cand)
    return None if len(idx) == 0 else (cand, boxes, idx, strips, ground, filled)


def detect_boxes(path: str | Path) -> RasterResult:
    """Read an image and return its block outlines (see the module docstring)."""
    path = Path(path)
    page = _prepare(path)
    found = _blocks(page)
    if found is None:
        # Nothing closed: faint pencil and grid rules a pixel or two wide can merge at the working scale (a
        # small page); read it again at twice the scale (seeds 102 and 103: 2 of the 4 refused small grid pages
        # are then read).
        page = _prepare(path, enlarge=RETRY_ENLARGE)
        found = _blocks(page)
    if found is None:
        raise SketchError(f"{path}: no closed block outline found (draw each block as a closed rectangle)")
    cand, boxes, idx, strips, ground, filled = found
    colours = _colours(page, boxes[idx], cand.interiors[idx], ground, _tolerance(cand.strokes))
    coloured = bool(np.median(np.hypot(colours[:, 1], colours[:, 2])) >= COLOURED_MIN_CHROMA)

    f = page.f  # working pixels (pixel centres at integers) -> original pixels

    def to_orig(v):
        return v * f + (f - 1) / 2
    result = [
        RasterBox(to_orig(boxes[i]), col, lab_to_hex(col), float(cand.strokes[i] * f), float(cand.holes[i].rect_iou),
                  float(cand.fills[i]), cand.holes[i].level, float(cand.holes[i].drawn), bool(st),
                  bool(cand.holes[i].small))
        for i, col, st in zip(idx, colours, strips)
    ]
    return RasterResult(
        boxes=result,
        coloured=coloured,
        image_size=page.size,
        angle_deg=page.angle,
        stroke_px=float(page.ink.sw * f),
        ground_y_px=None if ground is None else float(to_orig(ground)),
        filled=filled,
        work_scale=float(f),
    )
