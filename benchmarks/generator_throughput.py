"""Throughput of the stable-structure generator: verified structures per second, locally and on Ray.

    python benchmarks/generator_throughput.py [--n 200] [--workers 2] [--seed 0] [--no-ray]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from stackitup_drake import BlockLibrary
from stackitup_drake.synth.datasets import generate_structures


def run(label: str, **kwargs) -> list:
    start = time.perf_counter()
    structures = generate_structures(**kwargs)
    seconds = time.perf_counter() - start
    sizes = np.array([len(s) for s in structures])
    print(
        f"{label:<28s} {len(structures):5d} structures in {seconds:6.1f} s: {len(structures) / seconds:6.2f} /s "
        f"(blocks per structure: mean {sizes.mean():.1f}, min {sizes.min()}, max {sizes.max()})"
    )
    return structures


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-ray", action="store_true", help="skip the local Ray run")
    args = ap.parse_args()
    lib = BlockLibrary.default()
    common = dict(library=lib, n=args.n, seed=args.seed)
    one = run("local, 1 process", workers=1, **common)
    many = run(f"local, {args.workers} processes", workers=args.workers, **common)
    assert [s.to_dict() for s in one] == [s.to_dict() for s in many], "results depend on the worker count"
    if not args.no_ray:
        import ray

        ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
        try:
            on_ray = run(f"local Ray, {args.workers} CPUs", ray_address="auto", **common)
        finally:
            ray.shutdown()
        assert [s.to_dict() for s in one] == [s.to_dict() for s in on_ray], "Ray results differ"
    print("identical structures for every runner: yes")


if __name__ == "__main__":
    main()
