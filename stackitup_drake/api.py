"""The Python API: the same operations as the ``stackitup`` command, returning objects instead of files.

>>> from stackitup_drake import api
>>> result = api.parse()                      # the shipped example sketch, default library
>>> result.sketch.types, result.graph.counts()
>>> result.write("out/example")               # sketch.json, detections.png, graph.json, graph.svg
>>> session = api.Session()                   # keeps the models loaded: later builds are warm
>>> built = session.build(seed=0)             # the example again, as `stackitup build` builds it
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Callable

from stackitup_drake import defaults
from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.io import optional_output, staged_output, write_json_atomic
from stackitup_drake.relations import RelationGraph, graph_from_sketch
from stackitup_drake.sketch import Sketch

EXAMPLE_SKETCH = "example_sketch.png"


def example_sketch_path() -> Path:
    """The example sketch shipped with the package (drawn with the default library)."""
    return Path(str(resources.files("stackitup_drake").joinpath("data", "examples", EXAMPLE_SKETCH)))


@dataclass
class ParseResult:
    """A read sketch, its abstract relation graph G0, and the library used."""

    sketch: Sketch
    graph: RelationGraph
    library: BlockLibrary
    source: Path
    warnings: list[str] = field(default_factory=list)  # the optional outputs the last write() could not write

    def write(self, out_dir: str | Path) -> list[Path]:
        """Write sketch.json, detections.png, graph.json and graph.svg (graph.dot where Graphviz cannot
        draw it) into ``out_dir`` atomically: on any error nothing is left half-written. A picture that
        fails is left out and named in ``warnings``; sketch.json and graph.json are always written."""
        from stackitup_drake.viz.detections import detections_image
        from stackitup_drake.viz.images import write_png

        out_dir = Path(out_dir)
        image = None if self.sketch.image is None else Path(self.sketch.image)
        colors = {t.name: t.color for t in self.library}
        warnings: list[str] = []
        with staged_output(out_dir) as stage:
            write_json_atomic(stage / "sketch.json", self.sketch.to_dict())
            self.graph.save(stage / "graph.json")
            with optional_output(stage / "detections.png", warnings):
                write_png(stage / "detections.png", detections_image(self.sketch, image, self.library))
            with optional_output(stage / "graph.svg", warnings):  # else graph.dot, to render elsewhere
                self.graph.write_svg(stage / "graph.svg", colors)
            self.warnings = warnings
            names = sorted(p.name for p in stage.iterdir())
        return [out_dir / n for n in names]


def parse(sketch: str | Path | None = None, library: str | Path | BlockLibrary | None = None) -> ParseResult:
    """Read a raster or vector sketch and extract its relation graph G0.

    ``sketch`` defaults to the shipped example; ``library`` to the default block library."""
    lib = library if isinstance(library, BlockLibrary) else BlockLibrary.resolve(library)
    from stackitup_drake.sketch.reader import read_sketch

    path = example_sketch_path() if sketch is None else Path(sketch)
    read = read_sketch(path, lib)
    return ParseResult(read, graph_from_sketch(read, lib), lib, path)


class Session:
    """A warm builder for notebooks and scripts: it keeps the library and the relation models it has loaded,
    so that the second and later sketches build without loading anything again. ``api.build`` is one
    Session's one build, so both give the same result for the same seed (and torch thread count).

    >>> session = api.Session("my_blocks.json").preload()   # optional: import and load everything now
    >>> first = session.build("sketch_1.jpg", seed=0)
    >>> second = session.build("sketch_2.jpg", seed=0)      # warm: no imports, no model loading

    ``models`` shares an already loaded :class:`~stackitup_drake.diffusion.sampler.RelationModels`; else
    they are loaded from ``weights`` (default: the package's), each when a graph first needs it."""

    def __init__(self, library: str | Path | BlockLibrary | None = None, *, weights: str | Path | None = None,
                 models=None):
        from stackitup_drake.diffusion.sampler import RelationModels

        self.library = library if isinstance(library, BlockLibrary) else BlockLibrary.resolve(library)
        self.models = models if models is not None else RelationModels(weights)

    def preload(self) -> Session:
        """Import every stage and load every relation model now (a notebook's first cell), instead of during
        the first build; returns the session."""
        import stackitup_drake.design.loop  # noqa: F401 (the grounding: torch, scipy)
        import stackitup_drake.robot.order  # noqa: F401 (the assembly order)
        import stackitup_drake.sketch.reader  # noqa: F401 (the sketch reader: OpenCV)
        import stackitup_drake.stability.sim  # noqa: F401 (the judge: Drake)

        for relation in self.models.available():
            self.models[relation]
        return self

    def parse(self, sketch: str | Path | None = None) -> ParseResult:
        """:func:`parse` with this session's library."""
        return parse(sketch, self.library)

    def build(self, sketch: str | Path | None = None, *, seed: int = defaults.SEED, hidden_supports: bool = True,
              candidates: int = defaults.CANDIDATES, max_iterations: int = defaults.MAX_ITERATIONS,
              progress: Callable[[str], None] | None = None):
        """Sketch -> stable 3D structure with hidden supports (what ``stackitup build`` does); returns a
        :class:`stackitup_drake.design.pipeline.BuildResult` (``.structure``, ``.sim``, ``.run.iterations``,
        ``.write(dir)``). ``sketch`` defaults to the shipped example."""
        from stackitup_drake.design.pipeline import build_from_sketch

        return build_from_sketch(sketch, self.library, seed=seed, hidden_supports=hidden_supports,
                                 candidates=candidates, max_iterations=max_iterations, models=self.models,
                                 progress=progress)


def build(sketch: str | Path | None = None, library: str | Path | BlockLibrary | None = None, *,
          weights: str | Path | None = None, models=None, **kwargs):
    """Sketch -> stable 3D structure with hidden supports (what ``stackitup build`` does): one
    :class:`Session`'s build (keyword arguments: seed, hidden_supports, candidates, max_iterations,
    progress). For several sketches keep a Session: it loads the models once."""
    return Session(library, weights=weights, models=models).build(sketch, **kwargs)
