"""The sketch's detections drawn over it: each box's outline in its type's colour, with id, type and
confidence (``detections.png``)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.sketch.model import Sketch
from stackitup_drake.sketch.raster import estimate_rotation, load_image, normalise_light

_PALETTE = [(75, 25, 230), (49, 130, 245), (216, 99, 67), (117, 0, 0), (75, 180, 60), (180, 30, 145),
            (230, 50, 240), (36, 99, 154), (25, 225, 255), (240, 240, 70), (0, 128, 128), (128, 0, 0)]


def _type_colour(name: str, library: BlockLibrary | None) -> tuple[int, int, int]:
    """BGR drawing colour for a type: the library's colour if known, else a stable palette entry."""
    if library is not None and name in library:
        r, g, b = library[name].rgb
        return (b, g, r)
    return _PALETTE[sum(name.encode()) % len(_PALETTE)]


def detections_image(sketch: Sketch, image_path: str | Path | None, library: BlockLibrary | None = None) -> np.ndarray:
    """The sketch's boxes (outline, id, type, confidence) drawn over the image, or on white for a vector
    sketch (BGR). The picture is scaled to 800-1600 px on its long side to stay readable. A turned page is
    shown straightened, in the frame the boxes are in (the turn is noted in a corner).
    """
    boxes = sketch.boxes_px()
    note = ""
    if image_path is not None:
        img, f_img, _ = load_image(image_path, work_side=1600)
        boxes = (boxes + 0.5) / f_img - 0.5
        angle, _ = estimate_rotation(normalise_light(img))
        if angle:
            h, w = img.shape[:2]
            turn = cv2.getRotationMatrix2D(((w - 1) / 2, (h - 1) / 2), -angle, 1.0)
            img = cv2.warpAffine(img, turn, (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
            note = f"page straightened by {-angle:+.1f} deg"
    else:
        lo = boxes[:, :2].min(axis=0) if len(boxes) else np.zeros(2)
        hi = boxes[:, 2:].max(axis=0) if len(boxes) else np.ones(2)
        span = float(max(hi - lo)) or 1.0
        f0 = 800.0 / span
        margin = 0.1 * span
        offset = lo - margin
        size = ((hi - lo + 2 * margin) * f0).astype(int) + 1
        img = np.full((size[1], size[0], 3), 255, np.uint8)
        boxes = (boxes - np.tile(offset, 2)) * f0
    long_side = max(img.shape[:2])
    f = 1.0 if 800 <= long_side <= 1600 else (800.0 if long_side < 800 else 1600.0) / long_side
    if f != 1.0:
        img = cv2.resize(img, None, fx=f, fy=f, interpolation=cv2.INTER_AREA if f < 1 else cv2.INTER_LINEAR)
        boxes = boxes * f
    img = (0.55 * img + 0.45 * 255).astype(np.uint8)  # fade the sketch so the overlay reads
    thick = max(2, round(max(img.shape[:2]) / 400))
    font_scale = max(0.45, max(img.shape[:2]) / 1800)
    for b, sb in zip(boxes, sketch.boxes):
        colour = _type_colour(sb.type, library)
        p0, p1 = tuple(int(round(v)) for v in b[:2]), tuple(int(round(v)) for v in b[2:])
        cv2.rectangle(img, p0, p1, colour, thick, cv2.LINE_AA)
        label = f"{sb.id}: {sb.type} {sb.confidence:.2f}"
        (tw, th), base = cv2.getTextSize(label, cv2.FONT_HERSHEY_SIMPLEX, font_scale, 1)
        x = int(np.clip(p0[0] + thick + 2, 0, max(0, img.shape[1] - tw - 2)))
        y = int(np.clip(p0[1] + th + thick + 3, th + 2, img.shape[0] - base - 2))
        cv2.rectangle(img, (x - 2, y - th - 2), (x + tw + 2, y + base), (255, 255, 255), -1)
        cv2.putText(img, label, (x, y), cv2.FONT_HERSHEY_SIMPLEX, font_scale, (30, 30, 30), 1, cv2.LINE_AA)
    if note:
        cv2.putText(img, note, (8, img.shape[0] - 10), cv2.FONT_HERSHEY_SIMPLEX, font_scale, (90, 90, 90), 1,
                    cv2.LINE_AA)
    return img
