"""The Python API: the same operations as the ``stackitup`` command, returning objects instead of files.

>>> from stackitup_drake import api
>>> result = api.parse()                      # the shipped example sketch, default library
>>> result.sketch.types, result.graph.counts()
>>> result.write("out/example")               # sketch.json, detections.png, graph.json, graph.svg
"""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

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


def build(sketch: str | Path | None = None, library: str | Path | BlockLibrary | None = None, **kwargs):
    """Sketch -> stable 3D structure with hidden supports (what ``stackitup build`` does); returns a
    :class:`stackitup_drake.design.pipeline.BuildResult` (``.structure``, ``.sim``, ``.run.iterations``,
    ``.write(dir)``). Keyword arguments: seed, hidden_supports, candidates, max_iterations, progress."""
    from stackitup_drake.design.pipeline import build_from_sketch

    lib = library if isinstance(library, BlockLibrary) else BlockLibrary.resolve(library)
    return build_from_sketch(sketch, lib, **kwargs)
