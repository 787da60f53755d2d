"""Vector sketches: a JSON list of rough front-view boxes, in any unit, types optional.

Accepted forms::

    {"units": "px" | "mm" | "cm" | "m" | <any other string>,
     "y_axis": "down" | "up",              # default "down" for px, "up" for every other unit
     "boxes": [{"box": [x0, y0, x1, y1], "type": "column"}, {"box": [...]}, ...]}

or just the ``boxes`` list (units px, y down). A box may also be given as a bare [x0, y0, x1, y1] list.
Corners may come in either order. Missing types are inferred from proportions and relative sizes (the same
fit as for ink sketches); with a metric unit the scale is also pulled towards the stated unit.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.errors import SketchError
from stackitup_drake.io import read_json

UNIT_M = {"m": 1.0, "cm": 0.01, "mm": 0.001}
# A metric file's stated unit is a prior on the scale, not a hard constraint: rough boxes are often drawn
# at the wrong size, so allow a factor of ~e^0.5 either way before the prior dominates the shapes.
METRIC_PRIOR_SIGMA = 0.5
_TOP_KEYS = {"units", "y_axis", "boxes"}
_BOX_KEYS = {"box", "type"}
MAX_BOXES = 1000


@dataclass
class VectorSketch:
    """Validated boxes, in the file's units with y pointing down, and their given types (None = infer)."""

    boxes: np.ndarray  # (N, 4) [x0, y0, x1, y1]
    types: list[str | None]
    units: str
    scale_prior: tuple[float, float] | None  # (metres per unit, sigma of log scale) for metric units


def load_vector(path: str | Path, library: BlockLibrary) -> VectorSketch:
    """Read and validate a vector sketch file; every problem is one line naming the file and the field."""
    return parse_vector(read_json(path, SketchError), library, source=str(Path(path)))


def parse_vector(data: Any, library: BlockLibrary, source: str = "<vector sketch>") -> VectorSketch:
    """Validate parsed JSON (see the module docstring)."""

    def fail(where: str, problem: str) -> None:
        raise SketchError(f"{source}: {where}: {problem}")

    if isinstance(data, list):
        data = {"boxes": data}
    if not isinstance(data, dict):
        fail("(top level)", "must be a list of boxes or an object with 'boxes'")
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        fail(unknown[0], f"unknown field (expected: {', '.join(sorted(_TOP_KEYS))})")
    units = data.get("units", "px")
    if not isinstance(units, str) or not units.strip():
        fail("units", f"must be a non-empty string such as 'px', 'mm', 'cm' or 'm', got {units!r}")
    units = units.strip()
    y_axis = data.get("y_axis", "down" if units == "px" else "up")
    if y_axis not in ("down", "up"):
        fail("y_axis", f"must be 'down' or 'up', got {y_axis!r}")
    raw = data.get("boxes")
    if raw is None:
        fail("boxes", "missing")
    if not isinstance(raw, list) or not raw:
        fail("boxes", "must be a non-empty list of boxes")
    if len(raw) > MAX_BOXES:
        fail("boxes", f"{len(raw)} boxes; at most {MAX_BOXES} are supported")

    boxes, types = [], []
    for i, item in enumerate(raw):
        where = f"boxes[{i}]"
        btype = None
        if isinstance(item, dict):
            extra = sorted(set(item) - _BOX_KEYS)
            if extra:
                fail(f"{where}.{extra[0]}", "unknown field (expected: box, type)")
            if "box" not in item:
                fail(f"{where}.box", "missing")
            coords, btype = item["box"], item.get("type")
            cwhere = f"{where}.box"
        else:
            coords, cwhere = item, where
        if (
            not isinstance(coords, list)
            or len(coords) != 4
            or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in coords)
        ):
            fail(cwhere, f"must be a list of four numbers [x0, y0, x1, y1], got {_short(coords)}")
        if not all(math.isfinite(v) for v in coords):
            fail(cwhere, f"coordinates must be finite, got {coords}")
        x0, y0, x1, y1 = (float(v) for v in coords)
        if x0 == x1 or y0 == y1:
            fail(cwhere, f"box has zero width or height: {coords}")
        if btype is not None:
            if not isinstance(btype, str):
                fail(f"{where}.type", f"must be a block type name, got {btype!r}")
            if btype not in library:
                fail(f"{where}.type", f"no block type {btype!r} in library {library.name!r} "
                     f"(have: {', '.join(library.names)})")
        boxes.append([min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)])
        types.append(btype)

    b = np.array(boxes, float)
    if y_axis == "up":
        top = b[:, 3].max()
        b = np.column_stack([b[:, 0], top - b[:, 3], b[:, 2], top - b[:, 1]])
    prior = (UNIT_M[units], METRIC_PRIOR_SIGMA) if units in UNIT_M else None
    return VectorSketch(b, types, units, prior)


def _short(value: Any) -> str:
    text = json.dumps(value) if not isinstance(value, str) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."
