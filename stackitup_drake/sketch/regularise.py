"""Regularise a read sketch's front-view boxes with what the block library knows.

A hand-drawn box is a rough cue: its width and height are off by several percent, a block drawn on
another stops a little short of it or overlaps it, and aligned edges wander. The types are known, so
the true sizes are too; this module keeps what the drawing says (where each block is, what it rests on,
which edges line up, which blocks touch) and replaces the rough metric detail:

- every box gets its type's true width and height;
- bottom-up, a block whose drawn bottom is near the drawn top of a block below it (or the table) is put
  exactly on it; a clear gap (at least half the thinnest block type's height) is kept, because a gap
  the size of a block is a hidden support the drawing leaves out;
- a block on another takes the left edge, right edge or centre of its support when the drawing lines
  them up; blocks side by side on one level that the drawing shows (almost) touching touch.

Decisions are made on the drawn boxes (the drawer's intent), then applied to the true-size boxes. Every
snap is recorded (``snaps``: which block, what it was snapped to, and how far it moved), for the build log.
"""

from __future__ import annotations

import numpy as np

from stackitup_drake.relations.tolerances import EPS_REL

X0, Z0, X1, Z1 = 0, 1, 2, 3


def regularise_front_boxes(drawn: np.ndarray, sizes_xz: np.ndarray, min_height: float,
                           snaps: list[dict] | None = None) -> np.ndarray:
    """Front-view boxes [x0, z0, x1, z1] (metres, z up, table at z = 0) with true sizes and exact contacts.

    ``drawn``: (N, 4) read boxes; ``sizes_xz``: (N, 2) true [width, height] per block; ``min_height``:
    the thinnest block type's height (contacts closer than half of it are snapped). ``snaps``, when given,
    receives one record per snap: {"block" (index), "snap", "to" (indices), "moved_m"}."""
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
            snaps.append(_record(i, "rests on", supports[i], z0 - drawn[i, Z0]))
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
    _align_on_supports(drawn, out, supports, snaps)
    _close_side_gaps(drawn, out, snaps)
    _align_on_supports(drawn, out, supports, snaps)
    return out


def _record(i: int, what: str, to: list[int], moved: float) -> dict:
    return {"block": int(i), "snap": what, "to": [int(j) for j in to], "moved_m": round(float(moved), 5)}


def _overlap(a0: float, a1: float, b0: float, b1: float) -> float:
    return min(a1, b1) - max(a0, b0)


def _align_on_supports(drawn: np.ndarray, out: np.ndarray, supports: list[list[int]], snaps: list[dict]) -> None:
    """A block resting on others takes the edge or centre of its main support that the drawing lines up."""
    for i in np.argsort(out[:, Z0], kind="stable"):
        if not supports[i]:
            continue
        j = max(supports[i], key=lambda s: _overlap(drawn[i, X0], drawn[i, X1], drawn[s, X0], drawn[s, X1]))
        tol = EPS_REL * min(drawn[i, X1] - drawn[i, X0], drawn[j, X1] - drawn[j, X0])
        offsets = {
            "left": drawn[i, X0] - drawn[j, X0],
            "right": drawn[i, X1] - drawn[j, X1],
            "centre": (drawn[i, X0] + drawn[i, X1] - drawn[j, X0] - drawn[j, X1]) / 2,
        }
        # Centred stacks are the common intent: centre wins whenever the drawing allows it.
        which = "centre" if abs(offsets["centre"]) < tol else min(offsets, key=lambda k: abs(offsets[k]))
        if abs(offsets[which]) >= tol:
            continue
        w = out[i, X1] - out[i, X0]
        if which == "left":
            x0 = out[j, X0]
        elif which == "right":
            x0 = out[j, X1] - w
        else:
            x0 = (out[j, X0] + out[j, X1] - w) / 2
        if abs(x0 - out[i, X0]) > 1e-12:
            snaps.append(_record(i, f"{which} edge aligned with" if which != "centre" else "centred on", [j],
                                 x0 - out[i, X0]))
        out[i, X0], out[i, X1] = x0, x0 + w


def _close_side_gaps(drawn: np.ndarray, out: np.ndarray, snaps: list[dict]) -> None:
    """Neighbours on one level drawn (almost) touching are made to touch; overlaps are pushed apart."""
    order = np.argsort(out[:, X0], kind="stable")
    for a, i in enumerate(order):
        for j in order[a + 1:]:
            same_level = abs(out[i, Z0] - out[j, Z0]) < 1e-9
            if not same_level:
                continue
            tol = EPS_REL * min(drawn[i, X1] - drawn[i, X0], drawn[j, X1] - drawn[j, X0])
            drawn_gap = drawn[j, X0] - drawn[i, X1]
            gap = out[j, X0] - out[i, X1]
            if drawn_gap < tol or gap < 0:
                w = out[j, X1] - out[j, X0]
                x0 = out[i, X1] if drawn_gap < tol else max(out[j, X0], out[i, X1])
                if abs(x0 - out[j, X0]) > 1e-12:
                    snaps.append(_record(j, "touches" if drawn_gap < tol else "pushed clear of", [i], x0 - out[j, X0]))
                out[j, X0], out[j, X1] = x0, x0 + w
            break  # only the nearest block to the right on the same level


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
    out = regularise_front_boxes(boxes, sizes, min_height, made)
    if snaps is not None:
        ids = [b.id for b in sketch.boxes]
        snaps += [{**r, "block": ids[r["block"]], "to": [ids[j] for j in r["to"]]} for r in made]
    return out
