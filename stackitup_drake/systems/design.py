"""The design half of the pipeline as Drake LeafSystems: sketch -> relation graph -> grounding <-> stability
judge <-> hidden-support update -> the finished structure.

The forward-backward loop is the one of :func:`stackitup_drake.design.loop.ground_iteratively`: the same
policy (:class:`~stackitup_drake.design.loop.ForwardBackward`), forward step and judge, with the loop's
:class:`~stackitup_drake.design.loop.LoopState` carried in the abstract state of
:class:`HiddenSupportUpdate`: its ``request`` output (G_t, the seed, the initial layout)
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
from pathlib import Path
from typing import Callable

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.defaults import CANDIDATES, MAX_ITERATIONS, SEED
from stackitup_drake.design.loop import (
    ForwardBackward,
    GroundingRequest,
    GroundingRun,
    Iteration,
    LoopState,
    Verdict,
    ground_request,
    judge,
)
from stackitup_drake.design.pipeline import BuildResult, finish
from stackitup_drake.diffusion.sampler import RelationModels
from stackitup_drake.grounding.ground import GroundingResult
from stackitup_drake.relations import graph_from_sketch
from stackitup_drake.sketch import Sketch

STAGE_PERIOD = 1.0  # s of pipeline time per forward-backward iteration and per later stage
STAGE_OFFSET = 0.5  # s: the k-th update happens at k + 0.5, so AdvanceTo(k) has made k of them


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
                 candidates: int = CANDIDATES):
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
        output.set_value(None if request is None else ground_request(request, self._library, self._models,
                                                                     self._candidates))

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

    def _calc(self, context, output) -> None:
        structure = self.get_input_port(0).Eval(context)
        output.set_value(None if structure is None else judge(structure, self._library))


class HiddenSupportUpdate(LeafSystem):
    """The backward step, and the loop's memory: an adapter around :class:`ForwardBackward`.

    Inputs: graph0 (G0 from the sketch), grounding (of the current request), verdict (on it).
    State: :class:`LoopState` (G_t inside the current request, the iteration log, the next free block id).
    Outputs: request (GroundingRequest, from the state only), iterations (list[Iteration]), run
    (GroundingRun, None until the loop is over), done (bool).

    At initialisation the state is the policy's start on G0; every STAGE_PERIOD s, the policy's advance
    over the current grounding and its verdict."""

    def __init__(self, library: BlockLibrary, available: list[str], *, seed: int = SEED,
                 max_iterations: int = MAX_ITERATIONS, hidden_supports: bool = True,
                 progress: Callable[[Iteration], None] | None = None):
        super().__init__()
        self._policy = ForwardBackward(library, frozenset(available), seed, max_iterations, hidden_supports)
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
        state.get_mutable_abstract_state(self._state).set_value(self._policy.start(self._graph0.Eval(context)))
        return EventStatus.Succeeded()

    def _step(self, context, state) -> EventStatus:
        loop = self.loop(context)
        if loop.run is not None:
            return EventStatus.DidNothing()
        started = time.perf_counter()
        grounded: GroundingResult = self._grounding.Eval(context)  # the grounding and the judge run here
        verdict: Verdict = self._verdict.Eval(context)
        loop = self._policy.advance(loop, grounded.structure, verdict, started)
        if self._progress is not None:
            self._progress(loop.iterations[-1])
        state.get_mutable_abstract_state(self._state).set_value(loop)
        return EventStatus.Succeeded()


class StructureFinisher(LeafSystem):
    """sketch_path, sketch, graph0, run -> build (BuildResult, as `stackitup build` makes it) and structure
    (the final Structure, every block resting exactly on its supports, as structure.json records it);
    both None until the run is over.

    Latched into abstract state at the first period after the loop ends: the visible blocks get their
    sketch boxes, the blocks are settled, the result is simulated in Drake (unless the loop already did)
    and ordered for placing."""

    def __init__(self, library: BlockLibrary, *, seed: int = SEED, hidden_supports: bool = True,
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
        structure, sim, order, problem = finish(run, sketch, self._library, self._progress)
        seconds = sum(it.seconds for it in run.iterations) + time.perf_counter() - started
        result = BuildResult(Path(self._path.Eval(context)), sketch, self._library, self._graph0.Eval(context), run,
                             structure, sim, order, problem, self._seed, self._hidden,
                             seconds)
        state.get_mutable_abstract_state(self._state).set_value(result)
        return EventStatus.Succeeded()


def recorded(structure: Structure) -> Structure:
    """The structure as structure.json records it (positions rounded to the micrometre): what
    `stackitup execute` reads back and builds."""
    return Structure.from_dict(structure.to_dict())
