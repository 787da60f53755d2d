"""Iterative forward-backward grounding (paper, section 4.2): ground G_t, judge it, add hidden supports
where it falls, ground G_{t+1}, until the structure stands or the iterations run out.

Judging: the fast judge first; a structure it finds standing is simulated in Drake (the final word), and
the blocks the simulation sees fall are the ones to repair.
Forward: compose the relation models over G_t and refine (:func:`ground_graph`) *faithfully*: the centre
of mass of an overhanging block is only weakly pulled over its supports, so the visible blocks keep the
sketch's relations and layout instead of sliding into a stable but different arrangement.
Backward: the fast judge names the falling blocks; :class:`SupportSearch` repairs each failure root with
hidden blocks guided by the stability patterns; their relations (found by the classifiers on the repaired
structure) are added to the graph: G_{t+1} = G_t + G_t^hid. The repaired layout seeds the next grounding.

The ablation without hidden-support prediction (``hidden_supports=False``) re-grounds the same graph,
letting blocks move to stand (the relation refinement's full centre-of-mass weight), with a new seed each
iteration.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.design.hidden import SupportSearch
from stackitup_drake.diffusion.sampler import RelationModels
from stackitup_drake.grounding.ground import ground_graph, relation_satisfaction
from stackitup_drake.relations import TABLE, RelationGraph
from stackitup_drake.relations.graph import GraphBlock, graph_from_structure
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.stability.sim import SimResult, simulate

FAITHFUL_INIT_LEVEL = 150  # the first grounding starts from the sketch's layout noised to this level
REGROUND_LEVEL = 50  # the next grounding starts from the repaired layout noised to this diffusion level
MAX_ITERATIONS = 4


@dataclass
class Iteration:
    """One forward-backward step, for the log and the notebooks."""

    index: int
    structure: Structure  # the grounding of G_t
    stable: bool  # by the fast judge
    falling: list[int]
    satisfaction: float  # of the sketch's relations
    judge: str = "fast"  # which judge gave the verdict: "fast" (it falls) or "simulation"
    added: list[dict] = field(default_factory=list)  # hidden blocks added for G_{t+1}
    seconds: float = 0.0

    def to_dict(self) -> dict:
        return {
            "iteration": self.index, "blocks": len(self.structure), "stable": self.stable, "judge": self.judge,
            "falling": self.falling, "sketch_relations_satisfied": round(self.satisfaction, 4),
            "added": self.added, "seconds": round(self.seconds, 3),
        }


@dataclass
class GroundingRun:
    structure: Structure
    graph: RelationGraph  # the final graph, hidden blocks included
    stable: bool  # by the fast judge
    iterations: list[Iteration]
    stop_reason: str
    sim: SimResult | None = None  # the simulation verdict on ``structure`` when the loop ran it


def ground_iteratively(
    graph: RelationGraph,
    library: BlockLibrary,
    models: RelationModels | None = None,
    *,
    seed: int = 0,
    candidates: int = 16,
    max_iterations: int = MAX_ITERATIONS,
    hidden_supports: bool = True,
    progress: Callable[[Iteration], None] | None = None,
) -> GroundingRun:
    models = models or RelationModels()
    sketch_relations = list(graph.relations)
    available = set(models.available())
    iterations: list[Iteration] = []
    init, level = None, (FAITHFUL_INIT_LEVEL if hidden_supports else None)
    next_id = max(b.id for b in graph.blocks) + 1
    for t in range(max_iterations):
        started = time.perf_counter()
        faithful = hidden_supports or t == 0
        grounded = ground_graph(
            graph, library, models, candidates=candidates, seed=seed + t,
            faithful=faithful,
            init_m=init, **({"init_level": level} if level is not None else {}),
        )
        step, sim = _judge(t, grounded.structure, library, sketch_relations)
        iterations.append(step)
        if step.stable:
            step.seconds = time.perf_counter() - started
            _report(progress, step)
            return GroundingRun(step.structure, graph, True, iterations, f"stable after {t + 1} iteration(s)", sim)
        if hidden_supports:
            graph, repaired_init, next_id = backward_step(step, graph, library, next_id, available)
            if repaired_init is not None:
                init, level = repaired_init, REGROUND_LEVEL
        step.seconds = time.perf_counter() - started
        _report(progress, step)
        if hidden_supports and not step.added:
            break  # nothing the patterns suggest makes it stand
    # Last resort: let the blocks move until they stand (the ablation's grounding) on the final graph.
    started = time.perf_counter()
    grounded = ground_graph(graph, library, models, candidates=candidates, seed=seed + max_iterations,
                            **({"init_m": init, "init_level": level} if init is not None else {}))
    step, sim = _judge(len(iterations), grounded.structure, library, sketch_relations)
    step.seconds = time.perf_counter() - started
    iterations.append(step)
    _report(progress, step)
    return last_resort_run(iterations, graph, sim)


def backward_step(step: Iteration, graph: RelationGraph, library: BlockLibrary, next_id: int,
                  available: set[str]) -> tuple[RelationGraph, np.ndarray | None, int]:
    """Repair the blocks ``step`` found falling with hidden supports (recorded in ``step.added``).
    Returns G_{t+1}, the repaired layout to seed its grounding (None when nothing helped) and the next
    free block id."""
    search = SupportSearch(library, next_id)
    repaired, repairs = search.repair_all(step.structure, step.falling)
    if not repairs:
        return graph, None, search.next_id
    step.added = [
        {"for_block": r.target, "kind": r.kind, "blocks": [{"id": b.id, "type": b.type} for b in r.blocks]}
        for r in repairs
    ]
    graph = with_hidden_supports(graph, repaired, available)
    index = {b.id: b for b in repaired.blocks}
    return graph, np.array([index[b.id].position for b in graph.blocks]), search.next_id


def last_resort_run(iterations: list[Iteration], graph: RelationGraph, sim: SimResult | None) -> GroundingRun:
    """The run after the last-resort grounding (the last of ``iterations``, with its simulation verdict
    ``sim``): the iteration with the fewest falling blocks, the earliest among equals."""
    step = iterations[-1]
    best = min(iterations, key=lambda it: len(it.falling))
    reason = ("stable after moving blocks to stand" if step.stable
              else f"not stable after {len(iterations)} iterations")
    return GroundingRun(best.structure, graph, best.stable, iterations, reason, sim if best is step else None)


def _judge(t: int, structure: Structure, library: BlockLibrary, sketch_relations) -> tuple[Iteration, SimResult | None]:
    """The fast judge first; what it finds standing is checked in the Drake simulation (the final word)."""
    verdict = lp_stability(structure, library, validate=False)
    falling, sim = verdict.falling, None
    if verdict.stable:
        sim = simulate(structure, library, validate=False)
        falling = sim.falling
    step = Iteration(t, structure, not falling, falling, relation_satisfaction(structure, sketch_relations),
                     judge="simulation" if sim is not None else "fast")
    return step, sim


def _report(progress, step: Iteration) -> None:
    if progress is not None:
        progress(step)


def with_hidden_supports(graph: RelationGraph, repaired: Structure, available: set[str]) -> RelationGraph:
    """G_t plus the repaired structure's hidden blocks and every relation that involves one of them."""
    known = {b.id for b in graph.blocks}
    hidden = [b for b in repaired.blocks if b.id not in known]
    hidden_ids = {b.id for b in hidden}
    blocks = list(graph.blocks) + [
        GraphBlock(b.id, b.type, [float(v) for v in b.size], None, True) for b in hidden
    ]
    found = graph_from_structure(repaired).relations
    new = [
        r for r in found
        if r.type in available and any(a in hidden_ids for a in r.args if a != TABLE)
    ]
    return RelationGraph(blocks, list(graph.relations) + new, [], [])
