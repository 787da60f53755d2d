"""Does the strict check's early stop keep the full run's verdict? (stability.sim, SimSettings.certain_stop)

Every structure is simulated twice with the strict settings: the whole 3 s (certain_stop off) and as
`build` runs it (stopped once "it stands" is certain). Printed: how many verdicts, falling lists and
excursions agree, how often and when the run stopped, and the CPU time of both.

    python benchmarks/strict_early_stop.py --random 80 --seed 7 --structures 'out/build_speed/cold/main/*/structure.json'
    python benchmarks/strict_early_stop.py --replay --random 60 --seed 11 --patterns 20 --knife-edge

``--replay`` simulates each structure once, the whole 3 s with the strict settings, and replays the recorded
poses (every check_interval, SimResult.trace) through the stop test (stability.sim.RestWatch) under several
choices of when the certain stop may first look (certain_after), over what window (settle_window) and how
still a block must be in it (settle_move): for each, how many verdicts it would change and when it would stop.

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
from stackitup_drake.stability.lp import lp_stability  # noqa: E402
from stackitup_drake.stability.sim import STRICT_SETTINGS, RestWatch, simulate  # noqa: E402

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


# (certain_after s, settle_window s, settle_move m): the certain stop's first look, its window, and how far a
# block may move within the window and count as at rest. The same distance over a shorter window admits a
# faster creep, which the stop's creep bound (RestWatch.certainly_within) then weighs over what is left of
# the run; the distance scaled with the window instead fails blocks that rock by a tenth of a millimetre.
STOP_RULES = [(0.5, 0.3, 2e-4), (0.3, 0.2, 2e-4), (0.2, 0.15, 2e-4), (0.2, 0.15, 1e-4), (0.2, 0.1, 2e-4),
              (0.15, 0.1, 2e-4), (0.1, 0.05, 2e-4)]


def rule_settings(after: float, window: float, move: float):
    return replace(STRICT_SETTINGS, certain_after=after, settle_window=window, settle_move=move)


def rule_name(after: float, window: float, move: float) -> str:
    return f"{after} s / {window} s / {move * 1e3:g} mm"


def record(case: tuple[str, Structure]) -> dict:
    """The whole strict run of one structure, its verdict, whether the certain stop may apply (the LP's
    margin), and the time at which each stop rule would have stopped it (None: it runs to the end)."""
    name, structure = case
    started = time.process_time()
    full = simulate(structure, LIBRARY, FULL, validate=False)
    cpu = time.process_time() - started
    s = STRICT_SETTINGS
    certain = lp_stability(structure, LIBRARY, density=s.density, modulus=s.hydroelastic_modulus,
                           friction=s.friction, margin=s.certain_margin, validate=False).stable
    stops = {}
    for rule in STOP_RULES:
        watch = RestWatch(rule_settings(*rule), full.trace[0][1], full.trace[0][2])
        stops[rule_name(*rule)] = next(
            (t for t, position, rotation in full.trace[1:] if watch.at_rest(t, position, rotation) and certain), None)
    return {"name": name, "blocks": len(structure), "stable": full.stable, "falling": full.falling, "cpu": cpu,
            "certain": certain, "stops": stops}


def replay_report(rows: list[dict]) -> None:
    stood = [r for r in rows if r["stable"]]
    fell_certain = [r for r in rows if not r["stable"] and r["certain"]]
    print(f"{len(rows)} structures, {sum(r['blocks'] for r in rows)} blocks; {len(stood)} stand in the full strict run; "
          f"the LP margin allows the certain stop on {sum(r['certain'] for r in rows)} "
          f"({len(fell_certain)} of them fall in the full run)")
    cpu = sum(r["cpu"] for r in rows)
    print(f"{'first look / window / at rest':>30s} {'verdicts changed':>17s} {'stopped':>8s} {'median stop':>12s} "
          f"{'CPU of the standing runs':>25s}")
    for rule in STOP_RULES:
        key = rule_name(*rule)
        changed = [r["name"] for r in rows if r["stops"][key] is not None and not r["stable"]]
        stopped = [r["stops"][key] for r in rows if r["stops"][key] is not None]
        share = sum(r["cpu"] * (r["stops"][key] or FULL.duration) / FULL.duration for r in stood) / max(
            sum(r["cpu"] for r in stood), 1e-9)
        print(f"{key:>30s} {len(changed):>17d} {len(stopped):>8d} {np.median(stopped) if stopped else float('nan'):>11.2f}s "
              f"{share:>24.2f}x" + (f"  CHANGED: {changed}" if changed else ""))
    print(f"CPU of the full runs: {cpu:.0f} s")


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
    ap.add_argument("--replay", action="store_true", help="one full run each, replayed through several stop rules")
    args = ap.parse_args()
    cases = structures(args)
    if not cases:
        ap.error("no structures: give --structures, --random, --patterns or --knife-edge")
    with multiprocessing.Pool(args.workers) as pool:
        rows = list(tqdm(pool.imap(record if args.replay else judge, cases), total=len(cases), desc="structures"))
    if args.out:
        Path(args.out).write_text(json.dumps(rows, indent=1, default=float))
    (replay_report if args.replay else report)(rows)


if __name__ == "__main__":
    main()
