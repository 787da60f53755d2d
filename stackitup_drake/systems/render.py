"""Pictures of the Diagrams (Drake's GetGraphvizString, drawn by Graphviz through pydot).

    python diagrams/render.py            # the repository's diagrams/; or, from the repository root: stackitup diagrams
    python diagrams/render.py --check    # exit 1 if a committed picture is out of date

The folder is always explicit (``--out DIR``, default ``diagrams/`` of the current directory): an installed
package has no repository around it to find the pictures in.

Each diagram is written as NAME.dot (the normalised Graphviz source) and NAME.svg (its drawing, which
records the source's SHA-256 in a comment). Drake numbers the clusters and nodes by system ids, which
depend on how many systems the process made before; they are renumbered in order of appearance, so the
source depends only on the diagram. "Current" means: the committed .dot equals a fresh rendering and the
.svg was drawn from it.
"""

from __future__ import annotations

import functools

import hashlib
import re
from pathlib import Path
from typing import Callable

import numpy as np

_ID = re.compile(r"(?<![\w])(clusters|cluster|s|_)(\d+)")
_EDGE = re.compile(r"^\S+ -> \S+")
_HASH = re.compile(r"<!-- stackitup dot sha256: ([0-9a-f]{64}) -->")


def normalise(dot: str) -> str:
    """Renumber Drake's system ids in order of first appearance, and sort each run of edge lines (Drake
    lists the connections in the order of their memory addresses)."""
    ids: dict[str, int] = {}

    def sub(m: re.Match) -> str:
        return f"{m.group(1)}{ids.setdefault(m.group(2), len(ids) + 1)}"

    lines, run = [], []
    for line in _ID.sub(sub, dot).rstrip().splitlines():
        if _EDGE.match(line):
            run.append(line)
            continue
        lines += sorted(run) + [line]
        run = []
    return "\n".join(lines + sorted(run)) + "\n"


def _sha(dot: str) -> str:
    return hashlib.sha256(dot.encode("utf-8")).hexdigest()


def _example_structure():
    from stackitup_drake.blocks import Block, BlockLibrary, Structure

    lib = BlockLibrary.default()
    names = [t.name for t in lib][:2]
    blocks, z = [], 0.0
    for k, name in enumerate(names):
        size = np.array(lib[name].size)
        blocks.append(Block(k, name, size, [0.0, 0.0, z + size[2] / 2]))
        z += size[2]
    return lib, Structure(blocks)


def pipeline_dot() -> str:
    """The whole pipeline: sketch -> ... -> FR3 station (the shipped example sketch)."""
    from stackitup_drake.systems.builder import build_pipeline

    return build_pipeline().diagram.GetGraphvizString(max_depth=1)


def design_dot() -> str:
    """The design half alone (`PipelineOptions(robot=False)`): sketch -> stable structure."""
    from stackitup_drake.systems.builder import PipelineOptions, build_pipeline

    return build_pipeline(options=PipelineOptions(robot=False)).diagram.GetGraphvizString(max_depth=1)


def stability_scene_dot() -> str:
    """The StabilityEvaluator's MultibodyPlant scene: blocks on a table (two blocks shown)."""
    from stackitup_drake.stability.sim import build_scene

    lib, structure = _example_structure()
    return build_scene(structure, lib).diagram.GetGraphvizString(max_depth=1)


def station_dot() -> str:
    """The FR3 build station, with its named ports (two blocks shown)."""
    from stackitup_drake.robot.scenario import load_scenario
    from stackitup_drake.robot.station import build_station
    from stackitup_drake.robot.supply import supply_positions

    lib, structure = _example_structure()
    scenario = load_scenario(None)
    return build_station(scenario, structure, supply_positions(structure, scenario), lib).diagram.GetGraphvizString(
        max_depth=1)


def execution_dot() -> str:
    """The execution Diagram that `execute` runs: the closed-loop PickAndPlace driving the station through
    its ports and reading its measured state, the BuildSupervisor watching it (the plan of the two-block
    example)."""
    from stackitup_drake.robot.execute import BuildRun
    from stackitup_drake.robot.scenario import load_scenario

    lib, _structure = _example_structure()
    return BuildRun(_example_plan(), load_scenario(None), lib).diagram.GetGraphvizString(max_depth=1)


@functools.cache
def _example_plan():
    from stackitup_drake.robot.planner import Planner
    from stackitup_drake.robot.scenario import load_scenario

    lib, structure = _example_structure()
    return Planner(load_scenario(None), lib, seed=0).plan(structure)


DIAGRAMS: dict[str, Callable[[], str]] = {
    "pipeline": pipeline_dot,
    "design": design_dot,
    "stability_scene": stability_scene_dot,
    "fr3_station": station_dot,
    "fr3_execution": execution_dot,
}


def sources() -> dict[str, str]:
    return {name: normalise(make()) for name, make in DIAGRAMS.items()}


def svg(dot: str) -> str:
    import pydot

    (graph,) = pydot.graph_from_dot_data(dot)
    drawing = graph.create_svg().decode("utf-8")
    head, sep, rest = drawing.partition("<svg")
    return f"{head}<!-- stackitup dot sha256: {_sha(dot)} -->\n{sep}{rest}"


def render(out_dir: str | Path) -> list[Path]:
    """Write NAME.dot and NAME.svg for every diagram into ``out_dir``."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for name, dot in sources().items():
        (out_dir / f"{name}.dot").write_text(dot, encoding="utf-8")
        (out_dir / f"{name}.svg").write_text(svg(dot), encoding="utf-8")
        written += [out_dir / f"{name}.dot", out_dir / f"{name}.svg"]
    return written


def stale(out_dir: str | Path) -> list[str]:
    """The diagrams whose committed picture in ``out_dir`` is missing or out of date, with why."""
    out_dir = Path(out_dir)
    problems = []
    for name, dot in sources().items():
        dot_path, svg_path = out_dir / f"{name}.dot", out_dir / f"{name}.svg"
        if not dot_path.is_file() or dot_path.read_text(encoding="utf-8") != dot:
            problems.append(f"{dot_path}: differs from the diagram the code builds")
            continue
        found = _HASH.search(svg_path.read_text(encoding="utf-8")) if svg_path.is_file() else None
        if found is None or found.group(1) != _sha(dot):
            problems.append(f"{svg_path}: not drawn from {dot_path.name}")
    return problems


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(description="Render every Drake diagram of the project to SVG.")
    parser.add_argument("--out", type=Path, default=Path("diagrams"),
                        help="folder (default: diagrams/ of the current directory)")
    parser.add_argument("--check", action="store_true", help="only check that the pictures are current")
    args = parser.parse_args(argv)
    if args.check:
        problems = stale(args.out)
        for p in problems:
            print(p)
        print("diagrams are current" if not problems else "run `python diagrams/render.py` and commit the result")
        return 1 if problems else 0
    for path in render(args.out):
        print(f"wrote {path}")
    return 0
