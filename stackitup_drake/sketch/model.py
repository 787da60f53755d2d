"""The result of reading a sketch: typed front-view boxes in pixels and in metres."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) intersection over union of axis-aligned [x0, y0, x1, y1] boxes."""
    a, b = np.asarray(a, float).reshape(-1, 4), np.asarray(b, float).reshape(-1, 4)
    ix = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    iy = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = ix * iy
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-9)


def match_boxes(truth: np.ndarray, found: np.ndarray, min_iou: float = 0.5) -> list[tuple[int, int, float]]:
    """One-to-one (truth index, found index, IoU) pairs maximising the total IoU, those at ``min_iou`` or
    more: how detected boxes are scored against intended ones."""
    from scipy.optimize import linear_sum_assignment

    truth, found = np.asarray(truth, float).reshape(-1, 4), np.asarray(found, float).reshape(-1, 4)
    if len(truth) == 0 or len(found) == 0:
        return []
    iou = iou_matrix(truth, found)
    rows, cols = linear_sum_assignment(-iou)
    return [(int(r), int(c), float(iou[r, c])) for r, c in zip(rows, cols) if iou[r, c] >= min_iou]


@dataclass
class SketchBox:
    """One drawn block. box_px = [x0, y0, x1, y1] (pixels, y down); box_m = [x0, z0, x1, z1] (metres, z up)."""

    id: int
    type: str
    confidence: float
    box_px: list[float]
    box_m: list[float]

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": int(self.id),
            "type": self.type,
            "confidence": round(float(self.confidence), 4),
            "box_px": [round(float(v), 2) for v in self.box_px],
            "box_m": [round(float(v), 5) for v in self.box_m],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SketchBox:
        return cls(int(d["id"]), str(d["type"]), float(d["confidence"]), list(d["box_px"]), list(d["box_m"]))


@dataclass
class Sketch:
    """All blocks read from one sketch (raster or vector), with the pixel-to-metre scale."""

    image: str | None
    scale_m_per_px: float
    boxes: list[SketchBox] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)  # what the reader was unsure of, one line each
    stroke_px: float | None = None  # the outlines' stroke width (a raster's; None for an exact vector file)

    @property
    def stroke_m(self) -> float:
        """The stroke width in metres at the sketch's scale (0 for a vector file): the drawing's own noise."""
        return 0.0 if self.stroke_px is None else float(self.stroke_px) * self.scale_m_per_px

    def boxes_m(self) -> np.ndarray:
        """(N, 4) array of [x0, z0, x1, z1] in metres."""
        return np.array([b.box_m for b in self.boxes], dtype=float).reshape(-1, 4)

    def boxes_px(self) -> np.ndarray:
        """(N, 4) array of [x0, y0, x1, y1] in pixels."""
        return np.array([b.box_px for b in self.boxes], dtype=float).reshape(-1, 4)

    @property
    def types(self) -> list[str]:
        return [b.type for b in self.boxes]

    def to_dict(self) -> dict[str, Any]:
        return {
            "image": self.image,
            "scale_m_per_px": float(self.scale_m_per_px),
            "boxes": [b.to_dict() for b in self.boxes],
            "warnings": list(self.warnings),
            "stroke_px": None if self.stroke_px is None else round(float(self.stroke_px), 2),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Sketch:
        return cls(d.get("image"), float(d["scale_m_per_px"]), [SketchBox.from_dict(b) for b in d["boxes"]],
                   [str(w) for w in d.get("warnings", [])],
                   None if d.get("stroke_px") is None else float(d["stroke_px"]))
