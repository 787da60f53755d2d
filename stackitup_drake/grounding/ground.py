"""Grounding a relation graph to 3D poses: composed diffusion sampling, exact refinement, best candidate.

    result = ground_graph(graph, library)            # K candidates, the best one kept
    result.structure, result.satisfaction, result.stable
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stackitup_drake import defaults
from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.grounding.refine import SLACK_WEIGHT, refine
from stackitup_drake.diffusion.sampler import (
    DEFAULT_LANGEVIN_STEPS,
    DEFAULT_LEVELS,
    Instance,
    RelationModels,
    sample_poses,
)
from stackitup_drake.errors import StackitupError
from stackitup_drake.relations import (
    GEOMETRIC_RELATIONS, TABLE, RelationGraph, RelationInstance, pattern_holds, relation_holds,
)
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.synth.generator import WORKSPACE_HI, WORKSPACE_LO, workspace_scale

SKETCH_INIT_LEVEL = 400  # sketch-guided chains start from the sketch's front view noised to this level
FAITHFUL_COM_WEIGHT = 0.5  # per metre of centre of mass outside its supports: less than moving a block 1 m (1)
FAITHFUL_TOLERANCE = 0.01  # m: candidates whose blocks lie this much closer to the sketch count as closer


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


def sketch_displacement(graph: RelationGraph, structure: Structure) -> float:
    """Mean distance (m, in the front view) of the visible blocks' centres from their sketch boxes',
    after the best horizontal shift (the sketch does not say where on the table the structure stands)."""
    by_id = {b.id: b for b in structure.blocks}
    d = []
    for g in graph.blocks:
        if g.box_m is None or g.id not in by_id:
            continue
        x0, z0, x1, z1 = g.box_m
        p = by_id[g.id].position
        d.append([p[0] - (x0 + x1) / 2, p[2] - (z0 + z1) / 2])
    if not d:
        return 0.0
    d = np.array(d)
    d[:, 0] -= np.median(d[:, 0])
    return float(np.mean(np.hypot(d[:, 0], d[:, 1])))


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


def _stack_extent(graph: RelationGraph, sizes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds (lo, hi) a grounding of the graph without a sketch needs at least: as wide and deep as its
    biggest block, as tall as its tallest chain of supports."""
    index = {b.id: k for k, b in enumerate(graph.blocks)}
    supports: dict[int, set[int]] = {k: set() for k in range(len(sizes))}
    for r in graph.relations:
        if r.is_pattern:
            for t in r.top:
                supports[index[t]] |= {index[b] for b in r.base}
        elif GEOMETRIC_RELATIONS[r.type].refine.rests and TABLE not in r.args:
            supports[index[r.args[0]]].add(index[r.args[1]])
    top = sizes[:, 2].copy()
    for _ in range(len(sizes)):  # longest path; a cycle (a contradictory graph) stops after N rounds
        top = np.array([sizes[k, 2] + max((top[j] for j in supports[k]), default=0.0) for k in range(len(sizes))])
    half = sizes[:, :2].max(axis=0) / 2
    return np.array([-half[0], -half[1], 0.0]), np.array([half[0], half[1], top.max()])


def ground_graph(
    graph: RelationGraph,
    library: BlockLibrary,
    models: RelationModels | None = None,
    candidates: int = defaults.CANDIDATES,
    seed: int = 0,
    levels: int = DEFAULT_LEVELS,
    langevin_steps: int = DEFAULT_LANGEVIN_STEPS,
    use_sketch: bool = True,
    faithful: bool = False,
    init_m: np.ndarray | None = None,
    init_level: int = SKETCH_INIT_LEVEL,
    com_weight: float | None = None,
) -> GroundingResult:
    """Sample ``candidates`` pose sets for the graph, refine each, and keep the best: stable first, then
    the most relations satisfied.

    ``faithful`` keeps the sketch instead: the refinement only weakly pulls centres of mass over their
    supports, and the best candidate satisfies the most relations, then keeps the visible blocks closest
    to their sketch boxes (within FAITHFUL_TOLERANCE), then stands. An overhang the sketch asks for then
    stays, for hidden supports to fix.

    Chains start from ``init_m`` (N, 3 centroids) noised to ``init_level`` when given, else from the
    sketch's front view when every block has a sketch box and ``use_sketch``, else from pure noise.
    ``com_weight`` (per metre of a centre of mass outside its supports) overrides the refinement's default:
    FAITHFUL_COM_WEIGHT when ``faithful``, else a relation's SLACK_WEIGHT."""
    if not graph.blocks:
        raise StackitupError("the graph has no blocks to ground")
    models = models or RelationModels()
    missing = sorted({r.type for r in graph.relations} - set(models.available()))
    if missing:
        raise StackitupError(
            f"no trained diffusion model for {', '.join(missing)} in {models.dir}; run `stackitup train`"
        )
    sizes = _sizes(graph, library)
    init = init_m if init_m is not None else (_sketch_init(graph, sizes) if use_sketch else None)
    # The models know the build site's scale. Relations and stability patterns are scale-free, so a
    # structure too big for the site is sampled shrunk into it, and refined in a site grown to hold it.
    lo, hi = (init - sizes / 2, init + sizes / 2) if init is not None else _stack_extent(graph, sizes)
    scale = workspace_scale(lo, hi)
    samples = scale * sample_poses(
        models, sizes / scale, _instances(graph), candidates=candidates, levels=levels,
        langevin_steps=langevin_steps, seed=seed, init_m=None if init is None else init / scale,
        init_level=init_level if init is not None else None,
    )
    site = (WORKSPACE_LO * scale, WORKSPACE_HI * scale)
    ids = [b.id for b in graph.blocks]
    floating = {}
    if faithful:  # blocks the sketch shows resting on nothing stay where drawn
        for k, b in enumerate(graph.blocks):
            if b.id in graph.unsupported and b.box_m is not None:
                floating[b.id] = b.box_m[1] + sizes[k, 2] / 2
        # A front view says nothing about depth: the drawn blocks stand in one plane unless the graph's
        # relations say otherwise.
        visible = [k for k, b in enumerate(graph.blocks) if b.box_m is not None and not b.hidden]
        samples[:, visible, 1] = 0.0
    hidden = {b.id for b in graph.blocks if b.hidden}
    drawn_x = {k: (b.box_m[0] + b.box_m[2]) / 2 for k, b in enumerate(graph.blocks)
               if faithful and b.box_m is not None and not b.hidden}
    weight = com_weight if com_weight is not None else (FAITHFUL_COM_WEIGHT if faithful else SLACK_WEIGHT)
    best, report = None, []
    for sample in samples:
        target = None
        if drawn_x:  # faithful: keep the drawn blocks where the sketch has them (x; z follows supports)
            target = sample.copy()
            for k, x in drawn_x.items():
                target[k, 0] = x
        positions = refine(sample, sizes, graph.relations, ids, floating=floating, hidden=hidden,
                           com_weight=weight, target_m=target,
                           workspace=site)
        structure = Structure([
            Block(b.id, b.type, sizes[k], positions[k], hidden=b.hidden) for k, b in enumerate(graph.blocks)
        ])
        sat = relation_satisfaction(structure, graph.relations)
        stable = lp_stability(structure, library, validate=False).stable
        report.append({"satisfaction": sat, "stable": stable})
        if faithful:
            shift = sketch_displacement(graph, structure)
            key = (round(sat, 6), -np.ceil(shift / FAITHFUL_TOLERANCE), stable, -shift)
        else:
            key = (stable, sat)
        if best is None or key > best[0]:
            best = (key, structure, sat, stable)
    _, structure, sat, stable = best
    return GroundingResult(structure, sat, stable, report)
