"""Regularise a read sketch's front-view boxes with what the block library knows.

A hand-drawn box is a rough cue: its width and height are off by several percent, a block drawn on
another stops a little short of it or overlaps it, and aligned edges wander. The types are known, so
the true sizes are too; this module keeps what the drawing says (where each block is, what it rests on,
which edges line up, which blocks touch) and replaces the rough metric detail:

- every box gets its type's true width and height, about its drawn centre;
- bottom-up, a block whose drawn bottom is near the drawn top of a block below it (or the table) is put
  exactly on it; a clear gap (at least half the thinnest block type's height) is kept, because a gap
  the size of a block is a hidden support the drawing leaves out;
- a block on another takes the left edge, right edge or centre of its support, and blocks side by side on
  one level touch, only where the drawing's own noise explains the difference: a stroke width (where the
  reader put the edge) plus a few percent of the blocks' width (how far a hand misses). A deliberate
  offset, overhang or gap, larger than that, stays, and the relation graph leaves out the alignment, full
  support or contact the paper's looser classifiers would read into it (:func:`decided_pairs`).

Decisions are made on the drawn boxes (the drawer's intent) and on the true-size boxes at the drawn centres
(a block drawn a little narrow still lines up), then applied to the true-size boxes. Every snap is recorded
(``snaps``: which block, what it was snapped to, and how far it moved), and every offset or gap kept on
purpose too (moved 0), for the build log.
"""

from __future__ import annotations

import numpy as np

from stackitup_drake.relations.tolerances import EPS_REL

X0, Z0, X1, Z1 = 0, 1, 2, 3

# The noise a drawing explains, for edges and centres that should line up and neighbours that should touch:
# NOISE_STROKES_* stroke widths (the reader puts an edge somewhere across its stroke; two neighbours' strokes
# drawn side by side, each wobbling by about a stroke, are one to three strokes apart) plus NOISE_REL of the
# blocks' mean width (a hand misses a centre or an edge by a few percent of each block's own width; the
# development sketches' centres are off by about 2 %, sizes by about 7 %, which the true sizes remove).
# Never more than the paper's classifiers' EPS_REL.
NOISE_STROKES_ALIGN = 1.0
NOISE_STROKES_GAP = 3.0
NOISE_REL = 0.05
# How alignments and kept offsets or gaps are recorded in the snaps (the relation graph reads them).
ALIGNED = {"left": "left edge aligned with", "right": "right edge aligned with", "centre": "centred on"}
RESTS_ON = "rests on"
KEPT_OFFSET = "kept its offset from"
KEPT_GAP = "kept its gap from"


def regularise_front_boxes(drawn: np.ndarray, sizes_xz: np.ndarray, min_height: float,
                           snaps: list[dict] | None = None, stroke_m: float = 0.0) -> np.ndarray:
    """Front-view boxes [x0, z0, x1, z1] (metres, z up, table at z = 0) with true sizes and exact contacts.

    ``drawn``: (N, 4) read boxes; ``sizes_xz``: (N, 2) true [width, height] per block; ``min_height``:
    the thinnest block type's height (contacts closer than half of it are snapped); ``stroke_m``: the
    drawing's stroke width (0 for an exact vector file). ``snaps``, when given, receives one record per
    snap or kept offset: {"block" (index), "snap", "to" (indices), "moved_m"}."""
    snaps = [] if snaps is None else snaps
    drawn = np.asarray(drawn, dtype=float).reshape(-1, 4)
    sizes = np.asarray(sizes_xz, dtype=float).reshape(-1, 2)
    n = len(drawn)
    out = np.zeros_like(drawn)
    if n == 0:
        return out
    snap = 0.5 * min_height
    centre = (drawn[:, X0] + drawn[:, X1]) / 2
    out[:, X0], out[:, X1] = centre - sizes[:, 0] / 2, centre + sizes[:, 0] / 2
    drawn_mid_z = (drawn[:, Z0] + drawn[:, Z1]) / 2
    supports: list[list[int]] = [[] for _ in range(n)]
    done: list[int] = []
    for i in np.argsort(drawn[:, Z0], kind="stable"):
        # Candidate supports: already placed blocks under this one (it starts above their middle) that
        # overlap it along x in the drawing.
        below = [
            j for j in done
            if drawn_mid_z[j] < drawn[i, Z0] and _overlap(drawn[i, X0], drawn[i, X1], drawn[j, X0], drawn[j, X1]) > 0
        ]
        gaps = {j: drawn[i, Z0] - drawn[j, Z1] for j in below}
        near = [j for j in below if abs(gaps[j]) < snap]
        if near:
            level = max(out[j, Z1] for j in near)
            supports[i] = [j for j in near if abs(out[j, Z1] - level) < snap]
            z0 = level
            snaps.append(_record(i, RESTS_ON, supports[i], z0 - drawn[i, Z0]))
        elif drawn[i, Z0] < snap:
            z0 = 0.0
            snaps.append(_record(i, "on the table", [], z0 - drawn[i, Z0]))
        elif below:  # floating: keep the drawn gap above the highest block under it
            top = max(below, key=lambda j: out[j, Z1])
            z0 = out[top, Z1] + max(gaps[top], snap)
            snaps.append(_record(i, "kept floating above", [top], z0 - drawn[i, Z0]))
        else:
            z0 = drawn[i, Z0]
        out[i, Z0], out[i, Z1] = z0, z0 + sizes[i, 1]
        done.append(int(i))
    # Align, then close side gaps, then align again so blocks follow supports that moved sideways.
    _align_on_supports(drawn, out, supports, snaps, stroke_m, record_kept=False)
    touching = _close_side_gaps(drawn, out, snaps, stroke_m)
    _align_on_supports(drawn, out, supports, snaps, stroke_m, record_kept=True, keep=touching)
    return out


def drawing_noise(stroke_m: float, a: float, b: float, gap: bool = False) -> float:
    """How far apart two edges or centres (``gap``: two neighbours' facing sides) may be drawn and still be
    meant to coincide, for blocks ``a`` and ``b`` wide: a hand misses by a share of each block's own size."""
    strokes = NOISE_STROKES_GAP if gap else NOISE_STROKES_ALIGN
    return min(EPS_REL * min(a, b), strokes * stroke_m + NOISE_REL * (a + b) / 2)


def _record(i: int, what: str, to: list[int], moved: float) -> dict:
    return {"block": int(i), "snap": what, "to": [int(j) for j in to], "moved_m": round(float(moved), 5)}


def _overlap(a0: float, a1: float, b0: float, b1: float) -> float:
    return min(a1, b1) - max(a0, b0)


def _align_on_supports(drawn: np.ndarray, out: np.ndarray, supports: list[list[int]], snaps: list[dict],
                       stroke_m: float, record_kept: bool, keep: set[int] = frozenset()) -> None:
    """A block resting on others takes the edge or centre of its main support that the drawing lines up
    within its noise; an offset the paper's classifiers would still call aligned is recorded as kept. Blocks
    in ``keep`` (placed against a neighbour) stay where they are."""
    for i in np.argsort(out[:, Z0], kind="stable"):
        if not supports[i] or i in keep:
            continue
        j = max(supports[i], key=lambda s: _overlap(drawn[i, X0], drawn[i, X1], drawn[s, X0], drawn[s, X1]))
        wi, wj = out[i, X1] - out[i, X0], out[j, X1] - out[j, X0]
        tol, smaller = drawing_noise(stroke_m, wi, wj), min(wi, wj)
        half = (wi - wj) / 2  # half the true width difference
        centre = (drawn[i, X0] + drawn[i, X1] - drawn[j, X0] - drawn[j, X1]) / 2
        offsets = {  # edges: the smaller of as drawn and with the true sizes about the drawn centres
            "left": _smaller(drawn[i, X0] - drawn[j, X0], centre - half),
            "right": _smaller(drawn[i, X1] - drawn[j, X1], centre + half),
            "centre": centre,
        }
        which = min(offsets, key=lambda k: abs(offsets[k]))
        # Centred stacks are the common intent: centre wins when the drawing cannot tell it from an edge.
        if abs(offsets["centre"]) < tol and abs(offsets["centre"]) - abs(offsets[which]) < stroke_m:
            which = "centre"
        if abs(offsets[which]) >= tol:
            if record_kept and abs(offsets[which]) < EPS_REL * smaller:
                snaps.append(_record(i, KEPT_OFFSET, [j], 0.0))
            continue
        w = out[i, X1] - out[i, X0]
        if which == "left":
            x0 = out[j, X0]
        elif which == "right":
            x0 = out[j, X1] - w
        else:
            x0 = (out[j, X0] + out[j, X1] - w) / 2
        if abs(x0 - out[i, X0]) > 1e-12 or record_kept:  # the last pass records every alignment made
            snaps.append(_record(i, ALIGNED[which], [j], x0 - out[i, X0]))
        out[i, X0], out[i, X1] = x0, x0 + w


def _smaller(a: float, b: float) -> float:
    return a if abs(a) <= abs(b) else b


def _close_side_gaps(drawn: np.ndarray, out: np.ndarray, snaps: list[dict], stroke_m: float) -> set[int]:
    """Neighbours on one level drawn touching within the drawing's noise are made to touch; overlaps are
    pushed apart; a small gap drawn on purpose is recorded as kept. Returns the blocks placed against a
    neighbour (both of each touching pair)."""
    placed: set[int] = set()
    order = np.argsort(out[:, X0], kind="stable")
    for a, i in enumerate(order):
        for j in order[a + 1:]:
            same_level = abs(out[i, Z0] - out[j, Z0]) < 1e-9
            if not same_level:
                continue
            wi, wj = out[i, X1] - out[i, X0], out[j, X1] - out[j, X0]
            tol, smaller = drawing_noise(stroke_m, wi, wj, gap=True), min(wi, wj)
            drawn_gap = drawn[j, X0] - drawn[i, X1]
            gap = out[j, X0] - out[i, X1]
            touch = min(drawn_gap, gap) < tol
            if touch or gap < 0:
                w = out[j, X1] - out[j, X0]
                x0 = out[i, X1] if touch else max(out[j, X0], out[i, X1])
                if abs(x0 - out[j, X0]) > 1e-12:
                    snaps.append(_record(j, "touches" if touch else "pushed clear of", [i], x0 - out[j, X0]))
                out[j, X0], out[j, X1] = x0, x0 + w
                placed.update((int(i), int(j)))
            elif gap < EPS_REL * smaller:
                snaps.append(_record(j, KEPT_GAP, [i], 0.0))
            break  # only the nearest block to the right on the same level
    return placed


def regularised_sketch_boxes(sketch, library, snaps: list[dict] | None = None) -> np.ndarray:
    """The read sketch's boxes (metres) regularised with the library's true sizes; ``snaps`` (when given)
    receives the snaps made, with the sketch's block ids."""
    boxes = sketch.boxes_m()
    sizes = np.array([
        [library[b.type].size[0], library[b.type].size[2]] if b.type in library
        else [b.box_m[X1] - b.box_m[X0], b.box_m[Z1] - b.box_m[Z0]]
        for b in sketch.boxes
    ]).reshape(-1, 2)
    min_height = float(min(t.size[2] for t in library)) if len(library) else float(sizes[:, 1].min(initial=0.02))
    made: list[dict] = []
    out = regularise_front_boxes(boxes, sizes, min_height, made, sketch.stroke_m)
    if snaps is not None:
        ids = [b.id for b in sketch.boxes]
        snaps += [{**r, "block": ids[r["block"]], "to": [ids[j] for j in r["to"]]} for r in made]
    return out


def decided_pairs(snaps: list[dict]) -> dict[str, dict]:
    """What the regularisation decided, by pair (ids as in the records): ``aligned`` {(block, support): "left" |
    "right" | "centre" | None (offset kept)}; ``gaps`` {frozenset(neighbours)} kept apart; ``rests`` {(block,
    support)} put in contact."""
    name = {v: k for k, v in ALIGNED.items()}
    aligned: dict = {}
    for r in snaps:
        if r["snap"] in name:
            aligned[(r["block"], r["to"][0])] = name[r["snap"]]
        elif r["snap"] == KEPT_OFFSET:
            aligned[(r["block"], r["to"][0])] = None
    return {
        "aligned": aligned,
        "gaps": {frozenset((r["block"], r["to"][0])) for r in snaps if r["snap"] == KEPT_GAP},
        "rests": {(r["block"], j) for r in snaps if r["snap"] == RESTS_ON for j in r["to"]},
    }
