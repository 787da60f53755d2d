"""Pictures of a built structure: its front view beside the sketch, and a shaded 3D (isometric) view.

Both are drawn with OpenCV from the boxes themselves, so they need no display or GPU. Hidden blocks
(the supports the sketch does not show) are drawn see-through with a dashed outline and an "H".
"""

from __future__ import annotations


import cv2
import numpy as np

from stackitup_drake.blocks import X, Y, Z, BlockLibrary, Structure

_GREY = (150, 150, 150)
_INK = (40, 40, 40)
HIDDEN_ALPHA = 0.35


def _bgr(library: BlockLibrary, name: str) -> tuple[int, int, int]:
    if name in library:
        r, g, b = library[name].rgb
        return (b, g, r)
    return _GREY


def _dashed_rect(img: np.ndarray, p0, p1, color, dash: int = 6) -> None:
    (x0, y0), (x1, y1) = p0, p1
    for a, b in (((x0, y0), (x1, y0)), ((x1, y0), (x1, y1)), ((x1, y1), (x0, y1)), ((x0, y1), (x0, y0))):
        length = int(np.hypot(b[0] - a[0], b[1] - a[1]))
        for s in range(0, max(length, 1), 2 * dash):
            t0, t1 = s / max(length, 1), min(s + dash, length) / max(length, 1)
            q0 = (int(a[0] + (b[0] - a[0]) * t0), int(a[1] + (b[1] - a[1]) * t0))
            q1 = (int(a[0] + (b[0] - a[0]) * t1), int(a[1] + (b[1] - a[1]) * t1))
            cv2.line(img, q0, q1, color, 2, cv2.LINE_AA)


def front_view(structure: Structure, library: BlockLibrary, height: int = 480, margin: int = 30) -> np.ndarray:
    """The structure seen from the front (the sketch's view): x right, z up; nearer blocks cover farther."""
    lo, hi = structure.lo_hi()
    span_x = (lo[:, X].min(), hi[:, X].max()) if len(lo) else (-0.1, 0.1)
    top = hi[:, Z].max() if len(hi) else 0.1
    scale = (height - 2 * margin) / max(top, 1e-3)
    width = int((span_x[1] - span_x[0]) * scale) + 2 * margin
    img = np.full((height, max(width, height // 2), 3), 255, np.uint8)
    off = (img.shape[1] - (span_x[1] - span_x[0]) * scale) / 2

    def px(x: float, z: float) -> tuple[int, int]:
        return int(round(off + (x - span_x[0]) * scale)), int(round(height - margin - z * scale))

    cv2.line(img, (0, height - margin), (img.shape[1], height - margin), _INK, 2)
    for k in np.argsort(-lo[:, Y], kind="stable"):  # farthest first
        b = structure.blocks[k]
        p0, p1 = px(lo[k, X], hi[k, Z]), px(hi[k, X], lo[k, Z])
        color = _bgr(library, b.type)
        if b.hidden:
            layer = img.copy()
            cv2.rectangle(layer, p0, p1, color, -1)
            cv2.addWeighted(layer, HIDDEN_ALPHA, img, 1 - HIDDEN_ALPHA, 0, img)
            _dashed_rect(img, p0, p1, _INK)
            cv2.putText(img, "H", (p0[0] + 4, p1[1] - 6), cv2.FONT_HERSHEY_SIMPLEX, 0.5, _INK, 1, cv2.LINE_AA)
        else:
            cv2.rectangle(img, p0, p1, color, -1)
            cv2.rectangle(img, p0, p1, _INK, 2)
    return img


def _label(img: np.ndarray, text: str) -> np.ndarray:
    bar = np.full((36, img.shape[1], 3), 255, np.uint8)
    cv2.putText(bar, text, (10, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.7, _INK, 2, cv2.LINE_AA)
    return np.vstack([bar, img])


def beside_sketch(sketch_image: np.ndarray | None, structure: Structure, library: BlockLibrary,
                  height: int = 480) -> np.ndarray:
    """The sketch (left, when there is an image) and the result's front view (right), one height."""
    panels = []
    if sketch_image is not None:
        img = sketch_image if sketch_image.ndim == 3 else cv2.cvtColor(sketch_image, cv2.COLOR_GRAY2BGR)
        w = int(round(img.shape[1] * height / img.shape[0]))
        panels.append(_label(cv2.resize(img, (w, height), interpolation=cv2.INTER_AREA), "sketch"))
    panels.append(_label(front_view(structure, library, height), "front view of the result"))
    gap = np.full((height + 36, 12, 3), 255, np.uint8)
    row = panels[0]
    for p in panels[1:]:
        row = np.hstack([row, gap, p])
    return row


# Isometric camera from the front right, above: screen right r, screen up u, toward the camera d.
_R = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
_U = np.array([-1.0, 1.0, 2.0]) / np.sqrt(6)
_D = np.array([1.0, -1.0, 1.0]) / np.sqrt(3)
_FACES = (  # visible faces from that camera: (corner offsets in the box's unit cube, shade)
    (((0, 0, 1), (1, 0, 1), (1, 1, 1), (0, 1, 1)), 1.0),  # top
    (((0, 0, 0), (1, 0, 0), (1, 0, 1), (0, 0, 1)), 0.82),  # front (-y)
    (((1, 0, 0), (1, 1, 0), (1, 1, 1), (1, 0, 1)), 0.65),  # right (+x)
)


def iso_view(structure: Structure, library: BlockLibrary, size: int = 560, margin: int = 30) -> np.ndarray:
    """A shaded isometric view of the blocks on a grey table; hidden blocks see-through with an "H"."""
    lo, hi = structure.lo_hi()
    corners = np.concatenate([lo, hi]) if len(lo) else np.zeros((1, 3))
    table = np.array([[corners[:, X].min() - 0.05, corners[:, Y].min() - 0.05, 0],
                      [corners[:, X].max() + 0.05, corners[:, Y].max() + 0.05, 0]])
    pts = np.concatenate([corners, table, [[table[0, X], table[1, Y], 0], [table[1, X], table[0, Y], 0]]])
    uv = np.stack([pts @ _R, pts @ _U], axis=1)
    lo_uv, hi_uv = uv.min(0), uv.max(0)
    scale = (size - 2 * margin) / max((hi_uv - lo_uv).max(), 1e-3)
    img = np.full((size, size, 3), 255, np.uint8)
    off = (size - (hi_uv - lo_uv) * scale) / 2

    def px(p: np.ndarray) -> np.ndarray:
        q = np.stack([p @ _R, p @ _U], axis=-1)
        return np.stack([off[0] + (q[..., 0] - lo_uv[0]) * scale, size - off[1] - (q[..., 1] - lo_uv[1]) * scale],
                        axis=-1).round().astype(np.int32)

    t = table
    floor = np.array([[t[0, X], t[0, Y], 0], [t[1, X], t[0, Y], 0], [t[1, X], t[1, Y], 0], [t[0, X], t[1, Y], 0]])
    cv2.fillConvexPoly(img, px(floor), (225, 225, 225), cv2.LINE_AA)
    centres = (lo + hi) / 2
    for k in np.argsort(centres @ _D + 0.5 * centres[:, Z], kind="stable"):  # farthest first
        b = structure.blocks[k]
        color = np.array(_bgr(library, b.type), float)
        layer = img.copy() if b.hidden else img
        for offsets, shade in _FACES:
            quad = lo[k] + np.array(offsets, float) * (hi[k] - lo[k])
            poly = px(quad)
            cv2.fillConvexPoly(layer, poly, tuple(int(c) for c in color * shade), cv2.LINE_AA)
            cv2.polylines(layer, [poly], True, _INK, 1, cv2.LINE_AA)
        if b.hidden:
            cv2.addWeighted(layer, HIDDEN_ALPHA + 0.2, img, 0.8 - HIDDEN_ALPHA, 0, img)
            c = px(np.array([centres[k, X], lo[k, Y], centres[k, Z]]))
            cv2.putText(img, "H", (int(c[0]) - 6, int(c[1]) + 6), cv2.FONT_HERSHEY_SIMPLEX, 0.6, _INK, 2, cv2.LINE_AA)
    return img
