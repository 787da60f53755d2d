"""The build stage: sketch regularisation, hidden-support search, assembly order, and `stackitup build`
end to end (real sketches, the shipped trained models, the Drake simulation judge)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.design.hidden import SupportSearch, failure_roots, shown_area
from stackitup_drake.design.pipeline import robot_order
from stackitup_drake.robot.planner import Planner
from stackitup_drake.robot.scenario import load_scenario
from stackitup_drake.sketch.regularise import regularise_front_boxes
from stackitup_drake.stability.lp import lp_stability

DATA = Path(__file__).resolve().parent / "data"
SKETCHES = DATA  # the suite's own sketches (../shared/sketches is a benchmark, not a fixture)
DEV = SKETCHES / "dev"
STRUCTURE_KEYS = {"sketch", "library", "stable", "stability", "blocks", "left_out", "order", "graph"}
BLOCK_KEYS = {"id", "type", "size", "position", "hidden", "sketch_box"}


@pytest.fixture(scope="module")
def dev_library() -> BlockLibrary:
    return BlockLibrary.load(SKETCHES / "library.json")


def _block(bid, lib, name, lo, hidden=False):
    size = np.array(lib[name].size)
    return Block(bid, name, size, np.asarray(lo, float) + size / 2, hidden)


# --- regularisation ----------------------------------------------------------------------------------


def test_regularise_snaps_contacts_and_keeps_real_gaps():
    # two columns drawn 8 % too short / too tall, a board drawn 7 mm above the shorter one, and a cube
    # drawn 2.5 cm above the board (a gap the size of a block: a hidden support)
    drawn = np.array([
        [-0.075, 0.0, -0.045, 0.092],
        [0.045, 0.0, 0.075, 0.108],
        [-0.09, 0.099, 0.09, 0.121],
        [-0.015, 0.146, 0.015, 0.176],
    ])
    sizes = np.array([[0.03, 0.1], [0.03, 0.1], [0.18, 0.02], [0.03, 0.03]])
    out = regularise_front_boxes(drawn, sizes, min_height=0.02)
    np.testing.assert_allclose(out[:, 3] - out[:, 1], sizes[:, 1])  # true heights
    np.testing.assert_allclose(out[:, 2] - out[:, 0], sizes[:, 0])  # true widths
    assert out[0, 1] == out[1, 1] == 0.0
    assert out[2, 1] == pytest.approx(0.1)  # on both columns exactly
    assert out[3, 1] - out[2, 3] == pytest.approx(0.146 - 0.121)  # the drawn gap stays
    assert (out[2, 0] + out[2, 2]) / 2 == pytest.approx(0.0)  # centred board stays centred


def test_regularise_aligns_a_drawn_stack_and_closes_side_gaps():
    drawn = np.array([
        [-0.031, 0.0, 0.029, 0.031],  # block on the table
        [0.0305, 0.0, 0.0905, 0.029],  # its neighbour, drawn 1.5 mm apart
        [-0.018, 0.033, 0.022, 0.18],  # a tall on the first, drawn a little off centre
    ])
    sizes = np.array([[0.06, 0.03], [0.06, 0.03], [0.04, 0.15]])
    snaps: list[dict] = []
    out = regularise_front_boxes(drawn, sizes, min_height=0.02, snaps=snaps, stroke_m=0.0015)
    assert out[1, 0] == pytest.approx(out[0, 2])  # touching
    assert (out[2, 0] + out[2, 2]) / 2 == pytest.approx((out[0, 0] + out[0, 2]) / 2)  # centred on it
    assert out[2, 1] == pytest.approx(0.03)
    # every snap is in the log: what moved, onto what, and how far
    made: dict[tuple, float] = {}
    for r in snaps:  # (the last pass records every alignment again, moved or not)
        key = (r["block"], r["snap"], tuple(r["to"]))
        made[key] = made.get(key, 0.0) + r["moved_m"]
    assert made[(2, "rests on", (0,))] == pytest.approx(-0.003)
    assert made[(1, "touches", (0,))] == pytest.approx(-0.0015)  # the drawn 1.5 mm gap closed
    assert made[(2, "centred on", (0,))] == pytest.approx(-0.003)


def test_regularise_keeps_what_the_drawing_does_on_purpose():
    # on a 10 cm base, drawn with a 1 mm pen: a 10 cm board pushed 8 mm right (8 %), a 9 cm board on it
    # with its left edges lined up (centring it would move it 5 mm), and a board 1 cm clear of the base
    drawn = np.array([
        [-0.05, 0.0, 0.05, 0.02],
        [0.06, 0.0, 0.16, 0.02],
        [-0.042, 0.02, 0.058, 0.04],
        [-0.042, 0.04, 0.048, 0.06],
    ])
    sizes = np.array([[0.1, 0.02], [0.1, 0.02], [0.1, 0.02], [0.09, 0.02]])
    snaps: list[dict] = []
    out = regularise_front_boxes(drawn, sizes, min_height=0.02, snaps=snaps, stroke_m=0.001)
    assert (out[2, 0] + out[2, 2]) / 2 == pytest.approx(0.008)  # the offset stays
    assert out[3, 0] == pytest.approx(out[2, 0])  # left edges lined up, not centred
    assert out[1, 0] - out[0, 2] == pytest.approx(0.01)  # the gap stays (3 strokes + 5 % of 10 cm is 8 mm)
    said = {(r["block"], r["snap"]) for r in snaps}
    assert {(2, "kept its offset from"), (1, "kept its gap from")} <= said


def test_graph_of_a_sketch_leaves_out_alignments_drawn_off_on_purpose(dev_library):
    from stackitup_drake.relations.graph import graph_from_sketch
    from stackitup_drake.sketch.model import Sketch, SketchBox

    long = next(t for t in dev_library if t.size[0] >= 3 * t.size[2])
    w, h = long.size[0], long.size[2]

    def sketch(offset: float) -> Sketch:
        boxes = [[-w / 2, 0.0, w / 2, h], [-w / 2 + offset, h, w / 2 + offset, 2 * h]]
        return Sketch(None, 0.001, [SketchBox(k, long.name, 1.0, [0, 0, 1, 1], b) for k, b in enumerate(boxes)],
                      stroke_px=1.0)

    def aligned(offset: float) -> set[str]:
        return {r.type for r in graph_from_sketch(sketch(offset), dev_library).relations
                if r.type.startswith("vertical-aligned")}

    # a 1 % slip is the hand's: centred (and both edges); 10 % is meant (the paper's classifiers, at 15 %,
    # would still call it aligned)
    assert aligned(0.01 * w) == {"vertical-aligned-centroid", "vertical-aligned-left", "vertical-aligned-right"}
    assert aligned(0.10 * w) == set()


def test_a_board_pushed_off_its_base_stays_pushed_off_in_3d(dev_library, tmp_path):
    from stackitup_drake.grounding.ground import ground_graph
    from stackitup_drake.relations.graph import graph_from_sketch
    from stackitup_drake.sketch.reader import read_sketch

    board = dev_library["board"]
    w, h = board.size[0], board.size[2]
    path = tmp_path / "pushed.json"  # the top board 10 % of its width to the right: an overhang, on purpose
    path.write_text(json.dumps({"units": "m", "boxes": [
        {"box": [-w / 2, 0.0, w / 2, h], "type": "board"},
        {"box": [-0.4 * w, h, 0.6 * w, 2 * h], "type": "board"},
    ]}))
    graph = graph_from_sketch(read_sketch(path, dev_library), dev_library)
    kinds = {r.type for r in graph.relations}
    assert "cantilever-with-counterbalance" in kinds and "supported-by-fully" not in kinds
    got = ground_graph(graph, dev_library, candidates=4, seed=0, faithful=True).structure  # as build grounds
    x = {b.id: b.position[0] for b in got.blocks}
    assert x[1] - x[0] == pytest.approx(0.1 * w, abs=0.002)


# --- hidden supports ---------------------------------------------------------------------------------


def test_loose_lintel_gets_a_hidden_pillar_of_the_right_height(dev_library):
    lib = dev_library
    column = _block(0, lib, "column", [-0.085, -0.015, 0.0])
    board = _block(1, lib, "board", [-0.07, -0.025, 0.1])  # overhangs far to the right
    structure = Structure([column, board])
    verdict = lp_stability(structure, lib)
    assert verdict.falling == [1]
    assert failure_roots(structure, verdict.falling) == [1]
    search = SupportSearch(lib, next_id=2)
    repaired, repairs = search.repair_all(structure, verdict.falling)
    assert repairs and lp_stability(repaired, lib).stable
    hidden = [b for b in repaired.blocks if b.hidden]
    assert [b.id for b in hidden] == list(range(2, 2 + len(hidden)))
    lo, hi = repaired.lo_hi()
    top = max(hidden, key=lambda b: b.hi[2])
    assert top.hi[2] == pytest.approx(board.lo[2])  # meets the board exactly
    assert min(b.lo[2] for b in hidden) == pytest.approx(0.0)  # stands on the table
    assert not np.any(lo[:, 2] < -1e-9)


def test_floating_block_is_filled_under(dev_library):
    lib = dev_library
    left = _block(0, lib, "tall", [-0.08, -0.02, 0.0])
    right = _block(1, lib, "tall", [0.04, -0.02, 0.0])
    cube = _block(2, lib, "cube_s", [-0.015, -0.015, 0.176])  # drawn 2.6 cm above the talls' tops
    structure = Structure([left, right, cube])
    verdict = lp_stability(structure, lib)
    assert 2 in verdict.falling
    repaired, repairs = SupportSearch(lib, 3).repair_all(structure, verdict.falling)
    assert repairs and repairs[0].kind == "fill"
    assert lp_stability(repaired, lib).stable
    moved = {b.id: b for b in repaired.blocks}[2]
    assert abs(moved.lo[2] - 0.176) <= 0.01  # within half the thinnest block of where it was drawn


def test_hidden_block_behind_visible_ones_is_not_shown(dev_library):
    lib = dev_library
    front = _block(0, lib, "cube_l", [0.0, -0.025, 0.0])
    behind = _block(1, lib, "cube_s", [0.01, 0.05, 0.0], hidden=True)
    assert shown_area(Structure([front, behind]), {1}) == pytest.approx(0.0, abs=1e-6)
    beside = _block(1, lib, "cube_s", [0.1, 0.05, 0.0], hidden=True)
    assert shown_area(Structure([front, beside]), {1}) == pytest.approx(0.03 * 0.03, rel=0.1)


def test_a_pillar_reaches_the_table_beside_a_block_too_short_to_build_on():
    """A beam on a post carries a weight at its far end, over a stub too short to reach it: no column of
    library blocks fills the gap above the stub, and a pillar under the beam's centre leaves the weight
    overhanging. A post flush beside the stub stands on the table and holds the beam (seed 96, sketch 119:
    a twin tower whose right-hand post was missed)."""
    lib = BlockLibrary.from_dict({"name": "posts", "units": "m", "types": {
        "post": {"size": [0.03, 0.05, 0.30], "color": "#ff0000", "mass": 0.3},
        "stub": {"size": [0.03, 0.05, 0.17], "color": "#00ff00", "mass": 0.17},
        "beam": {"size": [0.30, 0.05, 0.03], "color": "#0000ff", "mass": 0.3},
        "weight": {"size": [0.06, 0.05, 0.06], "color": "#ffff00", "mass": 2.0}}})
    structure = Structure([
        _block(0, lib, "post", [-0.15, -0.025, 0.0]), _block(1, lib, "beam", [-0.15, -0.025, 0.30]),
        _block(2, lib, "stub", [0.12, -0.025, 0.0]), _block(3, lib, "weight", [0.09, -0.025, 0.33]),
    ])
    verdict = lp_stability(structure, lib)
    assert 1 in verdict.falling
    repaired, repairs = SupportSearch(lib, 4).repair_all(structure, verdict.falling)
    assert lp_stability(repaired, lib).stable
    pillar = [b for b in repaired.blocks if b.hidden]
    assert [b.type for b in pillar] == ["post"] and pillar[0].lo[2] == pytest.approx(0.0)
    assert pillar[0].hi[0] == pytest.approx(0.12)  # flush beside the stub, under the beam's loaded end


def test_a_last_resort_that_falls_with_hidden_blocks_runs_once_more_on_the_drawn_blocks(dev_library):
    """Seed 96, sketch 067: a misread temple whose hidden blocks could not make it stand, not even in the last
    resort that lets blocks move. The loop then grounds the sketch's own graph once more, from the sketch, and
    keeps that if it stands, with its own graph."""
    import time
    from dataclasses import replace

    from stackitup_drake.design.loop import ForwardBackward, GroundingRequest, Verdict, with_hidden_supports
    from stackitup_drake.relations import ALL_RELATIONS, graph_from_structure

    lib = dev_library
    drawn = Structure([_block(0, lib, "column", [-0.085, -0.015, 0.0]), _block(1, lib, "board", [-0.07, -0.025, 0.1])])
    g0 = graph_from_structure(drawn)
    with_pillar = Structure([*drawn.blocks, _block(2, lib, "column", [0.05, 0.03, 0.0], hidden=True)])
    g1 = with_hidden_supports(g0, with_pillar, set(ALL_RELATIONS))
    policy = ForwardBackward(lib, frozenset(ALL_RELATIONS), seed=3, max_iterations=1)
    state = replace(policy.start(g0), request=GroundingRequest(g1, 4, False, None, None, 1, last_resort=True))
    after = policy.advance(state, with_pillar, Verdict(False, [1], "fast"), time.perf_counter())
    assert after.run is None
    assert after.request.bare and after.request.graph is g0 and after.request.init_m is None
    done = policy.advance(after, drawn, Verdict(True, [], "simulation"), time.perf_counter())
    assert done.run.stable and done.run.structure is drawn and done.run.graph is g0
    # a bare last resort that falls too ends the loop: the iteration with the fewest falling blocks is kept,
    # without its falling board and the hidden pillar that held only the board
    done = policy.advance(after, drawn, Verdict(False, [0, 1], "fast"), time.perf_counter())
    assert done.run.stable and done.run.sim.strict
    assert [b.id for b in done.run.structure.blocks] == [0] and [b.id for b in done.run.left_out] == [1, 2]
    assert [b.id for b in done.run.graph.blocks] == [0]
    assert all(set(r.args) <= {0, "table"} for r in done.run.graph.relations)


def test_a_block_that_falls_in_every_grounding_is_left_out_and_the_rest_stands(dev_library):
    """Seed 100, sketch 062: the structure of a misread sketch fell in every grounding. The block on top that
    tips is left out (not the column it pulls over with it), and the result stands in the strict check."""
    from stackitup_drake.design.loop import GroundingRun, without_falling_blocks
    from stackitup_drake.relations import graph_from_structure
    from stackitup_drake.stability.sim import strict_check

    lib = dev_library
    tipping = Structure([
        _block(0, lib, "column", [0.0, -0.015, 0.0]),
        _block(1, lib, "long", [0.0, -0.025, 0.1]),  # 0.24 m long, resting on 3 cm of it at one end
        _block(2, lib, "cube_l", [0.3, -0.025, 0.0]),
    ])
    falling = lp_stability(tipping, lib).falling
    assert 1 in falling
    graph = graph_from_structure(tipping)
    run = without_falling_blocks(GroundingRun(tipping, graph, False, [], "not stable"), falling, lib)
    assert [b.id for b in run.left_out] == [1] and [b.id for b in run.structure.blocks] == [0, 2]
    assert all(1 not in r.args for r in run.graph.relations) and len(run.graph.relations) < len(graph.relations)
    assert run.stable and run.sim.strict and strict_check(run.structure, lib).stable


def test_no_repair_when_the_library_cannot_fill_the_gap():
    lib = BlockLibrary.from_dict({"name": "cubes", "units": "m", "types": {
        "cube": {"size": [0.05, 0.05, 0.05], "color": "#ff0000", "mass": 0.1}}})
    a = _block(0, lib, "cube", [0.0, 0.0, 0.0])
    floating = _block(1, lib, "cube", [0.2, 0.0, 0.02])  # 2 cm up: no column of 5 cm cubes fits
    structure = Structure([a, floating])
    repaired, repairs = SupportSearch(lib, 2).repair_all(structure, lp_stability(structure, lib).falling)
    assert repairs == [] and repaired is structure



def test_the_support_search_prefers_a_repair_the_robot_can_build():
    """A porch roof overhanging its post, a small cap drawn on its back end. A heavy weight hidden behind the
    cap holds it (nothing of it shows: the best repair by the front view), but the roof would fall the
    moment the arm let go of it, before the weight can go on: no assembly order. A hidden post under the
    overhang shows, and the robot can build it: that is the repair taken."""
    lib = BlockLibrary.from_dict({"name": "porch", "units": "m", "types": {
        "post": {"size": [0.04, 0.06, 0.15], "color": "#ff0000", "mass": 0.3},
        "roof": {"size": [0.30, 0.06, 0.02], "color": "#0000ff", "mass": 0.3},
        "cap": {"size": [0.04, 0.02, 0.05], "color": "#00ff00", "mass": 0.05},
        "weight": {"size": [0.04, 0.04, 0.04], "color": "#ffff00", "mass": 2.0}}})
    structure = Structure([_block(0, lib, "post", [-0.10, -0.03, 0.0]), _block(1, lib, "roof", [-0.12, -0.03, 0.15]),
                           _block(2, lib, "cap", [-0.12, -0.03, 0.17])])
    falling = lp_stability(structure, lib).falling
    search = SupportSearch(lib, 3)
    options = search.repairs(structure, 1)
    assert options[0].kind == "counterweight" and options[0].shown == 0 and not options[0].falling
    assert not search.buildable(options[0].structure)
    repaired, repairs = search.repair_all(structure, falling)
    assert [(r.kind, [b.type for b in r.blocks]) for r in repairs] == [("pillar", ["post"])]
    assert lp_stability(repaired, lib).stable
    order, problem = robot_order(repaired, lib)
    assert problem is None and sorted(order) == [b.id for b in repaired.blocks]

# --- assembly order ----------------------------------------------------------------------------------


def test_build_writes_the_order_the_robot_plans(dev_library):
    """structure.json's order is the planner's: with the hand's geometric grasps it is the order the
    planner finds with the grasps it checked by IK; where no prefix-stable order exists, there is none."""
    lib = dev_library
    left = _block(0, lib, "column", [-0.08, -0.015, 0.0])
    right = _block(1, lib, "column", [0.05, -0.015, 0.0])
    board = _block(2, lib, "board", [-0.09, -0.025, lib["column"].size[2]])
    top = _block(3, lib, "cube_s", [-0.015, -0.015, lib["column"].size[2] + lib["board"].size[2]])
    bridge = Structure([top, board, right, left])
    order, problem = robot_order(bridge, lib)
    assert problem is None and order.index(2) > max(order.index(0), order.index(1)) and order[-1] == 3
    assert order == Planner(load_scenario(None), lib, seed=0).plan_assembly(bridge).order

    bar = _block(0, lib, "bar", [-0.06, -0.015, 0.0])
    board = _block(1, lib, "board", [-0.025, -0.025, 0.03])  # overhangs right: needs the weight on the left
    weight = _block(2, lib, "cube_l", [-0.025, -0.025, 0.05])
    cantilever = Structure([weight, board, bar])
    assert lp_stability(cantilever, lib).stable
    assert not lp_stability(Structure([bar, board]), lib).stable  # no prefix-stable order
    order, problem = robot_order(cantilever, lib)
    assert order is None and "no block can be added" in problem


# --- stackitup build end to end ----------------------------------------------------------------------


def _run(*args, timeout=600):
    return subprocess.run([sys.executable, "-m", "stackitup_drake.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def _manifest_entry(case: str) -> dict:
    manifest = json.loads((DEV / "manifest.json").read_text())
    return next(m for m in manifest if m["case"] == case)


def test_build_adds_hidden_support_for_a_sketch_that_cannot_stand(tmp_path, dev_library):
    entry = _manifest_entry("loose_lintel")
    out = tmp_path / "lintel"
    proc = _run("build", str(DEV / entry["file"]), "--library", str(SKETCHES / "library.json"), "--out", str(out),
                "--seed", "0")
    assert proc.returncode == 0, proc.stderr
    assert "iteration 0" in proc.stderr  # progress on the terminal
    doc = json.loads((out / "structure.json").read_text())
    assert set(doc) == STRUCTURE_KEYS
    assert doc["stable"] is True and doc["stability"] == 1.0 and doc["left_out"] == []
    assert doc["library"] == dev_library.to_dict()
    blocks = doc["blocks"]
    assert all(set(b) == BLOCK_KEYS for b in blocks)
    visible = [b for b in blocks if not b["hidden"]]
    hidden = [b for b in blocks if b["hidden"]]
    assert sorted(b["type"] for b in visible) == sorted(b[0] for b in entry["boxes_m"])
    assert hidden and all(b["sketch_box"] is None for b in hidden)
    assert all(len(b["sketch_box"]) == 4 for b in visible)
    assert sorted(doc["order"]) == sorted(b["id"] for b in blocks)
    assert any(b["hidden"] for b in doc["graph"]["blocks"])
    for name in ("front_view.png", "view3d.png", "view3d.html", "graph.svg", "iterations.json"):
        assert (out / name).stat().st_size > 0, name
    log = json.loads((out / "iterations.json").read_text())
    assert log["iterations"][0]["stable"] is False and log["iterations"][0]["added"]
    assert log["sketch_warnings"] == [] and {"block", "snap", "to", "moved_m"} <= set(log["snaps"][0])
    # the ablation keeps to the sketch's blocks
    ablation = tmp_path / "ablation"
    proc = _run("build", str(DEV / entry["file"]), "--library", str(SKETCHES / "library.json"), "--out",
                str(ablation), "--no-hidden-supports", "--no-replay")
    assert proc.returncode == 0, proc.stderr
    assert not any(b["hidden"] for b in json.loads((ablation / "structure.json").read_text())["blocks"])


def test_build_is_reproducible(tmp_path):
    entry = _manifest_entry("stack2")
    runs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        proc = _run("build", str(DEV / entry["file"]), "--library", str(SKETCHES / "library.json"),
                    "--out", str(out), "--seed", "3", "--no-replay")
        assert proc.returncode == 0, proc.stderr
        runs.append(json.loads((out / "structure.json").read_text()))
    assert runs[0]["blocks"] == runs[1]["blocks"]
    assert runs[0]["stable"] is True


def test_build_bad_input_is_one_line_and_writes_nothing(tmp_path):
    out = tmp_path / "nothing"
    proc = _run("build", str(tmp_path / "missing.png"), "--out", str(out))
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "error" in proc.stderr
    assert not (out / "structure.json").exists()


def test_evaluate_prints_the_papers_table(tmp_path):
    import shutil

    entries = [_manifest_entry("loose_lintel"), _manifest_entry("stack2")]
    folder = tmp_path / "sketches" / "dev"
    folder.mkdir(parents=True)
    for e in entries:
        shutil.copy(DEV / e["file"], folder / e["file"])
    (folder / "manifest.json").write_text(json.dumps(entries))
    shutil.copy(SKETCHES / "library.json", tmp_path / "sketches" / "library.json")
    proc = _run("evaluate", str(folder), "--out", str(tmp_path / "eval"))
    assert proc.returncode == 0, proc.stderr
    for method in ("stackitup", "ablation", "end-to-end diffusion baseline", "resemblance"):
        assert method in proc.stdout
    report = json.loads((tmp_path / "eval" / "evaluation.json").read_text())
    cases = {(c["case"], c["method"]): c for c in report["cases"]}
    assert len(cases) == 6 and all(c["error"] is None for c in cases.values())
    lintel = cases[("loose_lintel", "stackitup")]
    assert lintel["hidden_needed"] and lintel["hidden_blocks"] >= 1 and lintel["stability"] == 1.0
    assert lintel["resemblance"] >= 0.5
    assert cases[("loose_lintel", "ablation (no hidden supports)")]["hidden_blocks"] == 0
    assert (tmp_path / "eval" / "stackitup" / Path(entries[0]["file"]).stem / "structure.json").is_file()
    # a folder without a manifest is a one-line error
    proc = _run("evaluate", str(tmp_path))
    assert proc.returncode == 2 and "manifest.json" in proc.stderr


# --- the final verdict: the strict check (issue 24) --------------------------------------------------


def _tilted_board(lib):
    """A board on a cube_s, its centre beyond the cube's edge, tipping onto a board on the table 1 cm lower:
    it comes to rest 5.4 degrees tilted (tests/test_stability.py's tilted_board)."""
    centre = 0.01 / np.tan(np.radians(5.37)) - 0.075
    return Structure([_block(0, lib, "cube_s", [-0.015, -0.015, 0.0]), _block(1, lib, "board", [0.1, -0.025, 0.0]),
                      _block(2, lib, "board", [centre - 0.09, -0.025, 0.03])])


def test_finish_does_not_report_stable_what_the_strict_check_sees_move():
    """A structure the loop's (normal) simulation found standing, but whose board the strict check sees
    turn 5.4 degrees: finish() reports the strict verdict, and iterations.json keeps both."""
    from stackitup_drake.design.loop import GroundingRun, Iteration
    from stackitup_drake.design.pipeline import BuildResult, finish
    from stackitup_drake.relations.graph import graph_from_structure
    from stackitup_drake.sketch import Sketch
    from stackitup_drake.stability.sim import simulate

    lib = BlockLibrary.default()
    structure = _tilted_board(lib)
    normal = simulate(structure, lib)
    assert normal.stable and not normal.strict
    graph = graph_from_structure(structure)
    run = GroundingRun(structure, graph, True, [Iteration(0, structure, True, [], 1.0, "simulation")],
                       "stable after 1 iteration(s)", normal)
    said = []
    final, sim, order, problem = finish(run, Sketch(None, 1.0), lib, said.append)
    assert sim.strict and not sim.stable and sim.falling == [2]
    assert any("strict check does not" in line for line in said)
    result = BuildResult(Path("tilted.png"), Sketch(None, 1.0), lib, graph, run, final, sim, order, problem, 0,
                         True, 1.0)
    doc = result.to_json()
    assert doc["stable"] is False and doc["stability"] == pytest.approx(2 / 3, abs=1e-4)
    log = result.log()
    assert log["simulation"]["check"] == "strict" and log["simulation"]["stable"] is False
    assert [m["id"] for m in log["simulation"]["moved"]] == [2] and log["simulation"]["moved"][0]["turned_deg"] > 5
    assert log["loop_simulation"]["check"] == "normal" and log["loop_simulation"]["stable"] is True
    json.dumps(log)


def test_the_loop_and_evaluate_judge_with_the_strict_settings(monkeypatch, tmp_path):
    """judge() simulates what the LP finds standing with STRICT_SETTINGS; evaluate scores every method by
    the strict check (re-checking a verdict that is not the strict one) and says so in its table."""
    from types import SimpleNamespace

    import stackitup_drake.design.evaluate as evaluate_module
    import stackitup_drake.stability.sim as sim_module
    from stackitup_drake.design.loop import judge
    from stackitup_drake.sketch import Sketch
    from stackitup_drake.stability.sim import DEFAULT_SETTINGS, STRICT_SETTINGS, SimResult

    seen = []

    def fake_simulate(structure, library=None, settings=DEFAULT_SETTINGS, **kwargs):
        seen.append(settings)
        n = len(structure)
        return SimResult(False, 0.0, [b.id for b in structure.blocks], np.ones(n), np.ones(n), settings=settings)

    monkeypatch.setattr(sim_module, "simulate", fake_simulate)
    lib = BlockLibrary.default()
    cube = Structure([_block(0, lib, "cube_l", [0.0, 0.0, 0.0])])
    verdict = judge(cube, lib)
    assert verdict.judge == "simulation" and seen == [STRICT_SETTINGS] and verdict.sim.strict

    (tmp_path / "manifest.json").write_text(json.dumps([{"file": "a.png", "case": "a", "boxes_px": [],
                                                         "boxes_m": [], "note": ""}]))
    normal = SimResult(True, 1.0, [], np.zeros(1), np.zeros(1))  # another judge's verdict: stands
    fake = SimpleNamespace(sim=normal, structure=cube, sketch=Sketch(None, 1.0), hidden_count=0, seconds=0.5)
    monkeypatch.setattr(evaluate_module, "build_from_sketch", lambda *a, **k: fake)
    seen.clear()
    results = evaluate_module.evaluate(tmp_path, lib, methods={"stackitup": True})
    assert seen == [STRICT_SETTINGS] and results[0].stability == 0.0  # the strict verdict, not the other
    assert "strict Drake simulation" in evaluate_module.table(results)
