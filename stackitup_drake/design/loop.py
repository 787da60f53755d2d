"""Iterative forward-backward grounding (paper, section 4.2): ground G_t, judge it, add hidden supports
where it falls, ground G_{t+1}, until the structure stands or the iterations run out.

Judging: the fast judge first; a structure it finds standing is simulated in Drake with the strict final
settings (:func:`~stackitup_drake.stability.sim.strict_check`: 0.25 ms, 3 s, 1 cm and 5 degrees
throughout, stopped early only where it certainly stands), and the blocks that simulation sees move are the ones to repair: what the loop finds standing is
what `build` reports, with no second, stricter verdict to fail afterwards.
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
from dataclasses import dataclass, field, replace
from typing import Callable

import numpy as np

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.contacts import resting_on
from stackitup_drake.design.hidden import SupportSearch
from stackitup_drake.diffusion.sampler import RelationModels
from stackitup_drake.defaults import CANDIDATES, MAX_ITERATIONS, SEED
from stackitup_drake.grounding.ground import GroundingResult, ground_graph, relation_satisfaction
from stackitup_drake.grounding.refine import SLACK_WEIGHT
from stackitup_drake.relations import TABLE, RelationGraph
from stackitup_drake.relations.graph import GraphBlock, graph_from_structure
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.stability.sim import SimResult, strict_check

FAITHFUL_INIT_LEVEL = 150  # the first grounding starts from the sketch's layout noised to this level
REGROUND_LEVEL = 50  # the next grounding starts from the repaired layout noised to this diffusion level
# The last resort is there to stand: a centre of mass outside its supports costs ten times a relation broken
# by as much, so a block the sketch draws off its support's end moves back on (seed 96, sketch 256).
LAST_RESORT_COM_WEIGHT = 10 * SLACK_WEIGHT


@dataclass
class Iteration:
    """One forward-backward step, for the log and the notebooks."""

    index: int
    structure: Structure  # the grounding of G_t
    stable: bool  # by the judge (the fast judge, then the simulation for what it finds standing)
    falling: list[int]
    satisfaction: float  # of the sketch's relations
    judge: str = "fast"  # which judge gave the verdict: "fast" (it falls) or "simulation"
    added: list[dict] = field(default_factory=list)  # hidden blocks added for G_{t+1}
    seconds: float = 0.0
    graph: RelationGraph | None = None  # G_t, which this iteration grounded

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
    stable: bool  # the kept iteration's verdict
    iterations: list[Iteration]
    stop_reason: str
    sim: SimResult | None = None  # the simulation verdict on ``structure`` when the loop ran it
    left_out: list[Block] = field(default_factory=list)  # blocks left out so that the rest stands


@dataclass(frozen=True)
class GroundingRequest:
    """What the grounding of one iteration needs: G_t and how to start the diffusion chains."""

    graph: RelationGraph
    seed: int
    faithful: bool
    init_m: np.ndarray | None = None  # (N, 3) centroids to start from (the repaired layout), else the sketch
    init_level: int | None = None  # the diffusion level they are noised to (None: ground_graph's default)
    iteration: int = 0
    last_resort: bool = False  # the final grounding that lets blocks move until they stand
    bare: bool = False  # the last resort once more, on the sketch's own graph (no hidden blocks), from the sketch


@dataclass(frozen=True)
class Verdict:
    """The stability judge's verdict on one structure: the fast (LP) judge first, the Drake simulation for
    what it finds standing."""

    stable: bool
    falling: list[int]
    judge: str  # "fast" (it falls) or "simulation"
    sim: SimResult | None = None
    seconds: float = 0.0


@dataclass(frozen=True)
class LoopState:
    """Where the forward-backward loop stands: the next grounding to run (G_t inside it), the iterations so
    far and, once the loop is over, its run."""

    request: GroundingRequest | None = None
    sketch_relations: tuple = ()
    sketch_graph: RelationGraph | None = None  # G_0, for the bare last resort
    next_id: int = 0
    iterations: tuple[Iteration, ...] = ()
    run: GroundingRun | None = None  # set when the loop is over


def ground_request(request: GroundingRequest, library: BlockLibrary, models: RelationModels,
                   candidates: int = CANDIDATES) -> GroundingResult:
    """The forward step: ground G_t as the request says."""
    level = {} if request.init_level is None else {"init_level": request.init_level}
    stand = {"com_weight": LAST_RESORT_COM_WEIGHT} if request.last_resort else {}
    return ground_graph(request.graph, library, models, candidates=candidates, seed=request.seed,
                        faithful=request.faithful, init_m=request.init_m, **level, **stand)


def judge(structure: Structure, library: BlockLibrary) -> Verdict:
    """The fast judge first; what it finds standing is checked in the Drake simulation with the strict final
    settings (strict_check), so that the hidden-support search repairs what the final verdict sees move.

    The loop simulates only what the LP finds standing, mostly once per build, and a strict check of the
    result in finish() is then not needed (docs/benchmarks.md, "The strict final check")."""
    start = time.perf_counter()
    fast = lp_stability(structure, library, validate=False)
    if not fast.stable:
        return Verdict(False, list(fast.falling), "fast", None, time.perf_counter() - start)
    sim = strict_check(structure, library, validate=False)
    return Verdict(sim.stable, list(sim.falling), "simulation", sim, time.perf_counter() - start)


@dataclass(frozen=True)
class ForwardBackward:
    """The loop's policy, shared by :func:`ground_iteratively` and the Diagram's HiddenSupportUpdate: which
    grounding comes first, and, given a grounding and its verdict, the next state.

    Seeds: iteration t grounds with ``seed + t``, the last resort with ``seed + max_iterations``. The first
    grounding starts from the sketch noised to FAITHFUL_INIT_LEVEL; a grounding after a repair from the
    repaired layout noised to REGROUND_LEVEL. After ``max_iterations`` (or when no pattern helps) the last
    resort lets blocks move until they stand; where that falls with hidden blocks in its graph, it runs once
    more on the sketch's own graph, from the sketch (seed ``seed + max_iterations + 1``). The run keeps the
    iteration with the fewest falling blocks."""

    library: BlockLibrary
    available: frozenset[str]
    seed: int = SEED
    max_iterations: int = MAX_ITERATIONS
    hidden_supports: bool = True

    def start(self, graph: RelationGraph) -> LoopState:
        if self.max_iterations > 0:
            request = GroundingRequest(graph, self.seed, True, None,
                                       FAITHFUL_INIT_LEVEL if self.hidden_supports else None)
        else:  # no forward-backward iterations: only the last grounding
            request = GroundingRequest(graph, self.seed + self.max_iterations, False, None, None, 0, True)
        next_id = max((b.id for b in graph.blocks), default=-1) + 1
        return LoopState(request, tuple(graph.relations), graph, next_id)

    def advance(self, state: LoopState, structure: Structure, verdict: Verdict, started: float) -> LoopState:
        """Record the grounding of ``state.request`` and its verdict; stop if it stands, else add hidden
        supports where blocks fall and request the grounding of G_{t+1}. ``started`` (time.perf_counter)
        is when this iteration's grounding began, for its time in the log."""
        request = state.request
        t = request.iteration
        step = Iteration(t, structure, not verdict.falling, list(verdict.falling),
                         relation_satisfaction(structure, list(state.sketch_relations)), judge=verdict.judge,
                         graph=request.graph)
        iterations = [*state.iterations, step]
        graph, next_id, new, run = request.graph, state.next_id, None, None
        with_hidden = len(graph.blocks) > len(state.sketch_graph.blocks)
        if request.last_resort and not step.stable and not request.bare and with_hidden:
            # The hidden blocks did not help it stand: the drawn blocks alone, from the sketch, moving to stand.
            new = GroundingRequest(state.sketch_graph, self.seed + self.max_iterations + 1, False, None, None,
                                   t + 1, True, True)
        elif request.last_resort:
            run = last_resort_run(iterations, verdict.sim)
            if not run.stable:
                run = without_falling_blocks(run, fewest_falling(iterations).falling, self.library)
        elif step.stable:
            run = GroundingRun(structure, graph, True, iterations, f"stable after {t + 1} iteration(s)", verdict.sim)
        else:
            init, level = request.init_m, request.init_level
            if self.hidden_supports:
                graph, repaired_init, next_id = backward_step(step, graph, self.library, next_id,
                                                              set(self.available))
                if repaired_init is not None:
                    init, level = repaired_init, REGROUND_LEVEL
            if t + 1 >= self.max_iterations or (self.hidden_supports and not step.added):
                # Last resort: let the blocks move until they stand (the ablation's grounding) on the final graph.
                new = GroundingRequest(graph, self.seed + self.max_iterations, False, init,
                                       level if init is not None else None, t + 1, True)
            else:
                new = GroundingRequest(graph, self.seed + t + 1, self.hidden_supports, init, level, t + 1)
        step.seconds = time.perf_counter() - started
        return replace(state, request=new if run is None else request, next_id=next_id,
                       iterations=tuple(iterations), run=run)


def ground_iteratively(
    graph: RelationGraph,
    library: BlockLibrary,
    models: RelationModels | None = None,
    *,
    seed: int = SEED,
    candidates: int = CANDIDATES,
    max_iterations: int = MAX_ITERATIONS,
    hidden_supports: bool = True,
    progress: Callable[[Iteration], None] | None = None,
) -> GroundingRun:
    models = models or RelationModels()
    policy = ForwardBackward(library, frozenset(models.available()), seed, max_iterations, hidden_supports)
    state = policy.start(graph)
    while state.run is None:
        started = time.perf_counter()
        grounded = ground_request(state.request, library, models, candidates)
        state = policy.advance(state, grounded.structure, judge(grounded.structure, library), started)
        if progress is not None:
            progress(state.iterations[-1])
    return state.run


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


def last_resort_run(iterations: list[Iteration], sim: SimResult | None) -> GroundingRun:
    """The run after the last-resort grounding (the last of ``iterations``, with its simulation verdict
    ``sim``): the iteration with the fewest falling blocks, the earliest among equals, with the graph it
    grounded."""
    step = iterations[-1]
    best = fewest_falling(iterations)
    reason = ("stable after moving blocks to stand" if step.stable
              else f"not stable after {len(iterations)} iterations")
    return GroundingRun(best.structure, best.graph, best.stable, iterations, reason, sim if best is step else None)


def fewest_falling(iterations: list[Iteration]) -> Iteration:
    """The iteration with the fewest falling blocks, the earliest among equals."""
    return min(iterations, key=lambda it: len(it.falling))


def without_falling_blocks(run: GroundingRun, falling: list[int], library: BlockLibrary) -> GroundingRun:
    """When no grounding stands: the run's structure without the blocks that fall (``falling``, by the
    judge). The falling blocks that nothing rests on are left out and the rest judged again, until it
    stands; taking the top ones first leaves in a block that only fell under another's load (seed 100: an
    extra block read from a sloppy sketch tipped off its post, which stood once it was gone)."""
    structure, falling, left_out, sim = run.structure, list(falling), [], None
    while falling:
        lo, hi = structure.lo_hi()
        carrying = set().union(*resting_on(lo, hi))
        tops = {b.id for k, b in enumerate(structure.blocks) if b.id in falling and k not in carrying}
        tops = tops or set(falling)
        left_out += [b for b in structure.blocks if b.id in tops]
        structure = Structure([b for b in structure.blocks if b.id not in tops])
        verdict = judge(structure, library)
        falling, sim = verdict.falling, verdict.sim
    spare = idle_hidden_blocks(structure) if left_out else set()
    if spare:  # hidden blocks that carried only what was left out: gone too, if the rest stands without them
        lighter = Structure([b for b in structure.blocks if b.id not in spare])
        verdict = judge(lighter, library)
        if verdict.stable:
            left_out += [b for b in structure.blocks if b.id in spare]
            structure, sim = lighter, verdict.sim
    ids = [b.id for b in left_out]
    return replace(run, structure=structure, graph=without_blocks(run.graph, set(ids)), stable=True, sim=sim,
                   left_out=left_out, stop_reason=f"{run.stop_reason}; stands without blocks {ids}")


def idle_hidden_blocks(structure: Structure) -> set[int]:
    """Ids of the hidden blocks that carry no visible block, directly or through others."""
    lo, hi = structure.lo_hi()
    below = resting_on(lo, hi)
    carrying: set[int] = set()
    todo = [k for k, b in enumerate(structure.blocks) if not b.hidden]
    while todo:
        for k in below[todo.pop()] - carrying:
            carrying.add(k)
            todo.append(k)
    return {b.id for k, b in enumerate(structure.blocks) if b.hidden and k not in carrying}


def without_blocks(graph: RelationGraph, ids: set[int]) -> RelationGraph:
    """``graph`` without the blocks ``ids`` and every relation that involves one of them."""
    return RelationGraph([b for b in graph.blocks if b.id not in ids],
                         [r for r in graph.relations if not ids.intersection(r.args)],
                         [i for i in graph.unsupported if i not in ids], [])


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
