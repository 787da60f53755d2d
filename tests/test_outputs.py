"""No result lost to an optional output: a picture or graph drawing that fails is a warning and every other
file is still written; the graph drawing survives Graphviz `dot`'s spline-routing bug; an --out that cannot
be written is refused before any work.

Graphviz is made to fail for real, not mocked: GVBINDIR pointing at an empty folder leaves every layout
program without its output plugins ("Format: "svg" not recognized"). routesplines_sketch.json is a vector
sketch (default library) whose parsed graph and built graph (routesplines_graph.json, `stackitup build
--candidates 2 --no-replay`) make `dot` 2.43 fail with "in routesplines, illegal values of prev 1 and next 1".
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from stackitup_drake.cli import main
from stackitup_drake.io import optional_output
from stackitup_drake.relations import RelationGraph
from stackitup_drake.relations.graph import GraphDrawingError

DATA = Path(__file__).resolve().parent / "data"
SMALL = {"units": "mm", "boxes": [{"box": [-15, 0, 15, 100], "type": "column"},
                                  {"box": [-15, 100, 15, 130], "type": "cube_s"}]}


def run(*args, env=None):
    return subprocess.run([sys.executable, "-m", "stackitup_drake.cli", *map(str, args)], capture_output=True,
                          text=True, timeout=300, env=None if env is None else {**os.environ, **env})


@pytest.fixture
def no_graphviz_svg(tmp_path) -> dict:
    """An environment in which every Graphviz layout program fails (no output plugins)."""
    (tmp_path / "gvplugins").mkdir()
    return {"GVBINDIR": str(tmp_path / "gvplugins")}


@pytest.fixture
def small_sketch(tmp_path) -> Path:
    path = tmp_path / "small.json"
    path.write_text(json.dumps(SMALL))
    return path


def _warnings(stderr: str, command: str) -> list[str]:
    return [line for line in stderr.splitlines() if line.startswith(f"stackitup {command}: warning: ")]


# --- the graph drawing -------------------------------------------------------------------------------


def test_a_graph_dot_cannot_route_is_still_drawn(tmp_path):
    graph = RelationGraph.load(DATA / "routesplines_graph.json")
    plain = subprocess.run(["dot", "-Tsvg"], input=graph.to_pydot().to_string().encode(), capture_output=True)
    layout = graph.write_svg(tmp_path / "graph.svg")
    svg = (tmp_path / "graph.svg").read_text()
    assert svg.lstrip().startswith("<?xml") and "</svg>" in svg and "b8" in svg
    if plain.returncode != 0:  # Graphviz 2.43: the spline router fails; a fallback layout drew it
        assert b"routesplines" in plain.stderr and layout != "dot"
    assert not (tmp_path / "graph.dot").exists()


def test_a_graph_no_layout_can_draw_keeps_its_source(tmp_path, monkeypatch, no_graphviz_svg):
    monkeypatch.setenv("GVBINDIR", no_graphviz_svg["GVBINDIR"])
    graph = RelationGraph.load(DATA / "routesplines_graph.json")
    with pytest.raises(GraphDrawingError, match="not recognized.*graph.dot"):
        graph.write_svg(tmp_path / "graph.svg")
    assert not (tmp_path / "graph.svg").exists()
    assert (tmp_path / "graph.dot").read_text().startswith("digraph relations")


def test_optional_output_records_the_failure_and_removes_the_partial_file(tmp_path):
    warnings: list[str] = []
    with optional_output(tmp_path / "view3d.png", warnings):
        (tmp_path / "view3d.png").write_bytes(b"half a picture")
        raise ValueError("the renderer crashed\nwith a long trace")
    with optional_output(tmp_path / "detections.png", warnings):
        (tmp_path / "detections.png").write_bytes(b"fine")
    assert warnings == ["view3d.png not written: the renderer crashed"]
    assert not (tmp_path / "view3d.png").exists() and (tmp_path / "detections.png").exists()
    with pytest.raises(KeyboardInterrupt), optional_output(tmp_path / "x.png", warnings):
        raise KeyboardInterrupt  # Ctrl-C still stops the command
    assert len(warnings) == 1


# --- parse and build ---------------------------------------------------------------------------------


def test_parse_of_a_sketch_dot_cannot_route_writes_its_drawing(tmp_path):
    proc = run("parse", DATA / "routesplines_sketch.json", "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "graph.svg").read_text().lstrip().startswith("<?xml")
    assert not _warnings(proc.stderr, "parse") and "Traceback" not in proc.stderr


def test_parse_whose_drawing_fails_warns_and_writes_the_rest(tmp_path, no_graphviz_svg):
    out = tmp_path / "out"
    proc = run("parse", DATA / "routesplines_sketch.json", "--out", out, env=no_graphviz_svg)
    assert proc.returncode == 0, proc.stderr
    warnings = _warnings(proc.stderr, "parse")
    assert len(warnings) == 1 and "graph.svg not written: Graphviz could not draw" in warnings[0], proc.stderr
    assert "Traceback" not in proc.stderr
    assert {p.name for p in out.iterdir()} == {"sketch.json", "graph.json", "detections.png", "graph.dot"}
    assert len(json.loads((out / "graph.json").read_text())["blocks"]) == 9


def test_build_whose_drawing_fails_still_writes_the_structure(tmp_path, small_sketch, no_graphviz_svg):
    out = tmp_path / "out"
    proc = run("build", small_sketch, "--out", out, "--candidates", "2", "--no-replay", env=no_graphviz_svg)
    assert proc.returncode == 0, proc.stderr
    warnings = _warnings(proc.stderr, "build")
    assert len(warnings) == 1 and warnings[0].startswith("stackitup build: warning: graph.svg not written: ")
    assert "Traceback" not in proc.stderr
    doc = json.loads((out / "structure.json").read_text())
    assert doc["stable"] is True and len(doc["blocks"]) == 2
    log = json.loads((out / "iterations.json").read_text())
    assert len(log["warnings"]) == 1 and log["warnings"][0].startswith("graph.svg not written: ")
    assert {"sketch.json", "detections.png", "front_view.png", "view3d.png", "graph.dot"} <= {
        p.name for p in out.iterdir()}
    assert not (out / "graph.svg").exists()


# --- --out that cannot be written --------------------------------------------------------------------

OUT_COMMANDS = [
    ["parse"], ["build"], ["simulate"], ["ground", "graph.json"], ["evaluate", "sketches"], ["generate"],
    ["train"], ["diagrams"],
]


@pytest.mark.parametrize("command", OUT_COMMANDS, ids=lambda c: c[0])
def test_an_out_that_is_a_file_is_refused_in_one_line_before_any_work(tmp_path, capsys, command):
    existing = tmp_path / "taken"
    existing.write_text("mine")
    for out, problem in ((existing, "is a file, not a folder"), (existing / "sub", f"{existing} is a file")):
        assert main([*command, "--out", str(out)]) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith(f"stackitup {command[0]}: error: --out {out}: ")
        assert problem in err
    assert existing.read_text() == "mine" and sorted(os.listdir(tmp_path)) == ["taken"]


def test_execute_into_a_file_is_refused(tmp_path, capsys):
    existing = tmp_path / "taken"
    existing.write_text("mine")
    assert main(["execute", str(existing)]) == 2
    assert capsys.readouterr().err == f"stackitup execute: error: DIR {existing}: is a file, not a folder\n"


@pytest.mark.skipif(os.geteuid() == 0, reason="root may write anywhere (the check asks os.access)")
def test_an_out_without_write_permission_is_refused(tmp_path, capsys):
    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    try:
        assert main(["parse", "--out", str(locked / "out")]) == 2
        assert f"no permission to write in {locked}" in capsys.readouterr().err
    finally:
        locked.chmod(0o700)
