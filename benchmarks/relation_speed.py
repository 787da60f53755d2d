"""Time to extract the full relation graph (24 geometric relations + 10 stability patterns) of generated
structures, by size.

    python benchmarks/relation_speed.py [--repeats 20]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from stackitup_drake import BlockLibrary
from stackitup_drake.relations import graph_from_structure
from stackitup_drake.synth.generator import GeneratorConfig, StructureGenerator


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=20)
    args = ap.parse_args()
    lib = BlockLibrary.default()
    print(f"{'blocks':>7}{'structures':>12}{'relations':>11}{'median ms':>11}{'max ms':>9}")
    for lo, hi in ((5, 5), (10, 10), (20, 20), (28, 30)):
        gen = StructureGenerator(lib, GeneratorConfig(min_blocks=lo, max_blocks=hi, max_towers=4))
        times, rels = [], []
        for seed in range(args.repeats):
            s = gen.generate(seed)
            graph_from_structure(s)  # warm caches
            t = time.perf_counter()
            g = graph_from_structure(s)
            times.append(1000 * (time.perf_counter() - t))
            rels.append(len(g.relations))
        print(f"{hi:>7}{args.repeats:>12}{np.mean(rels):>11.0f}{np.median(times):>11.2f}{np.max(times):>9.2f}")
    # a dense 50-block structure: 5 towers of 10
    from stackitup_drake import Block, Structure

    blocks = [Block(10 * i + j, "cube_l", (0.05, 0.05, 0.05), (0.06 * i, 0.0, 0.025 + 0.05 * j))
              for i in range(5) for j in range(10)]
    s = Structure(blocks)
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        g = graph_from_structure(s)
        times.append(1000 * (time.perf_counter() - t))
    print(f"{50:>7}{args.repeats:>12}{len(g.relations):>11}{np.median(times):>11.2f}{np.max(times):>9.2f}  (5 towers of 10)")


if __name__ == "__main__":
    main()
