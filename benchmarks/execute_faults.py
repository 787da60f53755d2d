"""Simulated FR3 builds with injected disturbances: does the closed-loop PickAndPlace recover?

Every structure is planned as usual, then built with all three disturbances of issue 26 at once
(robot/faults.py): each block starts ``--offset`` (5 mm) from where the plan picks it, turned by
``--yaw`` (5 degrees) either way; the finger pads' friction scaled by ``--friction`` (0.5); and once the
first block that stands on the table and can slide there is placed (not a column or a tall block:
stopping, those tip over; not a block on others: it would be shoved off them), a shove of
``--push`` (2) times its sliding friction for 0.1 s (1-3 cm for a 5 cm cube). Success is `execute`'s: every block
within 5 mm and 3 degrees of its goal, the structure standing, no collision, no block given up. Reported:
the success rate, the re-plans (and how many followed a failed check) and every failure with its block
and reason; with ``--open-loop-too`` also the open-loop PlanFollower on the same disturbances.

Structures: the generator's (seeds from --seed, --min-blocks to --max-blocks) and the three hand-made ones
of benchmarks/execute_synthetic.py. Unbuildable structures (no plan) are reported and left out.

    python benchmarks/execute_faults.py --structures 20 --workers 2 [--open-loop-too]
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from execute_synthetic import hand_made

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.robot.faults import Faults


def run_case(args: tuple[str, dict, dict, bool]) -> dict:
    from stackitup_drake.robot.execute import simulate_plan
    from stackitup_drake.robot.order import BuildabilityError
    from stackitup_drake.robot.planner import Planner
    from stackitup_drake.robot.scenario import load_scenario

    name, structure_doc, faults_doc, closed_loop = args
    library = BlockLibrary.default()
    structure = Structure.from_dict(structure_doc, library=library)
    scenario = load_scenario()
    try:
        plan = Planner(scenario, library, seed=0).plan(structure)
    except BuildabilityError as exc:
        return {"name": name, "blocks": len(structure), "unbuildable": str(exc)}
    faults = Faults(**faults_doc)
    start = time.perf_counter()
    result, _ = simulate_plan(plan, scenario, library, progress=False, closed_loop=closed_loop, faults=faults)
    return {"name": name, "blocks": len(structure), "closed_loop": closed_loop, "success": result.success,
            "pushed_block": faults.pushed_block(plan),
            "worst_mm": round(max(b["position_error_m"] for b in result.blocks) * 1000, 2),
            "worst_deg": round(max(b["angle_error_deg"] for b in result.blocks), 2),
            "standing": result.final_stability, "collisions": len(result.collisions),
            "replans": result.replans, "failures": result.failures, "sim_s": round(result.sim_time_s, 1),
            "wall_s": round(time.perf_counter() - start, 1),
            "off_goal": [b["id"] for b in result.blocks if b["position_error_m"] > 0.005 or b["angle_error_deg"] > 3]}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--structures", type=int, default=20, help="generator structures (plus 3 hand-made)")
    ap.add_argument("--min-blocks", type=int, default=2)
    ap.add_argument("--max-blocks", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--offset", type=float, default=0.005, help="m (default 0.005)")
    ap.add_argument("--yaw", type=float, default=5.0, help="degrees (default 5)")
    ap.add_argument("--friction", type=float, default=0.5, help="finger friction scale (default 0.5)")
    ap.add_argument("--push", type=float, default=2.0,
                    help="the shove on the first placed block, in multiples of its sliding friction (default 2)")
    ap.add_argument("--open-loop-too", action="store_true", help="also the open-loop PlanFollower")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=Path("out/execute_faults"))
    args = ap.parse_args()

    from stackitup_drake.synth.generator import GeneratorConfig, StructureGenerator

    library = BlockLibrary.default()
    generator = StructureGenerator(library, GeneratorConfig(min_blocks=args.min_blocks, max_blocks=args.max_blocks))
    cases = dict(hand_made(library))
    seed = args.seed
    while len(cases) < 3 + args.structures:
        structure = generator.generate(seed)
        if args.min_blocks <= len(structure) <= args.max_blocks:
            cases[f"generator seed {seed}"] = structure
        seed += 1
    jobs = []
    for k, (name, structure) in enumerate(cases.items()):
        faults = {"supply_offset": args.offset, "supply_yaw_deg": args.yaw, "finger_friction": args.friction,
                  "push": args.push, "seed": k}
        for closed in ([True, False] if args.open_loop_too else [True]):
            jobs.append((name, structure.to_dict(), faults, closed))
    started = time.perf_counter()
    rows = []
    with mp.get_context("spawn").Pool(args.workers, maxtasksperchild=1) as pool:
        for row in pool.imap(run_case, jobs):
            rows.append(row)
            if "unbuildable" in row:
                print(f"{row['name']} ({row['blocks']} blocks): UNBUILDABLE: {row['unbuildable']}", flush=True)
                continue
            kind = "closed" if row["closed_loop"] else "open  "
            failed = sum(1 for r in row["replans"] if r["failed_attempts"] > 0)
            shove = "no shove" if row["pushed_block"] is None else f"block {row['pushed_block']} shoved"
            print(f"{row['name']} ({row['blocks']} blocks) {kind}, {shove}: {'success' if row['success'] else 'FAILED'}; "
                  f"{len(row['replans'])} re-plans ({failed} after a failed check); worst {row['worst_mm']} mm "
                  f"{row['worst_deg']} deg; standing {row['standing']:.0%}; {row['collisions']} collisions; "
                  f"{row['sim_s']} sim s in {row['wall_s']} s"
                  + "".join(f"\n    failure: block {f.get('block', f.get('blocks'))}: {f['reason']}" for f in row["failures"])
                  + (f"\n    off goal: {row['off_goal']}" if row["off_goal"] else ""), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "execute_faults.json").write_text(json.dumps({"args": vars(args) | {"out": str(args.out)},
                                                              "rows": rows}, indent=1) + "\n")
    built = [r for r in rows if "unbuildable" not in r]
    print(f"\nstructures: {len(cases)} ({args.structures} generator of {args.min_blocks}-{args.max_blocks} blocks + "
          f"3 hand-made); unbuildable: {len({r['name'] for r in rows if 'unbuildable' in r})}")
    print(f"disturbances: supply {args.offset * 1000:.0f} mm / {args.yaw:.0f} deg, finger friction x{args.friction}, "
          f"a shove of {args.push:g} x its sliding friction on the first placed block")
    for closed in ([True, False] if args.open_loop_too else [True]):
        mine = [r for r in built if r["closed_loop"] == closed]
        if not mine:
            continue
        ok = sum(r["success"] for r in mine)
        replans = sum(len(r["replans"]) for r in mine)
        after_failure = sum(1 for r in mine for p in r["replans"] if p["failed_attempts"] > 0)
        label = "closed loop (PickAndPlace)" if closed else "open loop (PlanFollower)"
        pushed = [r for r in mine if r["pushed_block"] is not None]
        print(f"{label}: {ok} of {len(mine)} built ({ok / len(mine):.1%}); {replans} re-plans, {after_failure} of them "
              f"after a failed check; failures reported: {sum(len(r['failures']) for r in mine)}; shoved: "
              f"{len(pushed)} structures, {sum(r['success'] for r in pushed)} of them built")
    print(f"wall time {time.perf_counter() - started:.0f} s; wrote {args.out / 'execute_faults.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
