"""Sketch reading: raster detection on the real development sketches, on rendered sketches from other block
libraries and papers, the type / scale fit, the vector reader, the output conventions and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.errors import SketchError
from stackitup_drake.sketch.block_types import assign_types, ciede2000, fit_types, hex_to_lab
from stackitup_drake.sketch.model import Sketch, match_boxes
from stackitup_drake.sketch.reader import read_sketch, read_sketch_detailed
from stackitup_drake.viz.detections import detections_image
from stackitup_drake.viz.images import write_png

DEV = Path(__file__).resolve().parent / "data" / "dev"  # the suite's own sketches (tests/data/README.md)
MANIFEST = json.loads((DEV / "manifest.json").read_text())

OTHER = {  # other names, colours (one of them near-black) and sizes than the default library
    "name": "workshop",
    "units": "m",
    "types": {
        "brick": {"size": [0.08, 0.04, 0.04], "color": "#d62828", "mass": 0.2},
        "half": {"size": [0.04, 0.04, 0.04], "color": "#003049", "mass": 0.1},
        "slab": {"size": [0.16, 0.08, 0.02], "color": "#f77f00", "mass": 0.3},
        "pillar": {"size": [0.04, 0.04, 0.16], "color": "#1b998b", "mass": 0.3},
        "beam": {"size": [0.32, 0.04, 0.04], "color": "#6a4c93", "mass": 0.6},
        "dark": {"size": [0.06, 0.06, 0.06], "color": "#111111", "mass": 0.3},
    },
}
# A bridge with a half brick on top and a brick beside it, in the workshop library (metres).
WORKSHOP_BRIDGE = [
    ["pillar", -0.14, 0.0, -0.10, 0.16],
    ["pillar", 0.10, 0.0, 0.14, 0.16],
    ["beam", -0.16, 0.16, 0.16, 0.20],
    ["half", -0.02, 0.20, 0.02, 0.24],
    ["brick", 0.18, 0.0, 0.26, 0.04],
]


@pytest.fixture(scope="module")
def library() -> BlockLibrary:
    return BlockLibrary.default()


@pytest.fixture(scope="module")
def workshop() -> BlockLibrary:
    return BlockLibrary.from_dict(OTHER, source="workshop")


def _match(truth: list[list], sketch: Sketch, min_iou: float = 0.5) -> list[tuple[int, int, float]]:
    """One-to-one (true index, found index, IoU) pairs at IoU >= min_iou."""
    return match_boxes(np.array([t[1:] for t in truth], float), sketch.boxes_px(), min_iou)


# ----------------------------------------------------------------------------------------------- dev sketches


@pytest.mark.parametrize("entry", MANIFEST, ids=[e["file"] for e in MANIFEST])
def test_dev_sketch_detections_match_the_manifest(entry, library):
    sketch = read_sketch(DEV / entry["file"], library)
    pairs = _match(entry["boxes_px"], sketch)
    assert len(pairs) == len(entry["boxes_px"]) == len(sketch.boxes), (sketch.boxes_px(), entry["boxes_px"])
    if entry["labelled"]:  # colour carries the type: every one must be right
        assert [sketch.boxes[c].type for _, c, _ in pairs] == [entry["boxes_px"][r][0] for r, _, _ in pairs]


def test_dev_types_and_scale(library):
    right = {True: 0, False: 0}
    total = {True: 0, False: 0}
    for entry in MANIFEST:
        reading = read_sketch_detailed(DEV / entry["file"], library)
        sketch = reading.sketch
        assert reading.mode == ("colour" if entry["labelled"] else "shape"), entry["file"]
        for r, c, _ in _match(entry["boxes_px"], sketch):
            total[entry["labelled"]] += 1
            right[entry["labelled"]] += sketch.boxes[c].type == entry["boxes_px"][r][0]
        # The scale: the manifest's boxes in pixels against the same boxes in metres.
        px = np.array([b[1:] for b in entry["boxes_px"]], float)
        m = np.array([b[1:] for b in entry["boxes_m"]], float)
        true_scale = np.median(np.concatenate([(m[:, 2] - m[:, 0]) / (px[:, 2] - px[:, 0]),
                                               (m[:, 3] - m[:, 1]) / (px[:, 3] - px[:, 1])]))
        assert sketch.scale_m_per_px == pytest.approx(true_scale, rel=0.15), entry["file"]
    assert right[True] / total[True] >= 0.98
    assert right[False] / total[False] >= 0.90


def test_output_frame_conventions(library):
    sketch = read_sketch(DEV / "temple--ink.jpg", library)
    bm = sketch.boxes_m()
    assert [b.id for b in sketch.boxes] == list(range(len(sketch.boxes)))
    assert bm[:, 1].min() == pytest.approx(0.0, abs=1e-9)  # the table at z = 0
    assert bm[:, 0].min() == pytest.approx(-bm[:, 2].max(), abs=1e-9)  # x = 0 at the centre of the extent
    assert np.all(bm[:, 3] > bm[:, 1]) and np.all(bm[:, 2] > bm[:, 0])
    bottoms = bm[:, 1]
    assert np.all(np.diff(bottoms) >= -0.25 * np.median(bm[:, 3] - bm[:, 1]))  # bottom to top
    # The four columns stand on the table, left to right, before anything above them.
    assert sketch.types[:4] == ["column"] * 4 and np.all(np.diff(bm[:4, 0]) > 0)
    # Metric boxes are the pixel boxes at the fitted scale.
    px = sketch.boxes_px()
    np.testing.assert_allclose(bm[:, 2] - bm[:, 0], (px[:, 2] - px[:, 0]) * sketch.scale_m_per_px, rtol=1e-9)
    again = Sketch.from_dict(json.loads(json.dumps(sketch.to_dict())))
    assert again.types == sketch.types and again.scale_m_per_px == sketch.scale_m_per_px


def test_uneven_light_noise_and_rotation(library, tmp_path):
    """A dev sketch photographed badly: a light gradient, a colour cast, sensor noise and a 7 degree turn."""
    entry = next(e for e in MANIFEST if e["file"] == "temple--marker.jpg")
    img = cv2.imread(str(DEV / entry["file"])).astype(np.float32)
    h, w = img.shape[:2]
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    light = 0.55 + 0.45 * (xx / w) * (1 - 0.4 * yy / h)
    img = img * light[:, :, None] * np.array([0.9, 1.0, 1.05], np.float32)
    img += np.random.default_rng(0).normal(0, 5, img.shape).astype(np.float32)
    rot = cv2.getRotationMatrix2D((w / 2, h / 2), 7.0, 1.0)
    img = cv2.warpAffine(np.clip(img, 0, 255).astype(np.uint8), rot, (w, h), borderMode=cv2.BORDER_REPLICATE)
    path = tmp_path / "bad_photo.jpg"
    cv2.imwrite(str(path), img, [cv2.IMWRITE_JPEG_QUALITY, 80])
    reading = read_sketch_detailed(path, library)
    assert reading.angle_deg == pytest.approx(7.0, abs=1.0)
    pairs = _match(entry["boxes_px"], reading.sketch)
    assert len(pairs) == len(entry["boxes_px"]) == len(reading.sketch.boxes)
    assert all(reading.sketch.boxes[c].type == entry["boxes_px"][r][0] for r, c, _ in pairs)


def test_large_photo_is_read_at_working_resolution_and_mapped_back(library, tmp_path):
    entry = next(e for e in MANIFEST if e["file"] == "bridge--marker-fill.jpg")
    img = cv2.imread(str(DEV / entry["file"]))
    k = 8
    big = cv2.resize(img, None, fx=k, fy=k, interpolation=cv2.INTER_CUBIC)  # ~3200 x 2900 px
    path = tmp_path / "big.jpg"
    cv2.imwrite(str(path), big, [cv2.IMWRITE_JPEG_QUALITY, 85])
    sketch = read_sketch(path, library)
    truth = [[b[0], *((np.array(b[1:]) + 0.5) * k - 0.5)] for b in entry["boxes_px"]]
    pairs = _match(truth, sketch, min_iou=0.7)
    assert len(pairs) == len(truth) == len(sketch.boxes)  # its speed is measured by benchmarks/parse_dev.py


# ----------------------------------------------------------------------------------------------- rendered


def _render(boxes, lib, tmp_path, name, **kw):
    from stackitup_drake.synth.sketches import render_sketch, save_sketch

    r = render_sketch(boxes, lib, **kw)
    path = tmp_path / f"{name}.jpg"
    save_sketch(r, path)
    return r, path


@pytest.mark.parametrize(
    "style, paper, rotation",
    [("marker", "plain", 0.0), ("marker-fill", "lined", -5.0), ("ink", "photo", 6.0),
     ("pencil", "lined", 3.0), ("marker", "photo", -8.0), ("ink", "lined", 0.0)],
)
def test_rendered_sketch_from_another_library(workshop, tmp_path, style, paper, rotation):
    pytest.importorskip("stackitup_drake.synth.sketches")
    r, path = _render(WORKSHOP_BRIDGE, workshop, tmp_path, f"{style}-{paper}", style=style, paper=paper,
                      seed=11, rotation_deg=rotation, label=True, stray_marks=True)
    reading = read_sketch_detailed(path, workshop)
    sketch = reading.sketch
    pairs = _match(r.drawn_px, sketch, min_iou=0.6)
    assert len(pairs) == len(r.drawn_px) == len(sketch.boxes), (style, paper, sketch.boxes_px(), r.drawn_px)
    types = [sketch.boxes[c].type for _, c, _ in pairs]
    assert types == [r.drawn_px[i][0] for i, _, _ in pairs]
    assert reading.mode == ("colour" if r.labelled else "shape")
    if rotation:
        assert reading.angle_deg == pytest.approx(rotation, abs=0.6)
    assert sketch.scale_m_per_px == pytest.approx(1.0 / r.px_per_m, rel=0.15)


def test_ink_sketch_with_a_near_black_library_colour_reads_by_shape(workshop, tmp_path):
    """The workshop library has a type drawn in #111111; an ink sketch must not make every block that type."""
    pytest.importorskip("stackitup_drake.synth.sketches")
    _, path = _render(WORKSHOP_BRIDGE, workshop, tmp_path, "ink", style="ink", seed=4, rotation_deg=0.0)
    reading = read_sketch_detailed(path, workshop)
    assert reading.mode == "shape"
    assert sorted(reading.sketch.types) == sorted(b[0] for b in WORKSHOP_BRIDGE)


def test_colour_no_type_has_is_an_error(workshop, tmp_path):
    pytest.importorskip("stackitup_drake.synth.sketches")
    recoloured = json.loads(json.dumps(OTHER))
    for spec, colour in zip(recoloured["types"].values(), ["#00b4ff", "#ff00c8", "#9dff00", "#ffe600", "#00ffa0",
                                                           "#7a7a7a"]):
        spec["color"] = colour
    drawn_with = BlockLibrary.from_dict(recoloured)
    _, path = _render(WORKSHOP_BRIDGE[:3], drawn_with, tmp_path, "wrong", style="marker", seed=2)
    with pytest.raises(SketchError, match=r"outlined in #[0-9a-f]{6}.*not the colour of any block type"):
        read_sketch(path, workshop)


TRIO = BlockLibrary.from_dict({"name": "trio", "units": "m", "types": {
    "cube": {"size": [0.03, 0.03, 0.03], "color": "#e6194b", "mass": 0.03},
    "plank": {"size": [0.18, 0.03, 0.03], "color": "#f58231", "mass": 0.1},
    "post": {"size": [0.03, 0.03, 0.12], "color": "#4363d8", "mass": 0.1},
}})
TRIO_BRIDGE = [["post", -0.09, 0.0, -0.06, 0.12], ["post", 0.06, 0.0, 0.09, 0.12],
               ["plank", -0.09, 0.12, 0.09, 0.15], ["cube", -0.015, 0.15, 0.015, 0.18]]


def test_drifted_outline_colour_takes_its_clearly_nearest_type_with_a_warning(tmp_path, capsys):
    """Posts drawn in a cyan 26 colour units off the library's blue (and far from the other types) are read
    as posts, with a warning and a lowered confidence; the sketch is not refused."""
    drifted = TRIO.to_dict()
    drifted["types"]["post"]["color"] = "#30c0e8"
    _, path = _render(TRIO_BRIDGE, BlockLibrary.from_dict(drifted), tmp_path, "drifted", style="marker", seed=3)
    sketch = read_sketch(path, TRIO)
    assert sorted(sketch.types) == sorted(b[0] for b in TRIO_BRIDGE)
    posts = [b for b in sketch.boxes if b.type == "post"]
    assert len(posts) == 2 and all(b.confidence < 0.9 for b in posts)
    assert sum("off every type's colour" in w and "post" in w for w in sketch.warnings) == 2
    assert all(b.confidence > 0.9 for b in sketch.boxes if b.type != "post")
    # `stackitup parse` says so on stderr and writes the warnings into sketch.json
    from stackitup_drake.cli import main

    (tmp_path / "trio.json").write_text(json.dumps(TRIO.to_dict()))
    assert main(["parse", str(path), "--library", str(tmp_path / "trio.json"), "--out", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert err.count("stackitup parse: warning:") == 2 and "read as the nearest, post" in err
    assert len(json.loads((tmp_path / "out" / "sketch.json").read_text())["warnings"]) == 2


def test_one_pen_of_a_colour_no_type_has_reads_the_types_from_the_shapes():
    """A sketch drawn entirely in a blue ballpoint, with no blue type in the library: a pen, not labels."""
    lib = BlockLibrary.from_dict({"name": "warm", "units": "m", "types": {
        "cube": {"size": [0.03, 0.03, 0.03], "color": "#e6194b", "mass": 0.03},
        "plank": {"size": [0.18, 0.03, 0.03], "color": "#f58231", "mass": 0.1},
        "post": {"size": [0.03, 0.03, 0.12], "color": "#3cb44b", "mass": 0.1}}})
    pen = hex_to_lab(["#1f3fbf"])[0] + np.random.default_rng(0).normal(0, 1.5, (3, 3))
    fit = assign_types(np.array([[30, 30], [180, 30], [30, 120]], float), pen, lib)
    assert fit.types == ["cube", "plank", "post"] and fit.mode == "shape"
    assert len(fit.warnings) == 1 and "the colour of no block type" in fit.warnings[0]


def test_colour_and_shape_together_decide_the_type():
    """Cubes drawn 1:1 in a red drifted towards the orange of a 6:1 plank are cubes (the shape decides
    between the two near colours); a box whose shape fits no type of a plausible colour keeps its colour's
    type with a low confidence and a warning. Far colours never trade for shape."""
    red, orange, blue = hex_to_lab(["#e6194b", "#f58231", "#4363d8"])
    reddish = red + 0.65 * (orange - red)  # nearer orange than red
    sizes = np.array([[30, 30], [31, 29], [180, 30], [30, 120]], float)
    fit = assign_types(sizes, np.array([reddish, reddish, orange, blue]), TRIO)
    assert fit.types == ["cube", "cube", "plank", "post"]
    assert len(fit.warnings) == 2 and all("read as cube" in w for w in fit.warnings)
    assert 0.3 < fit.confidence[0] < 0.9 and fit.confidence[2] > 0.9
    # a blue box drawn 1:1: no type of a colour near blue is 1:1, so it stays a post, in doubt
    fit = assign_types(np.array([[30, 30], [180, 30], [30, 120]], float), np.array([blue, orange, blue]), TRIO)
    assert fit.types == ["post", "plank", "post"]
    assert fit.confidence[0] <= 0.3 and fit.confidence[2] > 0.9
    assert len(fit.warnings) == 1 and "low confidence" in fit.warnings[0]


CRATES = BlockLibrary.from_dict({"name": "big-crates", "units": "m", "types": {
    "crate": {"size": [0.4, 0.4, 0.4], "color": "#2a9d8f", "mass": 5.0},
    "plank": {"size": [1.6, 0.3, 0.1], "color": "#e9c46a", "mass": 4.0},
    "post": {"size": [0.2, 0.2, 0.9], "color": "#6a040f", "mass": 3.0},
}})


def test_a_tilted_plank_drawn_across_the_tops_of_its_crates_is_read_whole(tmp_path):
    """The crates' top edges run through the plank drawn a little tilted over them, cutting its interior
    into pieces (and the plank's bottom edge cuts the crates' tops off): each colour's strokes alone close
    each block's own outline, so all four blocks are read whole, with no piece left over."""
    page = np.full((420, 700, 3), 245, np.uint8)
    teal, yellow = (143, 157, 42), (106, 196, 233)  # BGR of the crate and plank colours
    for x0 in (110, 230, 350):
        cv2.rectangle(page, (x0, 186), (x0 + 120, 306), teal, 5, cv2.LINE_AA)
    cv2.polylines(page, [np.array([[80, 178], [560, 166], [561, 196], [81, 208]], np.int32)], True, yellow, 5,
                  cv2.LINE_AA)
    cv2.imwrite(str(tmp_path / "plank.png"), page)
    sketch = read_sketch(tmp_path / "plank.png", CRATES)
    assert sorted(sketch.types) == ["crate", "crate", "crate", "plank"]
    crates = sorted((b for b in sketch.boxes if b.type == "crate"), key=lambda b: b.box_px[0])
    for b, x0 in zip(crates, (110, 230, 350)):
        assert b.box_px[0] == pytest.approx(x0, abs=3) and b.box_px[1] == pytest.approx(186, abs=4)
    (plank,) = (b for b in sketch.boxes if b.type == "plank")
    assert plank.box_px[2] - plank.box_px[0] > 470


ENCLOSURE = [["board", -0.09, 0.0, 0.09, 0.02],  # two towers on a board under a roof: a 12 x 6 cm space
             ["cube_s", -0.09, 0.02, -0.06, 0.05], ["cube_s", -0.09, 0.05, -0.06, 0.08],
             ["cube_s", 0.06, 0.02, 0.09, 0.05], ["cube_s", 0.06, 0.05, 0.09, 0.08],
             ["board", -0.09, 0.08, 0.09, 0.10]]


@pytest.mark.parametrize("style, seed", [("ink", 0), ("ink", 1), ("marker", 0), ("marker", 2), ("pencil", 0)])
def test_the_space_walled_in_by_blocks_is_not_a_block(library, tmp_path, style, seed):
    """Between the towers, under the roof and over the base lies a closed space the size of no block type:
    it is walled in on all four sides by other blocks' edges, so it is judged like a strip, and dropped."""
    _, path = _render(ENCLOSURE, library, tmp_path, f"{style}-{seed}", style=style, seed=seed)
    assert sorted(read_sketch(path, library).types) == sorted(b[0] for b in ENCLOSURE)


SMALL = BlockLibrary.from_dict({"name": "small", "units": "m", "types": {
    "cube": {"size": [0.013, 0.013, 0.013], "color": "#dca84a", "mass": 0.01},
    "bar": {"size": [0.178, 0.06, 0.023], "color": "#00a0e2", "mass": 0.1},
}})
_C = 0.013  # towers of 13 mm cubes under and on a bar
SMALL_TOWERS = ([["cube", -0.089, k * _C, -0.089 + _C, (k + 1) * _C] for k in range(3)]
                + [["cube", 0.089 - _C, k * _C, 0.089, (k + 1) * _C] for k in range(3)]
                + [["bar", -0.089, 3 * _C, 0.089, 3 * _C + 0.023],
                   ["cube", -0.089, 3 * _C + 0.023, -0.089 + _C, 4 * _C + 0.023],
                   ["cube", 0.089 - _C, 3 * _C + 0.023, 0.089, 4 * _C + 0.023]])


@pytest.mark.parametrize("seed", [0, 2])
def test_small_cubes_drawn_with_a_thick_whiteboard_marker(tmp_path, seed):
    """Cubes 25 px across drawn with a marker 8 px wide leave interiors two stroke widths across, the size
    of a letter's hole: in a tower (one drawing, not a lone glyph) they are blocks, each in its own colour
    though it stands on or under the blue bar."""
    _, path = _render(SMALL_TOWERS, SMALL, tmp_path, f"wb{seed}", style="whiteboard", paper="whiteboard",
                      seed=seed, px_per_m=1900)
    assert sorted(read_sketch(path, SMALL).types) == sorted(b[0] for b in SMALL_TOWERS)


@pytest.mark.parametrize("library_seed, seed, rotation, page, n_blocks, label", [
    (37, 349336916, -1.018, 1633, 7, True),  # the fresh benchmark's grid sketches 214 and 119 of seed 2
    (44, 1519009077, -1.391, 1820, 5, False),
])
def test_grid_papers_major_lines_are_not_block_outlines(tmp_path, library_seed, seed, rotation, page, n_blocks, label):
    """On grid paper every fifth line is stronger: the first pass removes the fine lines and leaves those,
    which then tile the page with block-sized cells (20 and 28 extra boxes). A second pass over what is left
    takes them by their colour; the drawing stays."""
    from stackitup_drake.synth.fresh import fresh_structure, random_library
    from stackitup_drake.synth.sketches import render_sketch, save_sketch

    lib = random_library(np.random.default_rng([2, 1, library_seed]), name="fresh")
    fresh = fresh_structure(lib, seed, "generator", n_blocks=n_blocks)
    r = render_sketch(fresh.boxes_m, lib, style="pencil", seed=seed, paper="grid", rotation_deg=rotation,
                      label=label, arrows=not label, dimensions=True, page_px=page)
    save_sketch(r, tmp_path / "grid.jpg")
    found = read_sketch(tmp_path / "grid.jpg", lib)
    assert len(r.boxes_px) - 2 <= len(found.boxes) <= len(r.boxes_px)


# ----------------------------------------------------------------------------------------------- type fit


def _sizes(lib: BlockLibrary, names: list[str], px_per_m: float, noise: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    wh = np.array([[lib[n].size[0], lib[n].size[2]] for n in names]) * px_per_m
    return wh * np.exp(rng.normal(0, noise, wh.shape))


def test_fit_recovers_types_and_scale(library):
    names = ["column", "column", "board", "cube_s", "tall", "bar", "block", "cube_l", "long"]
    for seed in range(5):
        fit = fit_types(_sizes(library, names, 1450.0, 0.05, seed), library)
        assert fit.types == names
        assert fit.scale == pytest.approx(1 / 1450.0, rel=0.06)
        assert np.all(fit.confidence > 0.3) and fit.confidence.mean() > 0.8


def test_fit_is_unsure_when_the_scale_is_ambiguous(library):
    fit = fit_types(_sizes(library, ["cube_l"], 1450.0, 0.0, 0), library)
    assert fit.types[0] in ("cube_s", "cube_l") and fit.confidence[0] < 0.2
    # With a column beside it the cube's size is pinned down.
    fit = fit_types(_sizes(library, ["cube_l", "column"], 1450.0, 0.0, 0), library)
    assert fit.types == ["cube_l", "column"] and fit.confidence[0] > 0.5


def test_fit_with_known_types_and_a_scale_prior(library):
    sizes = _sizes(library, ["cube_l", "cube_l"], 1000.0, 0.0, 0)
    fit = fit_types(sizes, library, known=["cube_l", None])
    assert fit.types == ["cube_l", "cube_l"] and fit.scale == pytest.approx(1e-3, rel=1e-3)
    fit = fit_types(sizes, library, scale_prior=(0.03 / 50.0, 0.2))  # 50 px cubes, the prior says 3 cm
    assert fit.types == ["cube_s", "cube_s"]


def test_colour_matching(library):
    lab = hex_to_lab([t.color for t in library])
    assert np.allclose(ciede2000(lab, lab), 0.0)
    assert ciede2000(hex_to_lab(["#000000"]), hex_to_lab(["#ffffff"]))[0] > 40
    # Slightly lighter, slightly off-hue marker colours, as a photo shows them, still name their types.
    seen = hex_to_lab(["#f0934c", "#5573cd", "#181364", "#56b754"])
    fit = assign_types(np.array([[75, 75], [45, 150], [60, 220], [170, 45]]), seen, library)
    assert fit.types == ["cube_l", "column", "tall", "bar"] and fit.mode == "colour"
    # Dark grey ink is no library colour (not even navy): types come from the shapes.
    fit = assign_types(np.array([[75, 75], [45, 150]]), hex_to_lab(["#333333", "#3a3a3a"]), library)
    assert fit.mode == "shape"


# ----------------------------------------------------------------------------------------------- vector


def _write(tmp_path: Path, data, name: str = "sketch.json") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


def test_vector_sketch_in_cm_with_y_up(library, tmp_path):
    data = {"units": "cm", "boxes": [
        {"box": [-8, 0, -5, 10]}, {"box": [5, 0, 8, 10], "type": "column"},
        {"box": [-9, 10, 9, 12]}, {"box": [1.5, 12, -1.5, 15]},  # corners in either order
    ]}
    reading = read_sketch_detailed(_write(tmp_path, data), library)
    sketch = reading.sketch
    assert reading.source == "vector" and sketch.image is None
    assert sketch.types == ["column", "column", "board", "cube_s"]
    assert sketch.scale_m_per_px == pytest.approx(0.01, rel=0.05)
    np.testing.assert_allclose(sketch.boxes[2].box_m, [-0.09, 0.10, 0.09, 0.12], atol=0.005)
    assert sketch.boxes[1].confidence == 1.0  # given


def test_vector_bare_list_in_pixels(library, tmp_path):
    boxes = [[100, 160, 145, 300], [300, 160, 345, 300], [90, 130, 355, 160], [200, 86, 245, 130]]
    sketch = read_sketch(_write(tmp_path, boxes), library)
    assert sketch.types == ["column", "column", "board", "cube_s"]
    assert sketch.boxes[0].box_px == [100, 160, 145, 300]  # px, y down: as given
    assert sketch.boxes[0].box_m[1] == pytest.approx(0.0)
    same = read_sketch(_write(tmp_path, [{"box": b} for b in boxes], "objects.json"), library)
    assert same.types == sketch.types


@pytest.mark.parametrize(
    "data, message",
    [
        ("{not json", r"not valid JSON \(line 1"),
        ({"units": "cm"}, r"boxes: missing"),
        ({"boxes": []}, r"boxes: must be a non-empty list"),
        ([[0, 0, 1]], r"boxes\[0\]: must be a list of four numbers"),
        ([{"box": [0, 0, 1, "2"]}], r"boxes\[0\]\.box: must be a list of four numbers"),
        ([{"box": [0, 0, 0, 5]}], r"boxes\[0\]\.box: box has zero width"),
        ([{"box": [0, 0, 1, 1], "type": "plank"}], r"boxes\[0\]\.type: no block type 'plank'"),
        ([{"box": [0, 0, 1, 1], "colour": "red"}], r"boxes\[0\]\.colour: unknown field"),
        ({"unit": "cm", "boxes": [[0, 0, 1, 1]]}, r"unit: unknown field"),
        ({"y_axis": "left", "boxes": [[0, 0, 1, 1]]}, r"y_axis: must be 'down' or 'up'"),
        ({"units": 5, "boxes": [[0, 0, 1, 1]]}, r"units: must be a non-empty string"),
        ("5", r"not an image .* or a vector sketch"),
    ],
)
def test_vector_errors_name_the_file_and_field(library, tmp_path, data, message):
    path = _write(tmp_path, data)
    with pytest.raises(SketchError, match=message) as err:
        read_sketch(path, library)
    text = str(err.value)
    assert "\n" not in text and (str(path) in text)


# ----------------------------------------------------------------------------------------------- bad input


def test_bad_files(library, tmp_path):
    cases = {
        "missing.png": None,
        "empty.png": b"",
        "text.png": b"this is not a picture\n",
        "broken.png": b"\x89PNG\r\n\x1a\n" + b"\x00" * 40,
    }
    for name, content in cases.items():
        path = tmp_path / name
        if content is not None:
            path.write_bytes(content)
        with pytest.raises(SketchError) as err:
            read_sketch(path, library)
        assert str(path) in str(err.value) and "\n" not in str(err.value)


def test_empty_page_and_no_closed_block(library, tmp_path):
    page = np.full((400, 500, 3), 245, np.uint8)
    cv2.imwrite(str(tmp_path / "blank.png"), page)
    with pytest.raises(SketchError, match="empty page"):
        read_sketch(tmp_path / "blank.png", library)
    cv2.line(page, (50, 300), (450, 300), (30, 30, 30), 3)  # a ground line and an open "U"
    cv2.polylines(page, [np.array([[150, 100], [150, 290], [300, 290], [300, 100]])], False, (30, 30, 30), 3)
    cv2.imwrite(str(tmp_path / "open.png"), page)
    with pytest.raises(SketchError, match="no closed block outline"):
        read_sketch(tmp_path / "open.png", library)


def test_letters_and_stray_marks_are_not_blocks(library, tmp_path):
    page = np.full((400, 500, 3), 245, np.uint8)
    cv2.rectangle(page, (150, 150), (300, 300), (40, 40, 40), 3)  # one large cube
    cv2.putText(page, "bobo 88 ad", (40, 60), cv2.FONT_HERSHEY_SIMPLEX, 1.0, (40, 40, 40), 2)
    cv2.circle(page, (420, 250), 12, (40, 40, 40), 2)
    cv2.line(page, (380, 330), (450, 360), (40, 40, 40), 2)
    cv2.imwrite(str(tmp_path / "labelled.png"), page)
    sketch = read_sketch(tmp_path / "labelled.png", library)
    assert len(sketch.boxes) == 1
    np.testing.assert_allclose(sketch.boxes[0].box_px, [150, 150, 300, 300], atol=2.5)


def test_huge_image_is_refused_before_decoding(library, tmp_path):
    path = tmp_path / "huge.png"
    cv2.imwrite(str(path), np.full((20, 20000, 3), 255, np.uint8))  # tiny file, 20000 px wide
    with pytest.raises(SketchError, match=r"20000x20 px; the largest side allowed is 8000"):
        read_sketch(path, library)


# ----------------------------------------------------------------------------------------------- drawing


def test_write_detections_png(library, tmp_path):
    path = DEV / "bridge--ink.jpg"
    sketch = read_sketch(path, library)
    out = tmp_path / "out" / "detections.png"
    write_png(out, detections_image(sketch, path))
    img = cv2.imread(str(out))
    assert img is not None and max(img.shape[:2]) >= 800
    vec = read_sketch(_write(tmp_path, [[0, 0, 3, 10], [0, 10, 18, 12]]), library)
    write_png(tmp_path / "vector.png", detections_image(vec, None, library))
    assert cv2.imread(str(tmp_path / "vector.png")) is not None
    assert not list((tmp_path / "out").glob(".*"))  # no temporary file left behind
