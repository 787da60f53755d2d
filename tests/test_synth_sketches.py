"""The synthetic sketch renderer: determinism, box geometry, styles, papers, other libraries (its speed:
benchmarks/render_speed.py)."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.errors import LibraryError
from stackitup_drake.synth.sketches import PAPERS, STYLES, render_sketch, save_sketch

BRIDGE = [
    ["column", -0.08, 0.0, -0.05, 0.10],
    ["column", 0.05, 0.0, 0.08, 0.10],
    ["board", -0.09, 0.10, 0.09, 0.12],
    ["cube_s", -0.015, 0.12, 0.015, 0.15],
]
STEPS = [  # side-by-side blocks, a step, and a block floating on hidden supports
    ["block", -0.09, 0.0, -0.03, 0.03],
    ["block", -0.03, 0.0, 0.03, 0.03],
    ["block", 0.03, 0.0, 0.09, 0.03],
    ["bar", -0.06, 0.03, 0.06, 0.06],
    ["cube_s", 0.10, 0.08, 0.13, 0.11],
]
TOWER = [["cube_l", -0.025, 0.0, 0.025, 0.05], ["tall", -0.02, 0.05, 0.02, 0.20], ["cube_s", -0.015, 0.20, 0.015, 0.23]]


@pytest.fixture(scope="module")
def library() -> BlockLibrary:
    return BlockLibrary.default()


@pytest.fixture(scope="module")
def big_library() -> BlockLibrary:
    """Other colours, other names, blocks ten times larger than the toy set."""
    return BlockLibrary.from_dict(
        {
            "name": "big-crates",
            "units": "m",
            "types": {
                "crate": {"size": [0.4, 0.4, 0.4], "color": "#2a9d8f", "mass": 5.0},
                "plank": {"size": [1.6, 0.3, 0.1], "color": "#e9c46a", "mass": 4.0},
                "post": {"size": [0.2, 0.2, 0.9], "color": "#6a040f", "mass": 3.0},
            },
        }
    )


def _boxes(rendered) -> np.ndarray:
    return np.array([b[1:] for b in rendered.boxes_px], dtype=float)


def test_same_seed_same_pixels_and_other_seed_other_pixels(library):
    a = render_sketch(BRIDGE, library, style="marker-fill", seed=3, paper="lined")
    b = render_sketch(BRIDGE, library, style="marker-fill", seed=3, paper="lined")
    c = render_sketch(BRIDGE, library, style="marker-fill", seed=4, paper="lined")
    assert np.array_equal(a.image, b.image)
    assert a.boxes_px == b.boxes_px and a.drawn_px == b.drawn_px
    assert a.image.shape != c.image.shape or not np.array_equal(a.image, c.image)


@pytest.mark.parametrize("boxes", [BRIDGE, STEPS, TOWER])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_boxes_px_are_boxes_m_at_one_scale(library, boxes, seed):
    r = render_sketch(boxes, library, seed=seed)
    px, m = _boxes(r), np.array([b[1:] for b in boxes], dtype=float)
    s = r.px_per_m
    assert 1300 * 0.999 <= s <= 1600 * 1.001  # toy structures: the dev sketches' scale
    np.testing.assert_allclose(px[:, 2] - px[:, 0], (m[:, 2] - m[:, 0]) * s, atol=0.15)
    np.testing.assert_allclose(px[:, 3] - px[:, 1], (m[:, 3] - m[:, 1]) * s, atol=0.15)
    np.testing.assert_allclose(px[:, 0] - m[:, 0] * s, px[0, 0] - m[0, 0] * s, atol=0.15)  # one x origin
    np.testing.assert_allclose(px[:, 3] + m[:, 1] * s, px[0, 3] + m[0, 1] * s, atol=0.15)  # one ground line
    assert [b[0] for b in r.boxes_px] == [b[0] for b in boxes]
    assert r.boxes_m == boxes


def test_given_px_per_m_is_used(library):
    r = render_sketch(TOWER, library, px_per_m=2000.0, seed=1)
    assert r.px_per_m == 2000.0
    assert r.boxes_px[1][4] - r.boxes_px[1][2] == pytest.approx(0.15 * 2000.0, abs=0.15)


@pytest.mark.parametrize("style", STYLES)
@pytest.mark.parametrize("paper", PAPERS)
def test_every_style_and_paper_renders(library, style, paper):
    r = render_sketch(STEPS, library, style=style, paper=paper, seed=5)
    img = r.image
    assert img.dtype == np.uint8 and img.ndim == 3 and img.shape[2] == 3
    assert 360 <= min(img.shape[:2]) and max(img.shape[:2]) <= 900
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    paper_level = np.median(grey)
    assert paper_level > 150  # a light sheet ...
    assert (grey < paper_level - 40).sum() > 500  # ... with clearly visible strokes on it
    assert r.style == style and r.paper == paper and r.seed == 5
    assert r.labelled == (style in ("marker", "marker-fill"))
    assert 70 <= r.jpeg_quality <= 90


@pytest.mark.parametrize("style", ["marker", "marker-fill"])
def test_marker_strokes_carry_the_type_colours(library, style):
    r = render_sketch(BRIDGE, library, style=style, seed=2, label=False, stray_marks=False)
    pixels = r.image.reshape(-1, 3).astype(int)
    for name in ("column", "board", "cube_s"):
        red, green, blue = library[name].rgb
        near = np.abs(pixels - [blue, green, red]).max(axis=1) < 40
        assert near.sum() > 50, name


def test_ink_and_pencil_are_colourless(library):
    for style in ("ink", "pencil"):
        img = render_sketch(BRIDGE, library, style=style, seed=1).image.astype(int)
        chroma = img.max(axis=2) - img.min(axis=2)
        assert np.percentile(chroma, 99.9) < 25, style


def test_another_library_renders_at_a_sketch_size(big_library):
    boxes = [
        ["post", -0.7, 0.0, -0.5, 0.9],
        ["post", 0.5, 0.0, 0.7, 0.9],
        ["plank", -0.8, 0.9, 0.8, 1.0],
        ["crate", -0.2, 1.0, 0.2, 1.4],
    ]
    for style in ("marker", "marker-fill"):
        r = render_sketch(boxes, big_library, style=style, seed=9)
        width_px = r.boxes_px[2][3] - r.boxes_px[2][1]
        assert 100 <= width_px <= 500  # a few hundred pixels, whatever the blocks' real size
        assert r.px_per_m == pytest.approx(width_px / 1.6, rel=1e-3)
        teal = np.abs(r.image.reshape(-1, 3).astype(int) - [0x8F, 0x9D, 0x2A]).max(axis=1) < 40
        assert teal.sum() > 30


@pytest.mark.parametrize("seed", range(12))
def test_intended_boxes_lie_inside_the_image(library, seed):
    boxes = (BRIDGE, STEPS, TOWER)[seed % 3]
    r = render_sketch(boxes, library, style=STYLES[seed % 4], paper=PAPERS[seed % 3], seed=seed)
    h, w = r.image.shape[:2]
    for b in (_boxes(r), np.array([d[1:] for d in r.drawn_px], dtype=float)):
        corners = np.concatenate([b[:, [0, 1]], b[:, [2, 3]], b[:, [0, 3]], b[:, [2, 1]]])
        turned = np.c_[corners, np.ones(len(corners))] @ r.rotation_matrix.T
        assert (turned >= 10).all() and (turned[:, 0] <= w - 10).all() and (turned[:, 1] <= h - 10).all()


def test_rotation_defaults_to_a_few_degrees(library):
    angles = [render_sketch(TOWER, library, seed=s).rotation_deg for s in range(20)]
    assert all(abs(a) <= 3.0 for a in angles) and len(set(angles)) == 20
    assert render_sketch(TOWER, library, seed=0, rotation_deg=0.0).rotation_deg == 0.0


def test_strokes_follow_the_drawn_boxes(library):
    """With no extras and no rotation, every dark pixel lies near an edge of a drawn box."""
    r = render_sketch(
        STEPS, library, style="ink", seed=4, rotation_deg=0.0, ground_line=False, label=False, stray_marks=False
    )
    dark = cv2.cvtColor(r.image, cv2.COLOR_BGR2GRAY) < 150
    outline = np.full(dark.shape, 255, np.uint8)
    for _, x0, y0, x1, y1 in r.drawn_px:
        cv2.rectangle(outline, (round(x0), round(y0)), (round(x1), round(y1)), 0, 1)
    distance = cv2.distanceTransform(outline, cv2.DIST_L2, 5)
    assert dark.sum() > 1000
    assert distance[dark].max() <= 12  # overshoot (up to 8 px), wobble and pen width


def test_drawing_jitter_is_a_few_percent_and_zero_when_clean(library):
    ratios = []
    for seed in range(20):
        r = render_sketch(STEPS, library, seed=seed)
        px, drawn = _boxes(r), np.array([d[1:] for d in r.drawn_px], dtype=float)
        ratios.append((drawn[:, 2:] - drawn[:, :2]) / (px[:, 2:] - px[:, :2]))
    ratios = np.concatenate(ratios)
    assert 0.02 < ratios.std() < 0.1 and np.abs(ratios - 1).max() < 0.2
    clean = render_sketch(STEPS, library, seed=0, sloppiness=0.0)
    np.testing.assert_allclose(np.array([d[1:] for d in clean.drawn_px]), _boxes(clean), atol=0.11)


def test_save_sketch_png_is_lossless_and_jpeg_readable(library, tmp_path: Path):
    r = render_sketch(BRIDGE, library, seed=1)
    save_sketch(r, tmp_path / "a" / "sketch.png")
    assert np.array_equal(cv2.imread(str(tmp_path / "a" / "sketch.png")), r.image)
    save_sketch(r, tmp_path / "sketch.jpg")
    assert cv2.imread(str(tmp_path / "sketch.jpg")).shape == r.image.shape
    with pytest.raises(ValueError, match="extension"):
        save_sketch(r, tmp_path / "sketch.bmp")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "sketch.jpg"]  # no temporary files left


def test_manifest_entry_has_the_dev_manifest_keys(library):
    dev = Path(__file__).resolve().parent / "data" / "dev" / "manifest.json"
    keys = set(json.loads(dev.read_text())[0])
    entry = render_sketch(BRIDGE, library, seed=0).manifest_entry("x.png", case="bridge")
    assert keys <= set(entry)
    json.dumps(entry)


def test_bad_input_is_refused(library):
    with pytest.raises(ValueError, match="style"):
        render_sketch(BRIDGE, library, style="crayon")
    with pytest.raises(ValueError, match="paper"):
        render_sketch(BRIDGE, library, paper="napkin")
    with pytest.raises(ValueError, match="empty"):
        render_sketch([], library)
    with pytest.raises(LibraryError, match="no block type"):
        render_sketch([["girder", 0, 0, 1, 1]], library)
    with pytest.raises(ValueError, match="x0 < x1"):
        render_sketch([["cube_s", 0.03, 0, 0.0, 0.03]], library)
    with pytest.raises(ValueError, match="below the table"):
        render_sketch([["cube_s", 0.0, -0.01, 0.03, 0.02]], library)
    with pytest.raises(ValueError, match="px_per_m"):
        render_sketch(BRIDGE, library, px_per_m=-5.0)
