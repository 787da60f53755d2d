"""Fresh material for the generalisation benchmark: random libraries, structures and designs adapted to them,
the renderer's extra styles and distractors, and the benchmark itself end to end on two sketches."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.synth.fresh import (
    DESIGNS,
    HIDDEN_DESIGNS,
    MAX_ASPECT,
    MIN_COLOUR_DE,
    MIN_FRONT_LOG,
    N_TYPES,
    SIDE_RANGE,
    WOOD_DENSITY,
    colour_distance_matrix,
    design_structure,
    drawn_blocks_stand,
    fresh_structure,
    generator_structure,
    random_library,
)
from stackitup_drake.synth.sketches import EXTRA_PAPERS, EXTRA_STYLES, LABELLED_STYLES, render_sketch

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def libraries() -> list[BlockLibrary]:
    return [random_library(seed) for seed in range(12)]


def test_libraries_are_valid_distinct_and_in_range(libraries):
    assert len({lib.name for lib in libraries}) == len(libraries)
    near = 0
    for lib in libraries:
        again = BlockLibrary.from_dict(lib.to_dict())  # the library validator accepts it
        assert again.to_dict() == lib.to_dict()
        assert N_TYPES[0] <= len(lib) <= N_TYPES[1]
        sizes = lib.sizes()
        assert sizes.min() >= SIDE_RANGE[0] - 1e-9 and sizes.max() <= SIDE_RANGE[1] + 1e-9
        assert (sizes.max(axis=1) / sizes.min(axis=1)).max() <= MAX_ASPECT + 1e-9
        density = np.array([t.mass / np.prod(t.size) for t in lib])
        assert WOOD_DENSITY[0] * 0.99 <= density.min() and density.max() <= WOOD_DENSITY[1] * 1.01
        assert density.max() / density.min() < 1.05  # one wood per library
        d = colour_distance_matrix([t.color for t in lib])
        np.fill_diagonal(d, np.inf)
        assert d.min() >= MIN_COLOUR_DE
        near += int((d < MIN_COLOUR_DE + 8).any())
        front = np.log(sizes[:, [0, 2]])
        gaps = np.abs(front[:, None] - front[None]).max(axis=2)
        np.fill_diagonal(gaps, np.inf)
        assert gaps.min() >= MIN_FRONT_LOG - 1e-9
    assert near >= len(libraries) // 2  # near hues are common
    assert random_library(3).to_dict() == libraries[3].to_dict()  # seeded
    spans = [lib.sizes().max() / lib.sizes().min() for lib in libraries]
    assert max(spans) > 5  # from small to large blocks, thin to thick


def _valid_boxes(boxes, lib):
    for name, x0, z0, x1, z1 in boxes:
        w, _, h = lib[name].size
        assert z0 >= -1e-9
        assert math.isclose(x1 - x0, w, abs_tol=1e-5) and math.isclose(z1 - z0, h, abs_tol=1e-5)
    for i, a in enumerate(boxes):  # front faces never overlap (the generator's visible blocks: by 1 mm at most)
        for b in boxes[i + 1 :]:
            assert min(a[3], b[3]) - max(a[1], b[1]) <= 1e-3 or min(a[4], b[4]) - max(a[2], b[2]) <= 1e-3


@pytest.mark.parametrize("seed", [0, 5])
def test_generator_structures_are_drawn_as_their_visible_blocks(libraries, seed):
    lib = libraries[seed]
    fresh = generator_structure(lib, seed, 6)
    assert 1 <= len(fresh.boxes_m) <= len(fresh.structure)
    _valid_boxes(fresh.boxes_m, lib)
    assert fresh.note == ("" if drawn_blocks_stand(fresh.boxes_m, lib) else "hidden")


@pytest.mark.parametrize("name", list(DESIGNS))
def test_designs_adapt_to_random_libraries(libraries, name):
    made = 0
    hidden = 0
    for k, lib in enumerate(libraries):
        fresh = design_structure(name, lib, k)
        if fresh is None:
            continue
        made += 1
        hidden += fresh.hidden_needed
        _valid_boxes(fresh.boxes_m, lib)
        xs = [b[1] for b in fresh.boxes_m] + [b[3] for b in fresh.boxes_m]
        assert abs(min(xs) + max(xs)) < 1e-5  # centred
        assert min(b[2] for b in fresh.boxes_m) == 0.0  # on the table
    assert made >= len(libraries) // 3, f"{name}: only {made} of {len(libraries)} libraries"
    if name in HIDDEN_DESIGNS:
        assert hidden >= made - 1  # these are drawn so that they need hidden supports


def test_fresh_structure_falls_back_and_is_seeded(libraries):
    lib = libraries[2]
    a = fresh_structure(lib, 11, "temple")
    b = fresh_structure(lib, 11, "temple")
    assert a.boxes_m == b.boxes_m and a.source == b.source
    sources = {fresh_structure(lib, s).source for s in range(8)}
    assert len(sources) >= 3


@pytest.mark.parametrize("style", EXTRA_STYLES)
def test_extra_styles_render_deterministically(libraries, style):
    lib = libraries[1]
    boxes = fresh_structure(lib, 3, "arch").boxes_m
    kw = dict(style=style, seed=4, rotation_deg=8.0, arrows=True, dimensions=True, page_px=700)
    a, b, c = render_sketch(boxes, lib, **kw), render_sketch(boxes, lib, **kw), render_sketch(boxes, lib, **(kw | {"seed": 5}))
    assert np.array_equal(a.image, b.image) and a.boxes_px == b.boxes_px
    assert a.image.shape != c.image.shape or not np.array_equal(a.image, c.image)
    assert max(a.image.shape[:2]) == 700
    assert a.labelled == (style in LABELLED_STYLES)
    grey = cv2.cvtColor(a.image, cv2.COLOR_BGR2GRAY).astype(float)
    assert (grey < np.median(grey) - 25).sum() > 300  # strokes on the surface
    entry = a.manifest_entry("x.png")
    json.dumps(entry)
    assert entry["extras"]["page_px"] == 700 and "pen" in entry["extras"]
    # every box, turned with the sheet, lies on the page
    h, w = a.image.shape[:2]
    corners = np.array([[x, y] for _, x0, y0, x1, y1 in a.drawn_px for x, y in ((x0, y0), (x1, y1), (x0, y1), (x1, y0))])
    turned = corners @ a.rotation_matrix[:, :2].T + a.rotation_matrix[:, 2]
    assert turned.min() >= 0 and (turned[:, 0] <= w).all() and (turned[:, 1] <= h).all()
    if not a.labelled:
        chroma = a.image.astype(int).max(axis=2) - a.image.astype(int).min(axis=2)
        assert np.percentile(chroma, 99) < 60 or style == "ballpoint"  # dark ink (a ballpoint may be blue)


@pytest.mark.parametrize("paper", EXTRA_PAPERS)
def test_extra_papers_and_page_sizes(libraries, paper):
    lib = libraries[4]
    boxes = fresh_structure(lib, 1, "gate").boxes_m
    for page in (300, 2500):
        r = render_sketch(boxes, lib, style="pencil" if paper == "grid" else "ink", paper=paper, seed=2, page_px=page,
                          rotation_deg=-10.0)
        assert max(r.image.shape[:2]) == page and r.paper == paper
        px = np.array([b[1:] for b in r.boxes_px])
        m = np.array([b[1:] for b in r.boxes_m])
        if paper != "whiteboard":  # one scale (a slanted whiteboard photo is not)
            np.testing.assert_allclose(px[:, 2] - px[:, 0], (m[:, 2] - m[:, 0]) * r.px_per_m, rtol=0.01, atol=1.0)
    assert render_sketch(boxes, lib, style="tablet", seed=1).paper == "screen"
    assert render_sketch(boxes, lib, style="tablet", seed=1).jpeg_quality == 100


def test_sloppy_hatching_is_recorded(libraries):
    lib = libraries[0]
    boxes = fresh_structure(lib, 2, "step-pyramid").boxes_m
    r = render_sketch(boxes, lib, style="sloppy", seed=3, hatching=True)
    assert r.extras["hatched"] and all(0 <= i < len(boxes) for i in r.extras["hatched"])
    assert "hatched" not in render_sketch(boxes, lib, style="sloppy", seed=3, hatching=False).extras


def test_bad_extra_options_are_refused(libraries):
    lib = libraries[0]
    boxes = fresh_structure(lib, 2, "arch").boxes_m
    with pytest.raises(ValueError, match="page_px"):
        render_sketch(boxes, lib, style="tablet", page_px=100)
    with pytest.raises(ValueError, match="style"):
        render_sketch(boxes, lib, style="crayon-ink")


def _benchmark():
    import importlib.util

    spec = importlib.util.spec_from_file_location("generalisation", REPO / "benchmarks" / "generalisation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _check_report(out: Path, n: int) -> dict:
    manifest = json.loads((out / "manifest.json").read_text())
    dev_keys = set(json.loads((REPO / "tests" / "data" / "dev" / "manifest.json").read_text())[0])
    assert len(manifest) == n and all(dev_keys <= set(e) for e in manifest)
    for e in manifest:
        assert (out / e["file"]).is_file() and (out / e["library_file"]).is_file()
        BlockLibrary.load(out / e["library_file"])
    report = json.loads((out / "report.json").read_text())
    assert len(report["sketches"]) == n
    for rec in report["sketches"]:
        assert rec["outcome"] in ("ok", "refused", "traceback")
        assert 0 <= rec["n_matched"] <= min(rec["n_true"], rec["n_found"])
    assert report["tracebacks"] + report["refusals"] <= n
    assert (out / "report.md").read_text().startswith("| style |")
    return report


def test_benchmark_parse_only_end_to_end(tmp_path):
    bench = _benchmark()
    assert bench.main(["--n", "2", "--seed", "3", "--out", str(tmp_path), "--workers", "1", "--parse-only"]) == 0
    report = _check_report(tmp_path, 2)
    assert report["parse_only"] and report["all"]["res drawn"].strip() == "-"
    # the same seed draws the same material
    again = tmp_path / "again"
    bench.main(["--n", "2", "--seed", "3", "--out", str(again), "--workers", "1", "--parse-only"])
    assert json.loads((again / "manifest.json").read_text()) == json.loads((tmp_path / "manifest.json").read_text())


def test_benchmark_builds_one_sketch(tmp_path):
    bench = _benchmark()
    args = ["--n", "1", "--seed", "4", "--out", str(tmp_path), "--workers", "1", "--sources", "floating",
            "--styles", "tablet", "--candidates", "2", "--no-strict"]
    assert bench.main(args) == 0
    report = _check_report(tmp_path, 1)
    rec = report["sketches"][0]
    assert rec["style"] == "tablet" and rec["source"] == "floating"
    if rec["outcome"] == "ok":
        assert 0.0 <= rec["resemblance_drawn"] <= 1.0 and 0.0 <= rec["stability"] <= 1.0
        assert rec["seconds_build"] > 0
