"""The design half of the pipeline as Drake LeafSystems: sketch -> relation graph -> grounding <-> stability
judge <-> hidden-support update -> the finished structure.

The forward-backward loop of :func:`stackitup_drake.design.loop.ground_iteratively` is carried in the
abstract state of :class:`HiddenSupportUpdate`: its ``request`` output (G_t, the seed, the initial layout)
depends on that state only, so the loop request -> :class:`DiffusionGrounding` -> :class:`StabilityEvaluator`
-> back into the updater is not an algebraic loop. One periodic unrestricted update (every
``STAGE_PERIOD`` s of pipeline time) reads the grounding of G_t and its verdict, records the iteration, and
writes G_{t+1} (the hidden blocks and their relations added) into the state.

Grounding and judging are pure output calculations (cached by Drake on their inputs), evaluated once per
iteration by the updater's event. The stages after the loop latch their result into their own abstract
state the first time their input is there, so the Simulator's clock orders them and a later evaluation of
any port recomputes nothing.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.design.loop import (
    FAITHFUL_INIT_LEVEL,
    MAX_ITERATIONS,
    REGROUND_LEVEL,
    GroundingRun,
    Iteration,
    backward_step,
    last_resort_run,
)
from stackitup_drake.design.pipeline import DEFAULT_CANDIDATES, BuildResult, finish
from stackitup_drake.diffusion.sampler import RelationModels
from stackitup_drake.grounding.ground import GroundingResult, ground_graph, relation_satisfaction
from stackitup_drake.relations import RelationGraph, graph_from_sketch
from stackitup_drake.sketch import Sketch
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.stability.sim import SimResult, simulate

STAGE_PERIOD = 1.0  # s of pipeline time per forward-backward iteration and per later stage
STAGE_OFFSET = 0.5  # s: the k-th update happens at k + 0.5, so AdvanceTo(k) has made k of them


# --- the values on the ports -------------------------------------------------------------------------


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


@dataclass(frozen=True)
class Verdict:
    """The stability judge's verdict on one structure: the fast (LP) judge first, the Drake simulation for
    what it finds standing."""

    stable: bool
    falling: list[int]
    judge: str  # "fast" (it falls) or "simulation"
    sim: SimResult | None = None
    seconds: float = 0.0


@dataclass
class LoopState:
    """The hidden-support updater's abstract state."""

    request: GroundingRequest | None = None
    sketch_relations: list = field(default_factory=list)
    available: frozenset[str] = frozenset()
    next_id: int = 0
    iterations: list[Iteration] = field(default_factory=list)
    run: GroundingRun | None = None  # set when the loop is over


def _abstract(model=None):
    return lambda: AbstractValue.Make(model)


# --- the systems -------------------------------------------------------------------------------------


class SketchToGraph(LeafSystem):
    """sketch_path (str) -> sketch (Sketch: typed boxes) and graph (RelationGraph G0)."""

    def __init__(self, library: BlockLibrary):
        super().__init__()
        self._library = library
        self.DeclareAbstractInputPort("sketch_path", AbstractValue.Make(""))
        after_input = {self.input_port_ticket(self.get_input_port(0).get_index())}
        self._sketch = self.DeclareAbstractOutputPort("sketch", _abstract(), self._calc_sketch,
                                                      prerequisites_of_calc=after_input)
        self.DeclareAbstractOutputPort("graph", _abstract(), self._calc_graph, prerequisites_of_calc=after_input)

    def _calc_sketch(self, context, output) -> None:
        from stackitup_drake.sketch.reader import read_sketch

        output.set_value(read_sketch(Path(self.get_input_port(0).Eval(context)), self._library))

    def _calc_graph(self, context, output) -> None:
        sketch: Sketch = self._sketch.Eval(context)
        output.set_value(graph_from_sketch(sketch, self._library))


class DiffusionGrounding(LeafSystem):
    """request (GroundingRequest) -> grounding (GroundingResult: the best of K refined candidates) and
    structure (Structure: its poses)."""

    def __init__(self, library: BlockLibrary, models: RelationModels | None = None,
                 candidates: int = DEFAULT_CANDIDATES):
        super().__init__()
        self._library = library
        self._models = models or RelationModels()
        self._candidates = candidates
        self.DeclareAbstractInputPort("request", AbstractValue.Make(None))
        after_input = {self.input_port_ticket(self.get_input_port(0).get_index())}
        self._grounding = self.DeclareAbstractOutputPort("grounding", _abstract(), self._calc,
                                                         prerequisites_of_calc=after_input)
        self.DeclareAbstractOutputPort("structure", _abstract(), self._calc_structure,
                                       prerequisites_of_calc=after_input)

    @property
    def models(self) -> RelationModels:
        return self._models

    def _calc(self, context, output) -> None:
        request: GroundingRequest | None = self.get_input_port(0).Eval(context)
        if request is None:
            output.set_value(None)
            return
        level = {} if request.init_level is None else {"init_level": request.init_level}
        output.set_value(ground_graph(
            request.graph, self._library, self._models, candidates=self._candidates, seed=request.seed,
            faithful=request.faithful, init_m=request.init_m, **level,
        ))

    def _calc_structure(self, context, output) -> None:
        grounded: GroundingResult | None = self._grounding.Eval(context)
        output.set_value(None if grounded is None else grounded.structure)


class StabilityEvaluator(LeafSystem):
    """structure (Structure) -> verdict (Verdict: stable, the blocks that fall, which judge said so).

    The fast LP judge first; a structure it finds standing is simulated for 2 s in a MultibodyPlant of the
    blocks on a table (:func:`stackitup_drake.stability.sim.build_scene`), the final word."""

    def __init__(self, library: BlockLibrary):
        super().__init__()
        self._library = library
        self.DeclareAbstractInputPort("structure", AbstractValue.Make(None))
        after_input = {self.input_port_ticket(self.get_input_port(0).get_index())}
        self.DeclareAbstractOutputPort("verdict", _abstract(), self._calc, prerequisites_of_calc=after_input)

    def judge(self, structure: Structure) -> Verdict:
        start = time.perf_counter()
        fast = lp_stability(structure, self._library, validate=False)
        if not fast.stable:
            return Verdict(False, list(fast.falling), "fast", None, time.perf_counter() - start)
        sim = simulate(structure, self._library, validate=False)
        return Verdict(sim.stable, list(sim.falling), "simulation", sim, time.perf_counter() - start)

    def _calc(self, context, output) -> None:
        structure = self.get_input_port(0).Eval(context)
        output.set_value(None if structure is None else self.judge(structure))


class HiddenSupportUpdate(LeafSystem):
    """The backward step, and the loop's memory.

    Inputs: graph0 (G0 from the sketch), grounding (of the current request), verdict (on it).
    State: :class:`LoopState` (G_t inside the current request, the iteration log, the next free block id).
    Outputs: request (GroundingRequest, from the state only), iterations (list[Iteration]), run
    (GroundingRun, None until the loop is over), done (bool).

    At initialisation the request is G0. Every STAGE_PERIOD s: record the iteration; stop if it stands;
    else add hidden supports where the blocks fall (SupportSearch) and request the grounding of G_{t+1}
    from the repaired layout; after ``max_iterations`` (or when no pattern helps) one last grounding lets
    blocks move until they stand, and the run keeps the iteration with the fewest falling blocks."""

    def __init__(self, library: BlockLibrary, available: list[str], *, seed: int = 0,
                 max_iterations: int = MAX_ITERATIONS, hidden_supports: bool = True,
                 progress: Callable[[Iteration], None] | None = None):
        super().__init__()
        self._library = library
        self._available = frozenset(available)
        self._seed = seed
        self._max_iterations = max_iterations
        self._hidden = hidden_supports
        self._progress = progress
        self._graph0 = self.DeclareAbstractInputPort("graph0", AbstractValue.Make(None))
        self._grounding = self.DeclareAbstractInputPort("grounding", AbstractValue.Make(None))
        self._verdict = self.DeclareAbstractInputPort("verdict", AbstractValue.Make(None))
        self._state = self.DeclareAbstractState(AbstractValue.Make(LoopState()))
        from_state = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort("request", _abstract(), lambda c, o: o.set_value(self.loop(c).request),
                                       prerequisites_of_calc=from_state)
        self.DeclareAbstractOutputPort("iterations", _abstract([]),
                                       lambda c, o: o.set_value(list(self.loop(c).iterations)),
                                       prerequisites_of_calc=from_state)
        self.DeclareAbstractOutputPort("run", _abstract(), lambda c, o: o.set_value(self.loop(c).run),
                                       prerequisites_of_calc=from_state)
        self.DeclareAbstractOutputPort("done", _abstract(False),
                                       lambda c, o: o.set_value(self.loop(c).run is not None),
                                       prerequisites_of_calc=from_state)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicUnrestrictedUpdateEvent(STAGE_PERIOD, STAGE_OFFSET, self._step)

    def loop(self, context) -> LoopState:
        return context.get_abstract_state(self._state).get_value()

    def _initialize(self, context, state) -> EventStatus:
        graph: RelationGraph = self._graph0.Eval(context)
        if self._max_iterations > 0:
            request = GroundingRequest(graph, self._seed, True, None, FAITHFUL_INIT_LEVEL if self._hidden else None)
        else:  # no forward-backward iterations: only the last grounding
            request = GroundingRequest(graph, self._seed + self._max_iterations, False, None, None, 0, True)
        state.get_mutable_abstract_state(self._state).set_value(LoopState(
            request, list(graph.relations), self._available, max((b.id for b in graph.blocks), default=-1) + 1, [], None,
        ))
        return EventStatus.Succeeded()

    def _step(self, context, state) -> EventStatus:
        s = self.loop(context)
        if s.run is not None:
            return EventStatus.DidNothing()
        started = time.perf_counter()
        request = s.request
        grounded: GroundingResult = self._grounding.Eval(context)  # the grounding and the judge run here
        verdict: Verdict = self._verdict.Eval(context)
        t = request.iteration
        step = Iteration(t, grounded.structure, not verdict.falling, list(verdict.falling),
                         relation_satisfaction(grounded.structure, s.sketch_relations), judge=verdict.judge)
        iterations = [*s.iterations, step]
        graph, next_id, new = request.graph, s.next_id, None
        if request.last_resort:
            run = last_resort_run(iterations, graph, verdict.sim)
        elif step.stable:
            run = GroundingRun(step.structure, graph, True, iterations, f"stable after {t + 1} iteration(s)",
                               verdict.sim)
        else:
            run = None
            init, level = request.init_m, request.init_level
            if self._hidden:
                graph, repaired_init, next_id = backward_step(step, graph, self._library, next_id, set(s.available))
                if repaired_init is not None:
                    init, level = repaired_init, REGROUND_LEVEL
            if t + 1 >= self._max_iterations or (self._hidden and not step.added):
                # Last resort: let the blocks move until they stand (the ablation's grounding) on the final graph.
                new = GroundingRequest(graph, self._seed + self._max_iterations, False, init,
                                       level if init is not None else None, t + 1, True)
            else:
                new = GroundingRequest(graph, self._seed + t + 1, self._hidden, init, level, t + 1)
        step.seconds = time.perf_counter() - started  # the grounding and the judge ran lazily in here
        if self._progress is not None:
            self._progress(step)
        state.get_mutable_abstract_state(self._state).set_value(
            replace(s, request=new if run is None else request, next_id=next_id, iterations=iterations, run=run)
        )
        return EventStatus.Succeeded()


class StructureFinisher(LeafSystem):
    """sketch_path, sketch, graph0, run -> build (BuildResult, as `stackitup build` makes it) and structure
    (the final Structure, every block resting exactly on its supports, as structure.json records it);
    both None until the run is over.

    Latched into abstract state at the first period after the loop ends: the visible blocks get their
    sketch boxes, the blocks are settled, the result is simulated in Drake (unless the loop already did)
    and ordered for placing."""

    def __init__(self, library: BlockLibrary, *, seed: int = 0, hidden_supports: bool = True,
                 progress: Callable[[str], None] | None = None):
        super().__init__()
        self._library = library
        self._seed = seed
        self._hidden = hidden_supports
        self._progress = progress or (lambda _msg: None)
        self._path = self.DeclareAbstractInputPort("sketch_path", AbstractValue.Make(""))
        self._sketch = self.DeclareAbstractInputPort("sketch", AbstractValue.Make(None))
        self._graph0 = self.DeclareAbstractInputPort("graph0", AbstractValue.Make(None))
        self._run = self.DeclareAbstractInputPort("run", AbstractValue.Make(None))
        self._state = self.DeclareAbstractState(AbstractValue.Make(None))
        from_state = {self.abstract_state_ticket(self._state)}
        self.DeclareAbstractOutputPort("build", _abstract(), lambda c, o: o.set_value(self.result(c)),
                                       prerequisites_of_calc=from_state)
        self.DeclareAbstractOutputPort(
            "structure", _abstract(),
            lambda c, o: o.set_value(None if self.result(c) is None else recorded(self.result(c).structure)),
            prerequisites_of_calc=from_state)
        self.DeclarePeriodicUnrestrictedUpdateEvent(STAGE_PERIOD, STAGE_OFFSET, self._latch)

    def result(self, context) -> BuildResult | None:
        return context.get_abstract_state(self._state).get_value()

    def _latch(self, context, state) -> EventStatus:
        if self.result(context) is not None:
            return EventStatus.DidNothing()
        run: GroundingRun | None = self._run.Eval(context)
        if run is None:
            return EventStatus.DidNothing()
        started = time.perf_counter()
        sketch: Sketch = self._sketch.Eval(context)
        structure, sim, order, self_supporting = finish(run, sketch, self._library, self._progress)
        seconds = sum(it.seconds for it in run.iterations) + time.perf_counter() - started
        result = BuildResult(Path(self._path.Eval(context)), sketch, self._library, self._graph0.Eval(context), run,
                             structure, sim, order, self_supporting, self._seed, self._hidden,
                             seconds)
        state.get_mutable_abstract_state(self._state).set_value(result)
        return EventStatus.Succeeded()


def recorded(structure: Structure) -> Structure:
    """The structure as structure.json records it (positions rounded to the micrometre): what
    `stackitup execute` reads back and builds."""
    return Structure.from_dict(structure.to_dict())
