"""Reading sketches: raster images (scans, photos) and vector box lists, into typed front-view boxes."""

from stackitup_drake.sketch.model import Sketch, SketchBox

__all__ = ["Sketch", "SketchBox"]
