"""Read a sketch file (raster image or vector box list) into a typed :class:`Sketch`.

Frames of the result:

* ``box_px``: for an image, pixels of the input image (x right, y down), axis-aligned in the *deskewed* frame,
  i.e. the image turned about the centre of the drawing by the page rotation that was measured (0 for a
  straight page), so the boxes lie over the drawing as well as a straight box can. For a vector file: the
  file's own units, y down (a y-up file is flipped about the top of its highest box).
* ``box_m`` = [x0, z0, x1, z1] in metres, z up: table (the lowest box bottom) at z = 0, x = 0 at the centre of
  the structure's horizontal extent.
* boxes are sorted bottom-to-top (by their bottom edge, rows within a quarter of the median box height
  counting as one row) then left-to-right; ids are 0..N-1 in that order.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.errors import SketchError
from stackitup_drake.sketch.block_types import TypeFit, assign_types, colour_distances, size_errors
from stackitup_drake.sketch.model import Sketch, SketchBox
from stackitup_drake.sketch.raster import EDGE_TOL_PX, EDGE_TOL_STROKES, RasterResult, detect_boxes
from stackitup_drake.sketch.vector import VectorSketch, load_vector

_IMAGE_MAGIC = (
    b"\x89PNG", b"\xff\xd8\xff", b"GIF8", b"BM", b"II*\x00", b"MM\x00*", b"RIFF",
)
# A box smaller than this fraction of the smallest type (in both width and height at the fitted scale) and
# matching no type is noise (a gap between blocks closed by stray strokes), not a block.
_TOO_SMALL = 0.45
# A strip between blocks is kept as a block when its size is within this log error (~30 %) of a type's.
_STRIP_FITS = 0.26
# A small hole (a cube drawn with a thick marker) is measured less well, its stroke being a large part of it:
# within this log error (a factor 1.5) of a type's size.
_SMALL_FITS = 0.4
# Pieces of one block fit no type one by one: each is off every type by more than twice _STRIP_FITS.
_PIECE_MISFIT = 2 * _STRIP_FITS
# Boxes whose bottoms are within this fraction of the median box height are one row (hand-drawn bottoms wobble).
_ROW_TOL = 0.25


@dataclass
class SketchReading:
    """A read sketch plus how it was read (for reports and debugging)."""

    sketch: Sketch
    mode: str  # "colour", "shape", "mixed" or "given"
    source: str  # "raster" or "vector"
    angle_deg: float = 0.0
    coloured: bool = False
    outline_colours: list[str] = field(default_factory=list)
    raster: RasterResult | None = None


def sniff(path: Path) -> str:
    """'raster' or 'vector' from the file's first bytes; SketchError for anything else."""
    if not path.is_file():
        raise SketchError(f"{path}: no such file")
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except OSError as exc:
        raise SketchError(f"{path}: cannot read: {exc}") from None
    if not head:
        raise SketchError(f"{path}: the file is empty")
    if head.startswith(_IMAGE_MAGIC):
        return "raster"
    text = head.lstrip(b"\xef\xbb\xbf \t\r\n")
    if text[:1] in (b"{", b"["):
        return "vector"
    raise SketchError(f"{path}: not an image (PNG, JPEG, ...) or a vector sketch (JSON box list)")


def read_sketch(path: str | Path, library: BlockLibrary | None = None) -> Sketch:
    """Read a sketch file, raster or vector, into typed boxes in pixels and metres."""
    return read_sketch_detailed(path, library).sketch


def read_sketch_detailed(path: str | Path, library: BlockLibrary | None = None) -> SketchReading:
    """:func:`read_sketch` plus the reading's mode, page rotation and outline colours."""
    path = Path(path)
    library = library or BlockLibrary.default()
    if sniff(path) == "vector":
        return _from_vector(load_vector(path, library), path, library)
    return _from_raster(detect_boxes(path), path, library)


def _from_raster(r: RasterResult, path: Path, library: BlockLibrary) -> SketchReading:
    boxes = np.array([b.box_px for b in r.boxes], float)
    colours = np.array([b.color_lab for b in r.boxes], float)
    small = np.array([b.small for b in r.boxes], bool)
    strip = np.array([b.strip for b in r.boxes], bool) | small
    if strip.all():
        strip[:] = False
    keep = ~strip
    fit = _assign(boxes[keep], colours[keep], library, path)
    # A thin strip between blocks is a gap or an overlap, and a small hole a mark, unless it has the size of
    # a block type.
    if strip.any():
        errors = size_errors(_wh(boxes[strip]), library, fit.scale)
        if fit.mode != "shape":  # coloured: the strip must fit the type its colour names
            d = colour_distances(colours[strip], library)
            errors = np.where(d == d.min(axis=1, keepdims=True), errors, np.inf)
        fits = np.where(small[strip], _SMALL_FITS, _STRIP_FITS)
        keep[np.flatnonzero(strip)[errors.min(axis=1) <= fits]] = True
        if keep.sum() > (~strip).sum():
            fit = _assign(boxes[keep], colours[keep], library, path)
    # A thin block crossed by other blocks' overshooting edges falls into pieces that fit no type; being thin and
    # lying along blocks, some of the pieces were flagged as strips and dropped above, and take part again.
    merged = _merge_pieces(boxes, keep, np.array([b.stroke_px for b in r.boxes]), fit, library,
                           spare=strip & ~keep, colours=colours)
    if merged is not None:
        boxes, keep = merged
        fit = _assign(boxes[keep], colours[keep], library, path)
    plausible = _plausible(boxes[keep], fit, library)
    if not plausible.all():
        keep[np.flatnonzero(keep)[~plausible]] = False
        fit = _assign(boxes[keep], colours[keep], library, path)
    kept = np.flatnonzero(keep)
    sketch = build_sketch(boxes[kept], fit, str(path), r.stroke_px)
    order = kept[_order(boxes[kept])]
    return SketchReading(sketch, fit.mode, "raster", r.angle_deg, r.coloured,
                         [r.boxes[i].color_hex for i in order], r)


def _merge_pieces(boxes: np.ndarray, keep: np.ndarray, strokes: np.ndarray, fit: TypeFit,
                  library: BlockLibrary, spare: np.ndarray | None = None,
                  colours: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray] | None:
    """Join runs of touching, aligned boxes (end to end along x or y) that fit no type one by one but whose
    union fits one: a plank cut into pieces by the edges of the blocks around it. The pieces are the kept boxes
    and the ``spare`` ones (strips that fit no type alone). In a colour reading they all name one type by their
    colour, misfit that type one by one, and the union fits it; read by shape alone, at least one of them is a
    kept box (a run of strips alone may be edges traced twice along a row of blocks, which nothing tells from a
    plank there). Returns new (boxes, keep) (the union replaces the first piece, kept; the others are dropped)
    or None if nothing was joined."""
    spare = np.zeros(len(boxes), bool) if spare is None else spare
    idx = np.flatnonzero(keep | spare)
    if len(idx) < 2 or not keep.any():
        return None
    b = boxes[idx]
    tol = EDGE_TOL_STROKES * float(np.median(strokes[idx])) + EDGE_TOL_PX  # two edges this close are one line
    errors = size_errors(_wh(b), library, fit.scale)
    err = errors.min(axis=1)
    named = None  # the type each piece's colour names (colour readings only: in a mixed one a colour may be a pen)
    if fit.mode == "colour" and colours is not None:
        named = colour_distances(colours[idx], library).argmin(axis=1)
        err = errors[np.arange(len(idx)), named]
    boxes, keep = boxes.copy(), keep.copy()
    changed = False
    for lo, hi, plo, phi in ((0, 2, 1, 3), (1, 3, 0, 2)):
        order = np.argsort(b[:, lo])
        used: set[int] = set()
        for start in order:
            if start in used:
                continue
            run = [int(start)]
            while True:
                last = b[run[-1]]
                nxt = [j for j in order if j not in run and j not in used and abs(b[j, lo] - last[hi]) <= tol
                       and abs(b[j, plo] - last[plo]) <= tol and abs(b[j, phi] - last[phi]) <= tol]
                if not nxt:
                    break
                run.append(int(nxt[0]))
            if len(run) < 2 or (named is None and not keep[idx[run]].any()):
                continue  # by shape alone, strips alone do not make a block
            union = np.array([b[run, 0].min(), b[run, 1].min(), b[run, 2].max(), b[run, 3].max()])
            e_types = size_errors(_wh(union[None]), library, fit.scale)[0]
            if named is not None:
                if len(set(named[run].tolist())) > 1:
                    continue
                e_types = e_types[[named[run[0]]]]
            if e_types.min() <= _STRIP_FITS and err[run].min() > _PIECE_MISFIT:
                boxes[idx[run[0]]] = union
                keep[idx[run[0]]] = True
                keep[idx[run[1:]]] = False
                used.update(run)
                changed = True
    return (boxes, keep) if changed else None


def _assign(boxes: np.ndarray, colours: np.ndarray, library: BlockLibrary, path: Path) -> TypeFit:
    names = [f"the box at x {b[0]:.0f}-{b[2]:.0f}, y {b[1]:.0f}-{b[3]:.0f} px" for b in boxes]
    return assign_types(_wh(boxes), colours, library, where=str(path), box_names=names)


def _from_vector(v: VectorSketch, path: Path, library: BlockLibrary) -> SketchReading:
    from stackitup_drake.sketch.block_types import fit_types

    fit = fit_types(_wh(v.boxes), library, v.types, v.scale_prior)
    if all(t is not None for t in v.types):
        fit.confidence = np.ones(len(v.boxes))
    elif any(t is not None for t in v.types):
        fit.confidence = np.where([t is not None for t in v.types], 1.0, fit.confidence)
        fit.mode = "mixed"
    return SketchReading(build_sketch(v.boxes, fit, None), fit.mode, "vector")


def _wh(boxes: np.ndarray) -> np.ndarray:
    return np.column_stack([boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1]])


def _plausible(boxes: np.ndarray, fit: TypeFit, library: BlockLibrary) -> np.ndarray:
    """Drop tiny boxes that fit no type (gaps closed by stray strokes); never drop every box."""
    if len(boxes) < 2:
        return np.ones(len(boxes), bool)
    fs = library.sizes()[:, [0, 2]]
    wh_m = _wh(boxes) * fit.scale
    small = (wh_m[:, 0] < _TOO_SMALL * fs[:, 0].min()) & (wh_m[:, 1] < _TOO_SMALL * fs[:, 1].min())
    if small.all():
        return np.ones(len(boxes), bool)
    return ~small


def _order(boxes: np.ndarray) -> np.ndarray:
    """Bottom-to-top (y down: larger bottom first) in rows, then left-to-right."""
    if len(boxes) == 0:
        return np.zeros(0, int)
    tol = _ROW_TOL * float(np.median(boxes[:, 3] - boxes[:, 1]))
    by_bottom = np.argsort(-boxes[:, 3], kind="stable")
    rows: list[list[int]] = []
    for i in by_bottom:
        if rows and boxes[rows[-1][0], 3] - boxes[i, 3] <= tol:
            rows[-1].append(int(i))
        else:
            rows.append([int(i)])
    return np.array([i for row in rows for i in sorted(row, key=lambda j: boxes[j, 0])], int)


def build_sketch(boxes_px: np.ndarray, fit: TypeFit, image: str | None, stroke_px: float | None = None) -> Sketch:
    """Typed boxes in pixels -> a Sketch with metric boxes (table at z = 0, x = 0 at the structure's centre)."""
    boxes_px = np.asarray(boxes_px, float).reshape(-1, 4)
    s = fit.scale
    x_c = (boxes_px[:, 0].min() + boxes_px[:, 2].max()) / 2
    y_table = boxes_px[:, 3].max()
    order = _order(boxes_px)
    out = []
    for new_id, i in enumerate(order):
        x0, y0, x1, y1 = boxes_px[i]
        box_m = [s * (x0 - x_c), s * (y_table - y1), s * (x1 - x_c), s * (y_table - y0)]
        out.append(SketchBox(new_id, fit.types[i], float(fit.confidence[i]), [float(v) for v in boxes_px[i]],
                             [float(v) for v in box_m]))
    return Sketch(image, float(s), out, list(fit.warnings), stroke_px)

