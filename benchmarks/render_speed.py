"""How long the sketch renderer takes per sketch (training and the parser benchmarks render thousands).

    python benchmarks/render_speed.py [--n 40]

Renders a 5-block sketch (side-by-side blocks, a step, a block on hidden supports) in every style and
paper and prints the median and 90th-percentile wall time. Target: a median under 100 ms on one core.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.synth.sketches import PAPERS, STYLES, render_sketch

STEPS = [
    ["block", -0.09, 0.0, -0.03, 0.03],
    ["block", -0.03, 0.0, 0.03, 0.03],
    ["block", 0.03, 0.0, 0.09, 0.03],
    ["bar", -0.06, 0.03, 0.06, 0.06],
    ["cube_s", 0.10, 0.08, 0.13, 0.11],
]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=40, help="sketches rendered")
    args = ap.parse_args()
    library = BlockLibrary.default()
    render_sketch(STEPS, library, seed=0)  # warm-up
    times = []
    for seed in range(args.n):
        start = time.perf_counter()
        render_sketch(STEPS, library, style=STYLES[seed % len(STYLES)], paper=PAPERS[seed % len(PAPERS)], seed=seed)
        times.append(time.perf_counter() - start)
    print(f"{args.n} sketches: median {1000 * np.median(times):.1f} ms, 90th percentile "
          f"{1000 * np.percentile(times, 90):.1f} ms (target: median < 100 ms)")


if __name__ == "__main__":
    main()
