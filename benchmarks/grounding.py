"""Composed grounding of whole relation graphs, three ways, and how its time grows with the graph.

    python benchmarks/grounding.py [--n 200] [--candidates 16] [--seed 0] [--timing-only] [--weights DIR]

Graphs: the full relation graphs (all 34 relation types the classifiers find) of random verified-stable
structures of 5 to 20 blocks from the generator (seeds not used for training: 10_000_000 + k). For each,
K candidates are sampled and the best one kept (stable by the fast judge first, then most relations):

- raw: the composed diffusion samples (annealed ULA), no refinement;
- samples + refinement: the exact refinement applied to those samples (what `stackitup ground` does);
- refinement alone: the same refinement from uniformly random poses in the workspace (no diffusion).

Targets: samples + refinement satisfies >= 95 % of all relations and >= 90 % of the results stand by the
fast judge; grounding a 10-block graph with K = 16 takes <= 3 s. Times for 5, 10, 20 and 40 blocks.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch
from tqdm import tqdm

from stackitup_drake import defaults
from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.grounding.refine import refine
from stackitup_drake.diffusion.sampler import DEFAULT_LANGEVIN_STEPS, DEFAULT_LEVELS, RelationModels, sample_poses
from stackitup_drake.grounding.ground import _instances, ground_graph, relation_satisfaction
from stackitup_drake.relations.graph import graph_from_structure
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.synth.generator import WORKSPACE_HI, WORKSPACE_LO, GeneratorConfig, StructureGenerator

SEED_BASE = 10_000_000


def _best(graph, sizes, library, candidates_positions):
    """(stable, satisfaction, structure) of the best candidate: stable first, then most relations."""
    best = None
    for positions in candidates_positions:
        s = Structure([Block(b.id, b.type, sizes[k], positions[k]) for k, b in enumerate(graph.blocks)])
        sat = relation_satisfaction(s, graph.relations)
        stable = lp_stability(s, library, validate=False).stable
        if best is None or (stable, sat) > best[:2]:
            best = (stable, sat, s)
    return best


def _tally_by_type(tally: dict, graph, structure) -> None:
    """Add each relation instance of ``graph`` to tally[type] = [held, total] for ``structure``."""
    for r in graph.relations:
        held, total = tally.setdefault(r.type, [0, 0])
        tally[r.type] = [held + relation_satisfaction(structure, [r]), total + 1]


def quality(args, library, models) -> None:
    gen = StructureGenerator(library, GeneratorConfig(min_blocks=5, max_blocks=20))
    rows = {"raw composed samples": [], "samples + refinement": [], "refinement alone (random poses)": []}
    rng = np.random.default_rng(args.seed)
    by_type: dict[str, list] = {}
    for k in tqdm(range(args.n), desc="graphs"):
        structure = gen.generate(SEED_BASE + args.seed * 100_000 + k)
        graph = graph_from_structure(structure)
        sizes = np.array([b.size for b in structure.blocks])
        samples = sample_poses(models, sizes, _instances(graph), candidates=args.candidates, seed=k,
                               levels=args.levels, langevin_steps=args.langevin_steps)
        ids = [b.id for b in graph.blocks]
        refined = [refine(s, sizes, graph.relations, ids) for s in samples]
        lo, hi = np.asarray(WORKSPACE_LO), np.asarray(WORKSPACE_HI)
        random = [refine(lo + rng.random((len(sizes), 3)) * (hi - lo), sizes, graph.relations, ids)
                  for _ in range(args.candidates)]
        rows["raw composed samples"].append(_best(graph, sizes, library, samples))
        rows["samples + refinement"].append(_best(graph, sizes, library, refined))
        _tally_by_type(by_type, graph, rows["samples + refinement"][-1][2])
        rows["refinement alone (random poses)"].append(_best(graph, sizes, library, random))
    print(f"\n{args.n} graphs of 5-20 blocks, best of K = {args.candidates} candidates each")
    print(f"{'':34s}{'relations satisfied':>22s}{'stable (fast judge)':>22s}")
    for name, vals in rows.items():
        stable = np.mean([v[0] for v in vals]) * 100
        sat = np.mean([v[1] for v in vals]) * 100
        print(f"{name:34s}{sat:21.1f}%{stable:21.1f}%")
    print("\nsamples + refinement, by relation type (worst first):")
    for rel, (held, total) in sorted(by_type.items(), key=lambda kv: kv[1][0] / kv[1][1]):
        print(f"  {rel:36s}{100 * held / total:6.1f}% of {total}")


def timing(args, library, models) -> None:
    print(f"\ngrounding time (ground_graph, K = {args.candidates}, {args.levels} levels x {args.langevin_steps} "
          f"Langevin steps, refinement and judging included, {torch.get_num_threads()} torch threads)")
    for n in (5, 10, 20, 40):
        gen = StructureGenerator(library, GeneratorConfig(min_blocks=n, max_blocks=n))
        times, sizes, error = [], [], None
        for k in range(4 * args.timing_graphs):  # some seeds give no structure of n blocks: try more
            if len(times) == args.timing_graphs:
                break
            try:
                structure = gen.generate(SEED_BASE + 7_000_000 + 1000 * n + k, n_blocks=n)
            except RuntimeError as exc:  # the workspace holds about 30-40 generator blocks at most
                error = exc
                continue
            graph = graph_from_structure(structure)
            start = time.perf_counter()
            ground_graph(graph, library, models, candidates=args.candidates, seed=k, levels=args.levels,
                         langevin_steps=args.langevin_steps, use_sketch=False)
            times.append(time.perf_counter() - start)
            sizes.append(len(structure))
        if not times:
            print(f"  {n:3d} blocks: no structure ({error})")
            continue
        print(f"  {n:3d} blocks ({len(times)} graphs, got {np.mean(sizes):.1f}): median {np.median(times):.2f} s, "
              f"max {max(times):.2f} s")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=200)
    ap.add_argument("--candidates", type=int, default=defaults.CANDIDATES)
    ap.add_argument("--levels", type=int, default=DEFAULT_LEVELS)
    ap.add_argument("--langevin-steps", type=int, default=DEFAULT_LANGEVIN_STEPS)
    ap.add_argument("--timing-graphs", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=defaults.SAMPLING_THREADS,
                    help="torch threads (default: as `stackitup ground`)")
    ap.add_argument("--timing-only", action="store_true")
    ap.add_argument("--weights", help="trained models folder (default: the package's)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    library = BlockLibrary.default()
    models = RelationModels(args.weights)
    if not args.timing_only:
        quality(args, library, models)
    timing(args, library, models)


if __name__ == "__main__":
    main()
