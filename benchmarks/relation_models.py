"""Raw samples of each single-relation diffusion model (before any refinement): how often they satisfy
their relation, by its classifier, on held-out geometries (structures not seen in training).

    python benchmarks/relation_models.py [--datasets out/datasets] [--weights DIR] [--n 500] [--levels 100]

Target: >= 95 % for every relation. Each model samples at its calibrated temperature (``stackitup
calibrate``, picked on the validation half of the held-out structures) and is measured on the test half;
``--temperature`` samples every model at one temperature instead. Two more columns split the test
examples by whether they satisfy their relation with the training margin themselves (``margin.robust``:
the filter that keeps knife-edge positives out of training): their share, and the models' rate on them.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from stackitup_drake.diffusion.evaluate import held_out_satisfaction
from stackitup_drake.diffusion.sampler import RelationModels
from stackitup_drake.relations import ALL_RELATIONS
from stackitup_drake.synth.datasets import RelationDataset


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--datasets", type=Path, default=Path("out/datasets"))
    ap.add_argument("--weights", type=Path, help="weights folder (default: the package's)")
    ap.add_argument("--n", type=int, default=500, help="held-out examples per relation")
    ap.add_argument("--levels", type=int, default=100, help="sampling steps")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--relations", nargs="+", metavar="RELATION", help="only these (default: all 34)")
    ap.add_argument("--temperature", type=float, help="sample every model at this temperature (default: calibrated)")
    args = ap.parse_args()
    torch.set_num_threads(2)
    models = RelationModels(args.weights)
    rates, robust = {}, {}
    print(f"{'relation':<36}{'model':>12}{'temp.':>6}{'test examples':>14}{'satisfied':>10}{'robust share':>14}"
          f"{'on robust':>11}{'seconds':>9}")
    for rel in args.relations or ALL_RELATIONS:
        if rel not in models:
            print(f"{rel:<36}{'(no weights)':>12}")
            continue
        start = time.perf_counter()
        model = models[rel]
        temperature = models.temperature(rel) if args.temperature is None else args.temperature
        res = held_out_satisfaction(model, RelationDataset.load(args.datasets / f"{rel}.npz"), args.n, args.seed,
                                    args.levels, temperature)
        rates[rel] = res.satisfied
        robust[rel] = res.satisfied_on_robust
        print(f"{rel:<36}{model.spec.backbone:>12}{temperature:>6.1f}{res.examples:>14}{res.satisfied:>10.1%}"
              f"{res.robust_share:>14.0%}{res.satisfied_on_robust:>11.1%}{time.perf_counter() - start:>9.1f}",
              flush=True)
    if rates:
        below = [r for r, v in rates.items() if v < 0.95]
        print(f"\n{len(rates)} models; mean {sum(rates.values()) / len(rates):.1%}; min {min(rates.values()):.1%}; "
              f"below 95 %: {', '.join(below) or 'none'}")
        below = [r for r, v in robust.items() if v < 0.95]
        print(f"on the robust held-out examples: mean {np.nanmean(list(robust.values())):.1%}; "
              f"below 95 %: {', '.join(below) or 'none'}")


if __name__ == "__main__":
    main()
