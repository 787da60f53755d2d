"""`stackitup build`: sketch -> relation graph -> iterative grounding with hidden supports -> verdict.

    result = build_from_sketch("my_sketch.png", library, seed=0)
    result.write("out/my_sketch")   # structure.json, pictures, the graph, the iteration log
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable

import numpy as np

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.defaults import CANDIDATES, MAX_ITERATIONS, SEED
from stackitup_drake.io import optional_output, staged_output, write_json_atomic
from stackitup_drake.relations import RelationGraph, graph_from_sketch
from stackitup_drake.sketch import Sketch
from stackitup_drake.viz.detections import detections_image
from stackitup_drake.viz.images import write_png
from stackitup_drake.viz.replay import replay_html
from stackitup_drake.viz.views import beside_sketch, iso_view

if TYPE_CHECKING:  # torch, scipy and Drake are imported by the stages that use them (the grounding, the judge)
    from stackitup_drake.design.loop import GroundingRun, Iteration
    from stackitup_drake.diffusion.sampler import RelationModels
    from stackitup_drake.stability.sim import SimResult

@dataclass
class BuildResult:
    source: Path
    sketch: Sketch
    library: BlockLibrary
    graph0: RelationGraph
    run: GroundingRun
    structure: Structure  # the final structure, blocks resting exactly on their supports
    sim: SimResult  # the final verdict: the strict check's (stability.sim.strict_check; see finish)
    order: list[int] | None  # the robot's assembly order (robot/order.py); None where it has none
    order_problem: str | None  # why there is no order
    seed: int
    hidden_supports: bool
    seconds: float
    warnings: list[str] = field(default_factory=list)  # the optional outputs the last write() could not write

    @property
    def hidden_count(self) -> int:
        return sum(b.hidden for b in self.structure.blocks)

    @property
    def design_warnings(self) -> list[str]:
        """What the design loop gave up to stand: the blocks it left out because they fell in every grounding."""
        if not self.run.left_out:
            return []
        named = ", ".join(f"{b.id} ({'hidden ' if b.hidden else ''}{b.type})" for b in self.run.left_out)
        return [f"left out block(s) {named}: no grounding found where they stand; the rest stands without them"]

    def to_json(self) -> dict:
        """The structure.json document (see the README)."""
        return {
            "sketch": str(self.source),
            "library": self.library.to_dict(),
            "stable": bool(self.sim.stable),
            "stability": round(float(self.sim.stability), 4),
            "blocks": [b.to_dict() for b in self.structure.blocks],
            "left_out": [b.to_dict() for b in self.run.left_out],
            "order": self.order,
            "graph": self.run.graph.to_dict(),
        }

    def snaps(self) -> list[dict]:
        """What the regularisation of the sketch's boxes snapped (sketch/regularise.py), for the log."""
        from stackitup_drake.sketch.regularise import regularised_sketch_boxes

        made: list[dict] = []
        regularised_sketch_boxes(self.sketch, self.library, made)
        return made

    def log(self) -> dict:
        return {
            "sketch": str(self.source),
            "seed": self.seed,
            "hidden_supports": self.hidden_supports,
            "stop_reason": self.run.stop_reason,
            "fast_judge_stable": self.run.stable,
            # the final verdict (structure.json's), by the strict check; the loop's own simulation where it
            # was another one (see finish)
            "simulation": sim_verdict(self.sim),
            **({"loop_simulation": sim_verdict(self.run.sim)}
               if self.run.sim is not None and self.run.sim is not self.sim else {}),
            "order_problem": self.order_problem,
            "sketch_warnings": list(self.sketch.warnings),
            "design_warnings": self.design_warnings,
            "snaps": self.snaps(),
            "seconds": round(self.seconds, 2),
            "warnings": list(self.warnings),
            "iterations": [it.to_dict() for it in self.run.iterations],
        }

    def write(self, out_dir: str | Path, replay: bool = True) -> list[Path]:
        """Write everything atomically into ``out_dir``: structure.json, front_view.png (the sketch beside
        the result's front view), view3d.png and view3d.html (a Meshcat replay of the standing test),
        graph.svg (hidden blocks dashed; graph.dot where Graphviz cannot draw it), iterations.json,
        sketch.json and detections.png. A picture, drawing or replay that fails is left out and named in
        ``warnings`` (and iterations.json); structure.json, sketch.json and iterations.json are always
        written, or the whole write fails."""
        out_dir = Path(out_dir)
        colors = {t.name: t.color for t in self.library}
        image = None if self.sketch.image is None else Path(self.sketch.image)
        warnings: list[str] = []
        with staged_output(out_dir) as stage:
            write_json_atomic(stage / "sketch.json", self.sketch.to_dict())
            sketch_img = None
            with optional_output(stage / "detections.png", warnings):
                sketch_img = detections_image(self.sketch, image, self.library)
                write_png(stage / "detections.png", sketch_img)
            with optional_output(stage / "front_view.png", warnings):
                if sketch_img is None:
                    raise RuntimeError("no picture of the sketch (see detections.png)")
                write_png(stage / "front_view.png", beside_sketch(sketch_img, self.structure, self.library))
            with optional_output(stage / "view3d.png", warnings):
                write_png(stage / "view3d.png", iso_view(self.structure, self.library))
            if replay:  # the strict check's own run, from the poses it sampled (no second simulation)
                with optional_output(stage / "view3d.html", warnings):
                    replay_html(self.structure, self.library, self.sim, stage / "view3d.html")
            with optional_output(stage / "graph.svg", warnings):  # else graph.dot, to render elsewhere
                self.run.graph.write_svg(stage / "graph.svg", colors)
            self.warnings = warnings
            write_json_atomic(stage / "iterations.json", self.log())
            write_json_atomic(stage / "structure.json", self.to_json())  # last: its presence means done
            names = sorted(p.name for p in stage.iterdir())
        return [out_dir / n for n in names]


def settled(structure: Structure) -> Structure:
    """Blocks resting exactly on their highest supports (the simulator's starting poses)."""
    from stackitup_drake.stability.sim import rest_positions

    positions = rest_positions(structure) if len(structure) else []
    return Structure([
        Block(b.id, b.type, b.size, p, b.hidden, b.sketch_box) for b, p in zip(structure.blocks, positions)
    ])


def describe_iteration(step: Iteration) -> str:
    """One progress line for a forward-backward iteration."""
    verdict = "stands" if step.stable else f"blocks {step.falling} fall ({step.judge} judge)"
    added = "; ".join(
        f"hidden {a['kind']} ({', '.join(b['type'] for b in a['blocks'])}) for block {a['for_block']}"
        for a in step.added
    )
    return (f"iteration {step.index}: {len(step.structure)} blocks, {verdict}"
            + (f"; adding {added}" if added else "") + f" ({step.seconds:.1f} s)")


def sim_verdict(sim: SimResult) -> dict:
    """A simulation verdict for iterations.json: which check, the verdict, how far each moved block went."""
    moved = np.flatnonzero((sim.displacement >= sim.settings.move_tol) | (sim.rotation >= sim.settings.turn_tol))
    return {
        "check": "strict" if sim.strict else "normal", "time_step": sim.settings.time_step,
        "duration": sim.settings.duration, "early_stop": sim.settings.early_stop,
        "simulated_seconds": round(float(sim.simulated_seconds), 3),
        "stable": bool(sim.stable), "stability": float(sim.stability), "falling": list(sim.falling),
        "moved": [{"id": int(b), "moved_mm": round(float(sim.displacement[k]) * 1000, 2),
                   "turned_deg": round(float(np.degrees(sim.rotation[k])), 2)} for b, k in zip(sim.falling, moved)],
    }


def finish(run: GroundingRun, sketch: Sketch, library: BlockLibrary,
           say: Callable[[str], None]) -> tuple[Structure, SimResult, list[int] | None, str | None]:
    """The grounded structure with the sketch's boxes on its visible blocks, settled onto its supports,
    its final verdict, and the robot's assembly order (or why it has none).

    The final verdict is always the strict check's (stability.sim.strict_check): the loop's simulation
    verdict where the loop ran the strict check on this structure, else a strict check run here. A
    structure that another simulation found standing but the strict check does not is NOT stable
    (iterations.json keeps both verdicts)."""
    from stackitup_drake.stability.sim import strict_check

    boxes = {b.id: b.box_px for b in sketch.boxes}
    structure = settled(Structure([
        Block(b.id, b.type, b.size, b.position, b.hidden, None if b.hidden else boxes.get(b.id))
        for b in run.structure.blocks
    ]))
    sim = run.sim
    if sim is None or not sim.strict:
        say("checking the result in the strict Drake simulation (0.25 ms step, 3 s) ...")
        sim = strict_check(structure, library, validate=False)
        if run.sim is not None and run.sim.stable and not sim.stable:
            say(f"the loop's simulation found it standing, the strict check does not: blocks {sim.falling} move")
    order, problem = robot_order(structure, library)
    say(f"{'stable' if sim.stable else 'NOT stable'} in the strict simulation: {sim.stability:.0%} of "
        f"{len(structure)} blocks stay ({sum(b.hidden for b in structure.blocks)} hidden)")
    if problem:
        say(f"no assembly order for the robot: {problem}")
    return structure, sim, order, problem


def robot_order(structure: Structure, library: BlockLibrary) -> tuple[list[int] | None, str | None]:
    """The ids in the order the FR3 places them (robot/order.py, with the hand's geometric grasps), or
    None and the reason."""
    from stackitup_drake.robot.order import BuildabilityError, assembly_order

    try:
        steps = assembly_order(structure, library)
    except BuildabilityError as exc:
        return None, exc.detail
    return [structure.blocks[s.index].id for s in steps], None


def build_from_graph(
    source: Path,
    sketch: Sketch,
    graph: RelationGraph,
    library: BlockLibrary,
    *,
    seed: int = SEED,
    hidden_supports: bool = True,
    candidates: int = CANDIDATES,
    max_iterations: int = MAX_ITERATIONS,
    models: RelationModels | None = None,
    progress: Callable[[str], None] | None = None,
) -> BuildResult:
    from stackitup_drake.design.loop import ground_iteratively

    started = time.perf_counter()
    say = progress or (lambda _msg: None)
    run = ground_iteratively(graph, library, models, seed=seed, candidates=candidates,
                             max_iterations=max_iterations, hidden_supports=hidden_supports,
                             progress=lambda step: say(describe_iteration(step)))
    structure, sim, order, problem = finish(run, sketch, library, say)
    return BuildResult(source, sketch, library, graph, run, structure, sim, order, problem, seed,
                       hidden_supports, time.perf_counter() - started)


def build_from_sketch(
    sketch_path: str | Path | None = None,
    library: BlockLibrary | None = None,
    **kwargs,
) -> BuildResult:
    """Read a raster or vector sketch (default: the shipped example) and build it."""
    from stackitup_drake.api import example_sketch_path
    from stackitup_drake.sketch.reader import read_sketch

    library = library or BlockLibrary.default()
    path = example_sketch_path() if sketch_path is None else Path(sketch_path)
    progress = kwargs.get("progress") or (lambda _msg: None)
    sketch = read_sketch(path, library)
    graph = graph_from_sketch(sketch, library)
    progress(f"{path}: {len(sketch.boxes)} blocks, {len(graph.relations)} relations")
    return build_from_graph(path, sketch, graph, library, **kwargs)


__all__ = ["BuildResult", "build_from_graph", "build_from_sketch"]
