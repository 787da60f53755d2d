"""Render the package's shipped example sketch: a two-pillar bridge with a small cube on top, and beside
it a tower whose bar overhangs so far that it needs a hidden support the drawing does not show.

Writes stackitup_drake/data/examples/example_sketch.png and example_sketch.json (its intended boxes, as one
entry of a manifest like shared/sketches/dev/manifest.json).  Run from anywhere:

    python scripts/make_example_sketch.py
"""

from __future__ import annotations

from pathlib import Path

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.io import write_json_atomic
from stackitup_drake.synth.sketches import render_sketch, save_sketch

EXAMPLES = Path(__file__).resolve().parents[1] / "stackitup_drake" / "data" / "examples"
SEED = 7

# [type, x0, z0, x1, z1] in metres: two columns, a board across them, a small cube on the board; a tall
# with a bar on it that overhangs to the right (its centre is beyond the tall: it cannot stand alone)
BRIDGE = [
    ["column", -0.13, 0.0, -0.10, 0.10],
    ["column", 0.0, 0.0, 0.03, 0.10],
    ["board", -0.14, 0.10, 0.04, 0.12],
    ["cube_s", -0.065, 0.12, -0.035, 0.15],
    ["tall", 0.08, 0.0, 0.12, 0.15],
    ["bar", 0.08, 0.15, 0.20, 0.18],
]


def main() -> None:
    rendered = render_sketch(BRIDGE, BlockLibrary.default(), style="marker-fill", seed=SEED)
    save_sketch(rendered, EXAMPLES / "example_sketch.png")
    entry = rendered.manifest_entry("example_sketch.png", case="bridge_and_crane", note="hidden")
    write_json_atomic(EXAMPLES / "example_sketch.json", [entry])
    print(f"wrote {EXAMPLES / 'example_sketch.png'} ({rendered.image.shape[1]}x{rendered.image.shape[0]} px)")


if __name__ == "__main__":
    main()
