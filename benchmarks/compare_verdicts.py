"""Compare the simulation verdicts of two verdict caches of benchmarks/judge_agreement.py (--verdicts), on
the structures both hold: for instance the same seed simulated with and without the early stop, or with
two time steps.

    python benchmarks/compare_verdicts.py out/verdicts_full.jsonl out/verdicts_early.jsonl
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def load(path: Path) -> dict[tuple[int, int], dict]:
    rows = {}
    for line in path.read_text().splitlines():
        v = json.loads(line)
        rows[(v["seed"], v["index"])] = v
    return rows


def cpu_per_block(rows: list[dict]) -> str:
    timed = [(v["sim_cpu"], len(v["structure"]["blocks"])) for v in rows if "sim_cpu" in v]
    if not timed:
        return "not recorded"
    return f"{sum(c for c, _ in timed) / sum(n for _, n in timed):.3f} s per block ({len(timed)} structures)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", type=Path)
    ap.add_argument("b", type=Path)
    args = ap.parse_args()
    a, b = load(args.a), load(args.b)
    common = sorted(set(a) & set(b))
    if not common:
        raise SystemExit("no structure is in both caches (same seed and index)")
    changed = [k for k in common if a[k]["structure"] != b[k]["structure"]]
    if changed:
        raise SystemExit(f"{len(changed)} structures differ between the caches (first: seed, index {changed[0]})")
    blocks = sum(len(a[k]["structure"]["blocks"]) for k in common)
    differ = [k for k in common if sorted(a[k]["sim_falling"]) != sorted(b[k]["sim_falling"])]
    blocks_differ = sum(len(set(a[k]["sim_falling"]) ^ set(b[k]["sim_falling"])) for k in common)
    print(f"{len(common)} structures ({blocks} blocks) in both caches")
    print(f"simulation verdicts differ on {len(differ)} structures and {blocks_differ} blocks")
    for k in differ:
        print(f"  seed {k[0]} index {k[1]}: {sorted(a[k]['sim_falling'])} vs {sorted(b[k]['sim_falling'])}")
    for name, rows in ((args.a, a), (args.b, b)):
        step = sorted({rows[k].get("time_step", 1e-3) for k in common})
        print(f"{name}: time step {', '.join(f'{s * 1e3:g} ms' for s in step)}; "
              f"simulation CPU {cpu_per_block([rows[k] for k in common])}")


if __name__ == "__main__":
    main()
