"""Train the end-to-end diffusion baseline (appendix D of the paper) and save its fp16 weights.

    python scripts/train_e2e_baseline.py                       # the shipped weights
    python scripts/train_e2e_baseline.py --n 200 --steps 50 --out /tmp/e2e.pt   # a quick try

Structures: the first ``--n`` lines of ``--structures`` (default out/datasets/structures.jsonl, written by
``stackitup generate`` with seed 0: the data StackItUp's own models are trained on); when that file is absent,
``--n`` structures from ``StructureGenerator(library).generate(seed * 1_000_003 + i)`` instead (slower, about
10 per second). Each structure's visible blocks are drawn once as a hand-drawn sketch in a random style (see
stackitup_drake.baselines.e2e). Everything is seeded by ``--seed``; one CPU thread.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from stackitup_drake.baselines.e2e import E2EModel, E2ESpec, pack, train_e2e, training_example
from stackitup_drake.blocks import BlockLibrary, Structure

DEFAULT_STRUCTURES = Path("out/datasets/structures.jsonl")


def structures(path: Path | None, n: int, library: BlockLibrary, seed: int) -> tuple[list[Structure], str]:
    if path is not None and path.is_file():
        out = []
        with path.open() as f:
            for line in f:
                if len(out) >= n:
                    break
                out.append(Structure.from_dict(json.loads(line), source=str(path), library=library))
        return out, f"{path} (first {len(out)})"
    from stackitup_drake.synth.generator import StructureGenerator

    gen = StructureGenerator(library)
    return [gen.generate(seed * 1_000_003 + i) for i in range(n)], f"StructureGenerator seeds {seed}*1000003+i, {n}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--structures", type=Path, default=DEFAULT_STRUCTURES)
    ap.add_argument("--library", type=Path, default=None, help="block library JSON (default: the package's)")
    ap.add_argument("--n", type=int, default=2400, help="number of structures (one sketch each)")
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=E2EModel.default_path())
    ap.add_argument("--cache", type=Path, default=None, help="npz of the rendered examples (reused if present)")
    ap.add_argument("--evaluate", type=Path, default=None, metavar="DIR",
                    help="afterwards, build every sketch of DIR/manifest.json with the baseline and print "
                         "resemblance and stability (with --steps 0: evaluate the weights at --out, no training)")
    ap.add_argument("--settle", choices=("drop", "snap"), default="drop", help="settle mode for --evaluate")
    ap.add_argument("--eval-library", type=Path, default=None, help="library for --evaluate (default: DIR/../library.json)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    library = BlockLibrary.resolve(args.library)
    if args.steps == 0:
        if args.evaluate is None:
            ap.error("--steps 0 only makes sense with --evaluate")
        return evaluate(args.evaluate, args.eval_library, E2EModel.load(args.out), args.seed, args.settle)
    started = time.perf_counter()
    if args.cache is not None and args.cache.is_file():
        data = dict(np.load(args.cache))
        source = str(data.pop("source"))
        print(f"{len(data['images'])} examples from {args.cache}")
    else:
        structs, source = structures(args.structures, args.n, library, args.seed)
        rng = np.random.default_rng(args.seed)
        examples = []
        for k, s in enumerate(structs):
            e = training_example(s, library, rng)
            if e is not None:
                examples.append(e)
            if (k + 1) % 500 == 0:
                print(f"rendered {k + 1}/{len(structs)}  {time.perf_counter() - started:.0f} s", flush=True)
        data = pack(examples)
        if args.cache is not None:
            np.savez_compressed(args.cache, source=np.array(source), **data)
    prep = time.perf_counter() - started
    print(f"{len(data['images'])} examples ({source}) in {prep:.0f} s", flush=True)
    model = train_e2e(args.out, data, args.steps, seed=args.seed, spec=E2ESpec(), batch=args.batch, lr=args.lr,
                      meta={"structures": source, "library": library.name, "data_seconds": round(prep, 1)})
    n_params = sum(p.numel() for p in model.net.parameters())
    print(f"saved {args.out} ({args.out.stat().st_size / 1e6:.2f} MB, {n_params} parameters); "
          f"total {time.perf_counter() - started:.0f} s")
    if args.evaluate is not None:
        return evaluate(args.evaluate, args.eval_library, model, args.seed, args.settle)
    return 0


def evaluate(folder: Path, library_path: Path | None, model: E2EModel, seed: int, settle: str = "drop") -> int:
    """Per-sketch and mean resemblance / stability of the baseline on a folder with a manifest."""
    from stackitup_drake.baselines.e2e import build_e2e
    from stackitup_drake.design.evaluate import load_manifest, sketch_resemblance

    library = BlockLibrary.load(library_path or folder.parent / "library.json")
    rows = []
    for entry in load_manifest(folder):
        r = build_e2e(folder / entry["file"], library, seed=seed, model=model, settle_mode=settle)
        rows.append((entry["file"], str(entry.get("note", "")), sketch_resemblance(entry, r), r.sim.stability))
        print(f"{rows[-1][0]:36s} {rows[-1][1]:7s} resemblance {rows[-1][2]:5.2f}  stability {rows[-1][3]:5.2f}  "
              f"{r.seconds:4.1f} s", flush=True)
    res, stab = np.array([r[2] for r in rows]), np.array([r[3] for r in rows])
    print(f"settle {settle}, seed {seed}: mean over {len(rows)} sketches: resemblance {100 * res.mean():.1f} +- {100 * res.std():.1f} %, "
          f"stability {100 * stab.mean():.1f} +- {100 * stab.std():.1f} %, "
          f"fully stable {np.mean([r[3] == 1.0 for r in rows]) * 100:.0f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
