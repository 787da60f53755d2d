"""Writing pictures. Every image in the package is an (H, W, 3) uint8 array in OpenCV's BGR channel
order, as OpenCV draws them; :func:`write_png` writes one atomically."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from stackitup_drake.io import write_bytes_atomic


def write_png(path: str | Path, image: np.ndarray) -> None:
    """Write a BGR image as a PNG: the file is complete or not there."""
    ok, data = cv2.imencode(".png", image)
    if not ok:
        raise ValueError(f"{path}: cannot encode a PNG from an array of shape {np.shape(image)}")
    write_bytes_atomic(path, data.tobytes())


def rgb_to_bgr(image: np.ndarray) -> np.ndarray:
    """An RGB(A) image (a renderer's) in the package's BGR order."""
    return np.ascontiguousarray(np.asarray(image)[:, :, 2::-1])
