"""Ruled and grid paper: a block edge drawn along a printed line stays when the line goes. Each case is one
sketch of the fresh benchmark (benchmarks/generalisation.py, seed 41), drawn again here from its parameters."""

from __future__ import annotations

import numpy as np
import pytest

from stackitup_drake.sketch.model import match_boxes
from stackitup_drake.sketch.reader import read_sketch


def _draw(tmp_path, library_index, seed, source, rotation, page, n_blocks, arrows, dimensions, label=False):
    from stackitup_drake.synth.fresh import fresh_structure, random_library
    from stackitup_drake.synth.sketches import render_sketch, save_sketch

    lib = random_library(np.random.default_rng([41, 1, library_index]), name="fresh")
    fresh = fresh_structure(lib, seed, source, n_blocks=n_blocks)
    r = render_sketch(fresh.boxes_m, lib, style="pencil", seed=seed, paper="grid", rotation_deg=rotation,
                      label=label, arrows=arrows, dimensions=dimensions, page_px=page)
    path = tmp_path / "fresh.jpg"
    save_sketch(r, path)
    return lib, path, np.array([b[1:] for b in r.drawn_px], float)


@pytest.mark.parametrize("library_index, seed, source, rotation, page, n_blocks, arrows, dimensions, label, least", [
    (16, 1498395111, "generator", -0.236, 1309, 5, True, False, False, 7),  # sketch 028: 6 of 8 read before
    (24, 2080652906, "arch", 4.059, 2269, 6, True, True, True, 4),  # sketch 056: 2 of 5 (and 18 extra) before
])
def test_an_edge_drawn_along_a_grid_line_survives_its_removal(tmp_path, library_index, seed, source, rotation,
                                                               page, n_blocks, arrows, dimensions, label, least):
    """Pencil fainter than the grid's lines in places: where a block edge runs along a line, the line's
    removal left the edge in dashes and the block open. Dense dashes along a line are now the drawn edge."""
    lib, path, truth = _draw(tmp_path, library_index, seed, source, rotation, page, n_blocks, arrows, dimensions,
                             label)
    found = np.array([b.box_px for b in read_sketch(path, lib).boxes], float)
    matched = len(match_boxes(truth, found))
    assert matched >= least and len(found) - matched <= 2


def test_a_turned_grid_page_is_deskewed_to_its_rules(tmp_path):
    """Sketch 175 (a page turned by 9 degrees): the gradient estimate left it 0.8 degrees off, the grid's lines
    were not removed and tiled the page with 27 boxes for the 3 drawn; refined by the sharpest projection of the
    ink, the page angle is the grid's."""
    from stackitup_drake.sketch.raster import detect_boxes

    lib, path, truth = _draw(tmp_path, 29, 886563257, "temple", -8.999, 3335, 10, True, False, label=True)
    assert detect_boxes(path).angle_deg == pytest.approx(-8.999, abs=0.15)
    found = np.array([b.box_px for b in read_sketch(path, lib).boxes], float)
    assert len(match_boxes(truth, found)) == len(truth) and len(found) <= len(truth) + 1
