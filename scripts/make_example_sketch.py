"""Render the package's shipped example sketch: a two-pillar bridge with a small cube on top.

Writes stackitup_drake/data/examples/example_sketch.png and example_sketch.json (its intended boxes, as one
entry of a manifest like shared/sketches/dev/manifest.json).  Run from anywhere:

    python scripts/make_example_sketch.py
"""

from __future__ import annotations

from pathlib import Path

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.io import write_json_atomic
from stackitup_drake.sketch.render import render_sketch, save_sketch

EXAMPLES = Path(__file__).resolve().parents[1] / "stackitup_drake" / "data" / "examples"
SEED = 7

# [type, x0, z0, x1, z1] in metres: two columns, a board across them, a small cube on the board
BRIDGE = [
    ["column", -0.08, 0.0, -0.05, 0.10],
    ["column", 0.05, 0.0, 0.08, 0.10],
    ["board", -0.09, 0.10, 0.09, 0.12],
    ["cube_s", -0.015, 0.12, 0.015, 0.15],
]


def main() -> None:
    rendered = render_sketch(BRIDGE, BlockLibrary.default(), style="marker-fill", seed=SEED)
    save_sketch(rendered, EXAMPLES / "example_sketch.png")
    write_json_atomic(EXAMPLES / "example_sketch.json", [rendered.manifest_entry("example_sketch.png", case="bridge")])
    print(f"wrote {EXAMPLES / 'example_sketch.png'} ({rendered.image.shape[1]}x{rendered.image.shape[0]} px)")


if __name__ == "__main__":
    main()
