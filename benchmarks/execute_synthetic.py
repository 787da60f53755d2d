"""Simulated FR3 builds of synthetic structures: success rate, simulation speed, planning time per block.

Structures: the generator's (StructureGenerator, seeds from --seed, only those of at most --max-blocks
blocks) plus hand-made ones (two-pillar bridge, tower of cubes, two bridges side by side). Success = every
block within 5 mm and 3 degrees of its goal, the finished structure standing, no collision (the robot
touching a block but the one it handles, or the carried block touching another before it is set down).
A failure is printed with the blocks off their goal and the first collision. Unbuildable structures (out
of reach, ungraspable, no stable order, no trajectory) are reported with their reason and left out of the
success rate.

    python benchmarks/execute_synthetic.py --structures 30
"""

from __future__ import annotations

import argparse
import collections
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.errors import StackitupError
from stackitup_drake.robot.execute import ANGLE_TOL_DEG, POSITION_TOL, execute_dir
from stackitup_drake.synth.generator import GeneratorConfig, StructureGenerator


def hand_made(library: BlockLibrary) -> dict[str, Structure]:
    def block(i, kind, x, y, z):
        size = library[kind].size
        return Block(i, kind, size, [x, y, z + size[2] / 2])

    return {
        "two-pillar bridge": Structure([
            block(0, "column", -0.05, 0.0, 0.0), block(1, "column", 0.05, 0.0, 0.0), block(2, "bar", 0.0, 0.0, 0.10),
        ]),
        "tower of cubes": Structure([
            block(0, "cube_l", 0.0, -0.05, 0.0), block(1, "cube_l", 0.0, -0.05, 0.05),
            block(2, "cube_s", 0.0, -0.05, 0.10),
        ]),
        "two bridges side by side": Structure([
            block(0, "tall", -0.15, 0.0, 0.0), block(1, "tall", -0.05, 0.0, 0.0), block(2, "board", -0.10, 0.0, 0.15),
            block(3, "cube_l", 0.15, 0.05, 0.0), block(4, "cube_s", 0.15, 0.05, 0.05),
        ]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--structures", type=int, default=30, help="generator structures (plus 3 hand-made)")
    parser.add_argument("--min-blocks", type=int, default=2)
    parser.add_argument("--max-blocks", type=int, default=8)
    parser.add_argument("--no-hand-made", action="store_true", help="leave out the 3 hand-made structures")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, help="keep each run's folder here (default: a temporary folder)")
    parser.add_argument("--builds", type=Path,
                        help="also every structure.json under this folder (e.g. `stackitup evaluate --out` results)")
    args = parser.parse_args()

    library = BlockLibrary.default()
    generator = StructureGenerator(library, GeneratorConfig(min_blocks=args.min_blocks, max_blocks=args.max_blocks))
    cases = {} if args.no_hand_made else {name: (s, library) for name, s in hand_made(library).items()}
    wanted = len(cases) + args.structures
    seed = args.seed
    while len(cases) < wanted:
        structure = generator.generate(seed)
        if args.min_blocks <= len(structure) <= args.max_blocks:
            cases[f"generator seed {seed}"] = (structure, library)
        seed += 1

    if args.builds is not None:
        for path in sorted(args.builds.rglob("structure.json")):
            doc = json.loads(path.read_text())
            lib = BlockLibrary.from_dict(doc["library"], source=str(path)) if "library" in doc else library
            cases[f"build {path.parent.name}"] = (Structure.load(path, lib), lib)  # a build's own library

    root = args.out or Path(tempfile.mkdtemp(prefix="execute-bench-"))
    rows, reasons = [], collections.Counter()
    start = time.perf_counter()
    for k, (name, (structure, case_library)) in enumerate(cases.items(), 1):
        folder = root / f"case{k:02d}"
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "structure.json").write_text(json.dumps(structure.to_dict()))
        try:
            result = execute_dir(folder, case_library, html=False, progress=False)
        except StackitupError as exc:
            reason = str(exc).split("(")[1].split(")")[0] if "(" in str(exc) else "error"
            reasons[reason] += 1
            print(f"[{k:2d}/{len(cases)}] {name}: {len(structure)} blocks: UNBUILDABLE: {exc}", flush=True)
            continue
        worst = max(b["position_error_m"] for b in result.blocks)
        worst_angle = max(b["angle_error_deg"] for b in result.blocks)
        rows.append((result, len(structure)))
        why = ""
        if not result.success:
            off = [b["id"] for b in result.blocks
                   if b["position_error_m"] > POSITION_TOL or b["angle_error_deg"] > ANGLE_TOL_DEG]
            first = result.collisions[0] if result.collisions else None
            why = f" [off goal: blocks {off}" + (
                f"; first collision at {first.time} s: {first.body} - block {first.block_id} ({first.phase})"
                if first else "") + "]"
        print(f"[{k:2d}/{len(cases)}] {name}: {len(structure)} blocks: {'success' if result.success else 'FAILED'}; "
              f"worst error {worst * 1000:.1f} mm {worst_angle:.2f} deg, standing {result.final_stability:.2f}, "
              f"{len(result.collisions)} collisions; sim {result.sim_time_s:.1f} s in {result.wall_time_s:.1f} s "
              f"({result.sim_time_s / result.wall_time_s:.2f}x real time); planning "
              f"{result.planning_time_s / len(structure):.2f} s/block{why}", flush=True)

    n_built = len(rows)
    successes = sum(r.success for r, _ in rows)
    sim = sum(r.sim_time_s for r, _ in rows)
    wall = sum(r.wall_time_s for r, _ in rows)
    per_block = np.concatenate([r.planning_time_per_block_s for r, _ in rows]) if rows else np.zeros(1)
    print()
    print(f"structures: {len(cases)} ({args.structures} from the generator, {args.min_blocks}-{args.max_blocks} blocks"
          + ("" if args.no_hand_made else ", + 3 hand-made")
          + (f", + builds under {args.builds}" if args.builds else "") + ")")
    print(f"buildable (planned): {n_built}; unbuildable: {len(cases) - n_built} ({dict(reasons)})")
    print(f"success rate of buildable: {successes}/{n_built} = {successes / max(n_built, 1):.1%}")
    print(f"simulation speed: {sim:.0f} sim s in {wall:.0f} wall s = {sim / max(wall, 1e-9):.2f}x real time")
    print(f"planning time per block: mean {per_block.mean():.2f} s, median {np.median(per_block):.2f} s, "
          f"max {per_block.max():.2f} s")
    print(f"total wall time {time.perf_counter() - start:.0f} s; runs in {root}")


if __name__ == "__main__":
    main()
