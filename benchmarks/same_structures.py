"""Does a change leave the built structures as they were? Builds the shipped example and every sketch of a
folder with a manifest (seed 0 by default) and writes each structure.json document to DIR; given
``--against OLD_DIR`` it compares the two sets field by field and prints what differs.

    python benchmarks/same_structures.py --out out/same/before           # on the old commit
    python benchmarks/same_structures.py --out out/same/after --against out/same/before

The comparison ignores the "sketch" field (the path the sketch was read from).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

FIELDS = ("stable", "stability", "blocks", "order", "graph", "library")


def build_all(folder: Path | None, out: Path, seed: int) -> None:
    from stackitup_drake import api

    sketches: list[tuple[str, Path | None]] = [("example", None)]
    if folder is not None:
        manifest = json.loads((folder / "manifest.json").read_text())
        sketches += [(Path(m["file"]).stem, folder / m["file"]) for m in manifest]
    out.mkdir(parents=True, exist_ok=True)
    for name, path in sketches:
        started = time.perf_counter()
        result = api.build(path, seed=seed)
        doc = result.to_json()
        doc.pop("sketch", None)
        (out / f"{name}.json").write_text(json.dumps(doc, indent=1, sort_keys=True))
        print(f"{name}: {len(result.structure)} blocks, stable {result.sim.stable}, "
              f"{time.perf_counter() - started:.1f} s", flush=True)


def compare(new: Path, old: Path) -> int:
    names = sorted(p.stem for p in old.glob("*.json"))
    differing: dict[str, list[str]] = {}
    for name in names:
        if not (new / f"{name}.json").exists():
            differing.setdefault("missing", []).append(name)
            continue
        a = json.loads((old / f"{name}.json").read_text())
        b = json.loads((new / f"{name}.json").read_text())
        for field in FIELDS:
            if a.get(field) != b.get(field):
                differing.setdefault(field, []).append(name)
    print(f"{len(names)} structures compared")
    for field in ("missing", *FIELDS):
        if field in differing:
            print(f"  {field} differs in {len(differing[field])}: {', '.join(differing[field])}")
        else:
            print(f"  {field}: identical in all")
    return 1 if differing else 0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sketches", type=Path, default=Path("../shared/sketches/dev"),
                    help="a folder with manifest.json (default ../shared/sketches/dev; 'none' for the example only)")
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--against", type=Path, help="a folder this script wrote earlier: compare with it")
    ap.add_argument("--compare-only", action="store_true", help="compare --out with --against, build nothing")
    args = ap.parse_args()
    if not args.compare_only:
        folder = None if str(args.sketches) == "none" or not args.sketches.exists() else args.sketches
        build_all(folder, args.out, args.seed)
    return compare(args.out, args.against) if args.against else 0


if __name__ == "__main__":
    raise SystemExit(main())
