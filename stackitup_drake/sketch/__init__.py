"""Reading sketches: raster images (scans, photos) and vector box lists, into typed front-view boxes."""

from stackitup_drake.sketch.model import Sketch, SketchBox
from stackitup_drake.sketch.reader import read_sketch

__all__ = ["Sketch", "SketchBox", "read_sketch"]
