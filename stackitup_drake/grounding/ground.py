"""Grounding a relation graph to 3D poses: composed diffusion sampling, exact refinement, best candidate.

    result = ground_graph(graph, library)            # K candidates, the best one kept
    result.structure, result.satisfaction, result.stable
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.diffusion.refine import refine
from stackitup_drake.diffusion.sampler import Instance, RelationModels, sample_poses
from stackitup_drake.errors import StackitupError
from stackitup_drake.relations import TABLE, RelationGraph, RelationInstance, pattern_holds, relation_holds
from stackitup_drake.stability.lp import lp_stability

SKETCH_INIT_LEVEL = 400  # sketch-guided chains start from the sketch's front view noised to this level


@dataclass
class GroundingResult:
    structure: Structure
    satisfaction: float  # fraction of the graph's relations that hold
    stable: bool  # by the fast (LP) judge
    candidates: list[dict]  # per candidate: satisfaction, stable


def relation_satisfaction(structure: Structure, relations: list[RelationInstance]) -> float:
    """Fraction of ``relations`` that hold among the structure's blocks (by their classifiers)."""
    if not relations:
        return 1.0
    index = {b.id: k for k, b in enumerate(structure.blocks)}
    lo, hi = structure.lo_hi()
    held = 0
    for r in relations:
        if r.is_pattern:
            held += pattern_holds(r.type, lo, hi, [index[b] for b in r.base], [index[t] for t in r.top])
        else:
            rows = [index[a] for a in r.args if a != TABLE]
            held += relation_holds(r.type, lo[rows], hi[rows])
    return held / len(relations)


def _instances(graph: RelationGraph) -> list[Instance]:
    index = {b.id: k for k, b in enumerate(graph.blocks)}
    out = []
    for r in graph.relations:
        blocks = tuple(index[a] for a in r.args if a != TABLE)
        tiers = tuple(1 if a in r.base else 2 for a in r.args) if r.is_pattern else ()
        out.append(Instance(r.type, blocks, tiers))
    return out


def _sizes(graph: RelationGraph, library: BlockLibrary) -> np.ndarray:
    sizes = []
    for b in graph.blocks:
        if b.size is not None:
            sizes.append(b.size)
        elif b.type in library:
            sizes.append(library[b.type].size)
        else:
            raise StackitupError(f"block {b.id}: type {b.type!r} is not in library {library.name!r}")
    return np.array(sizes, dtype=float)


def _sketch_init(graph: RelationGraph, sizes: np.ndarray) -> np.ndarray | None:
    """Centroids read off the sketch's front view (y = 0), or None if the graph has no sketch boxes."""
    if any(b.box_m is None for b in graph.blocks):
        return None
    init = np.zeros((len(graph.blocks), 3))
    for k, b in enumerate(graph.blocks):
        x0, z0, x1, z1 = b.box_m
        init[k] = [(x0 + x1) / 2, 0.0, z0 + sizes[k, 2] / 2]
    return init


def ground_graph(
    graph: RelationGraph,
    library: BlockLibrary,
    models: RelationModels | None = None,
    candidates: int = 16,
    seed: int = 0,
    levels: int = 40,
    langevin_steps: int = 3,
    use_sketch: bool = True,
) -> GroundingResult:
    """Sample ``candidates`` pose sets for the graph, refine each, and keep the best (stable first, then
    the most relations satisfied)."""
    if not graph.blocks:
        raise StackitupError("the graph has no blocks to ground")
    models = models or RelationModels()
    missing = sorted({r.type for r in graph.relations} - set(models.available()))
    if missing:
        raise StackitupError(
            f"no trained diffusion model for {', '.join(missing)} in {models.dir}; run `stackitup train`"
        )
    sizes = _sizes(graph, library)
    init = _sketch_init(graph, sizes) if use_sketch else None
    samples = sample_poses(
        models, sizes, _instances(graph), candidates=candidates, levels=levels, langevin_steps=langevin_steps,
        seed=seed, init_m=init, init_level=SKETCH_INIT_LEVEL if init is not None else None,
    )
    ids = [b.id for b in graph.blocks]
    best, report = None, []
    for sample in samples:
        positions = refine(sample, sizes, graph.relations, ids)
        structure = Structure([
            Block(b.id, b.type, sizes[k], positions[k], hidden=b.hidden) for k, b in enumerate(graph.blocks)
        ])
        sat = relation_satisfaction(structure, graph.relations)
        stable = lp_stability(structure, library, validate=False).stable
        report.append({"satisfaction": sat, "stable": stable})
        key = (stable, sat)
        if best is None or key > best[0]:
            best = (key, structure)
    (stable, sat), structure = best
    return GroundingResult(structure, sat, stable, report)
