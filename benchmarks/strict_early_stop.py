"""Does the strict check's early stop keep the full run's verdict? (stability.sim, SimSettings.certain_stop)

Every structure is simulated twice with the strict settings: the whole 3 s (certain_stop off) and as
`build` runs it (stopped once "it stands" is certain). Printed: how many verdicts, falling lists and
excursions agree, how often and when the run stopped, and the CPU time of both.

    python benchmarks/strict_early_stop.py --random 80 --seed 7 --structures 'out/build_speed/cold/main/*/structure.json'

Structures: ``--structures`` (a glob of structure.json files, e.g. builds), ``--random N`` (the judge
agreement benchmark's mixed source: towers, walls, bridges and cantilevers, half of them shifted by 2 mm
to 2 cm so that many sit near a knife edge), ``--patterns N`` (its pattern-generator source) and
``--knife-edge`` (a bar on a cube at 0.05-3 mm either side of the simulator's knife edge).
"""

from __future__ import annotations

import argparse
import glob
import json
import multiprocessing
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

sys.path.insert(0, str(Path(__file__).resolve().parent))
import judge_agreement  # noqa: E402  (the agreement benchmark's structure sources)

from stackitup_drake.blocks import Block, BlockLibrary, Structure  # noqa: E402
from stackitup_drake.stability.sim import STRICT_SETTINGS, simulate  # noqa: E402

LIBRARY = BlockLibrary.default()
FULL = replace(STRICT_SETTINGS, certain_stop=False)
KNIFE_EDGE = 23.88e-3  # m: a bar's centre this far from the cube's centre is on the strict check's knife edge


def knife_edge_bars() -> list[tuple[str, Structure]]:
    """The bar of docs/benchmarks.md ("The early stop and the step at a knife edge") either side of its edge."""
    cases = []
    for d in (-3.0, -1.0, -0.5, -0.2, -0.05, 0.05, 0.2, 0.5, 1.0):
        centre = KNIFE_EDGE + d * 1e-3
        cases.append((f"bar {d:+.2f} mm", Structure([Block(0, "cube_l", [0.05] * 3, [0, 0, 0.025]),
                                                     Block(1, "bar", [0.12, 0.03, 0.03], [centre, 0, 0.065])])))
    return cases


def judge(case: tuple[str, Structure]) -> dict:
    name, structure = case
    row = {"name": name, "blocks": len(structure)}
    for label, settings in (("full", FULL), ("early", STRICT_SETTINGS)):
        started = time.process_time()
        result = simulate(structure, LIBRARY, settings, validate=False)
        row[label] = {"stable": result.stable, "falling": result.falling, "cpu": time.process_time() - started,
                      "seconds": result.simulated_seconds, "moved": result.displacement.max(initial=0.0),
                      "turned": result.rotation.max(initial=0.0)}
    return row


def structures(args: argparse.Namespace) -> list[tuple[str, Structure]]:
    cases: list[tuple[str, Structure]] = []
    for path in sorted(glob.glob(args.structures)) if args.structures else []:
        cases.append((path, Structure.from_dict(json.loads(Path(path).read_text()), library=LIBRARY)))
    rng = np.random.default_rng(args.seed)
    for k in range(args.random):
        family, structure = judge_agreement.random_structure(rng, 2, args.most)
        cases.append((f"random {k} {family}", structure))
    for k in range(args.patterns):
        family, structure = judge_agreement.pattern_structure(rng)
        cases.append((f"patterns {k} {family}", structure))
    return cases + (knife_edge_bars() if args.knife_edge else [])


def report(rows: list[dict]) -> None:
    same = [r for r in rows if r["full"]["stable"] == r["early"]["stable"] and r["full"]["falling"] == r["early"]["falling"]]
    stood = [r for r in rows if r["full"]["stable"]]
    stopped = [r for r in rows if r["early"]["seconds"] < FULL.duration - 1e-9]
    print(f"{len(rows)} structures, {sum(r['blocks'] for r in rows)} blocks; {len(stood)} stand in the full strict run")
    print(f"same verdict and falling blocks: {len(same)} of {len(rows)}")
    for r in rows:
        if r not in same:
            print(f"  DIFFERS {r['name']}: full {r['full']['falling']}, early {r['early']['falling']}")
    if stood:
        gap = max(abs(r["full"]["moved"] - r["early"]["moved"]) for r in stood)
        turn = max(abs(r["full"]["turned"] - r["early"]["turned"]) for r in stood)
        print(f"standing structures: largest excursion differs by at most {gap * 1e3:.3f} mm and "
              f"{np.degrees(turn):.3f} degrees between the two runs")
    print(f"stopped early: {len(stopped)} of {len(rows)} ({len(stopped)} of {len(stood)} standing); "
          f"of those, stopped at median {np.median([r['early']['seconds'] for r in stopped]) if stopped else 0:.2f} s, "
          f"max {max((r['early']['seconds'] for r in stopped), default=0):.2f} s")
    full_cpu, early_cpu = (sum(r[k]["cpu"] for r in rows) for k in ("full", "early"))
    ratio = [r["early"]["cpu"] / r["full"]["cpu"] for r in stood if r["full"]["cpu"] > 0]
    print(f"CPU: full {full_cpu:.0f} s, early {early_cpu:.0f} s ({early_cpu / full_cpu:.2f}x); standing structures "
          f"median ratio {np.median(ratio) if ratio else float('nan'):.2f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--structures", help="a glob of structure.json files")
    ap.add_argument("--random", type=int, default=0, help="random structures (judge_agreement's mixed source)")
    ap.add_argument("--patterns", type=int, default=0, help="pattern-generator structures")
    ap.add_argument("--most", type=int, default=9, help="at most this many blocks in a random structure")
    ap.add_argument("--knife-edge", action="store_true", help="a bar either side of its knife edge")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", help="write every row to this JSON file")
    args = ap.parse_args()
    cases = structures(args)
    if not cases:
        ap.error("no structures: give --structures, --random, --patterns or --knife-edge")
    with multiprocessing.Pool(args.workers) as pool:
        rows = list(tqdm(pool.imap(judge, cases), total=len(cases), desc="structures"))
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1, default=float))
    report(rows)


if __name__ == "__main__":
    main()
