"""The raster reader on fresh generated sketches (benchmarks/generalisation.py's material): sloppy hands with
hatched blocks, small pages whose thin interiors are all stroke rim, and ruled and grid paper. Each case is one
sketch of the fresh benchmark (seed 11 unless named), drawn again here from its parameters."""

from __future__ import annotations

import numpy as np
import pytest

from stackitup_drake.sketch.model import match_boxes
from stackitup_drake.sketch.raster import detect_boxes
from stackitup_drake.sketch.reader import read_sketch


def _draw(tmp_path, library_index, seed, source, style, paper, rotation, page, n_blocks, label=False, arrows=False,
          dimensions=False, bench_seed=11):
    from stackitup_drake.synth.fresh import fresh_structure, random_library
    from stackitup_drake.synth.sketches import render_sketch, save_sketch

    lib = random_library(np.random.default_rng([bench_seed, 1, library_index]), name="fresh")
    fresh = fresh_structure(lib, seed, source, n_blocks=n_blocks)
    r = render_sketch(fresh.boxes_m, lib, style=style, seed=seed, paper=paper, rotation_deg=rotation, label=label,
                      arrows=arrows, dimensions=dimensions, page_px=page)
    path = tmp_path / "fresh.jpg"
    save_sketch(r, path)
    truth = np.array([b[1:] for b in r.drawn_px], float)
    return lib, path, truth, r


def _scores(path, lib, truth) -> tuple[int, int]:
    found = np.array([b.box_px for b in read_sketch(path, lib).boxes], float)
    return len(match_boxes(truth, found)), len(found)


@pytest.mark.parametrize("library_index, seed, source, rotation, page, n_blocks, arrows, dimensions", [
    (6, 280619287, "twin-towers", -7.317, 1130, 6, True, True),  # sketch 002: two hatched column blocks
    (10, 1339523719, "generator", -6.42, 479, 7, False, False),  # sketch 028: two hatched cubes
])
def test_hatched_blocks_are_read_whole(tmp_path, library_index, seed, source, rotation, page, n_blocks, arrows,
                                       dimensions):
    """Hatching drawn thinner than the outlines cuts a block's interior into strips and triangles: with the
    thin strokes opened away the outline closes the block, which replaces its pieces (before: 7 of 9 and 5 of
    7 blocks read, the hatched ones missed)."""
    lib, path, truth, r = _draw(tmp_path, library_index, seed, source, "sloppy", "photo", rotation, page, n_blocks,
                                arrows=arrows, dimensions=dimensions)
    assert r.extras.get("hatched")
    matched, found = _scores(path, lib, truth)
    assert matched == found == len(truth)


def test_an_open_corner_where_both_strokes_stop_short_is_closed(tmp_path):
    """Seed 97, sketch 060: a cube on a plank whose top edge and left side both stop short of their corner.
    Closing with a square, of any size, cannot bridge that gap (a square outside the corner touches neither
    stroke), so the cube was missed. The level and upright strokes run on along themselves cross there."""
    lib, path, truth, _ = _draw(tmp_path, 1, 1267149431, "arch", "tablet-ink", "screen", 3.077, 2496, 7,
                                bench_seed=97)
    matched, found = _scores(path, lib, truth)
    assert matched == found == len(truth) == 4


def test_slanted_hatching_in_the_outlines_own_pen_is_read(tmp_path):
    """Seed 97, sketch 028: a block hatched at 45 degrees with the outline's own pen, the lines touching each
    other and stopping short of a sloppy outline, so the cells between them break into pieces and no family of
    cells makes up the block, which was missed whole. With the lines at the hatching's own angle taken away and
    the outline's long level and upright strokes kept, the outline closes the block."""
    lib, path, truth, r = _draw(tmp_path, 10, 1757466202, "floating", "sloppy-ink", "plain", 1.231, 885, 5,
                                bench_seed=97)
    assert r.extras.get("hatched")
    matched, found = _scores(path, lib, truth)
    assert matched == found == len(truth) == 2


@pytest.mark.parametrize("library_index, seed, source, style, rotation, page, n_blocks, label, dimensions", [
    (11, 704143257, "overhang", "sloppy-ink", -3.19, 777, 8, True, False),  # sketch 000: 4 of 10 boxes right
    (6, 203846354, "generator", "sloppy", 8.275, 1959, 3, False, True),  # sketch 007: 3 of 6 right
])
def test_hatching_as_wide_as_the_outline_is_read_by_its_cells(tmp_path, library_index, seed, source, style, rotation,
                                                                page, n_blocks, label, dimensions):
    """Seed 51: at the working scale the level hatching is as many pixels wide as the outlines, so no opening
    tells them apart, and each cell between two lines read as a thin block (one hatching stops short of the
    outline on one side: its cells make one comb-shaped hole). The family of long, thin, evenly spaced,
    parallel cells, joined across its lines, is the hatched block."""
    lib, path, truth, r = _draw(tmp_path, library_index, seed, source, style, "plain", rotation, page, n_blocks,
                                label=label, arrows=True, dimensions=dimensions, bench_seed=51)
    assert r.extras.get("hatched")
    matched, found = _scores(path, lib, truth)
    assert matched == found == len(truth)


@pytest.mark.parametrize("library_index, seed, style, paper, rotation, page, n_blocks, label", [
    (14, 725599505, "sloppy-ink", "plain", -7.507, 642, 7, False),  # sketch 022: a post hatched level, 5 of 6 read
    (3, 1613134165, "sloppy", "photo", -3.625, 635, 4, True),  # sketch 030: two columns taken for one, 6 of 8
])
def test_a_narrow_block_hatched_level_is_read_by_its_stack_of_cells(tmp_path, library_index, seed, style, paper,
                                                                     rotation, page, n_blocks, label):
    """Seed 53: across a narrow post the level hatching leaves short cells, no longer than wide, stacked one on
    the next: a stack of many, thin, evenly spaced cells, each inside the box they make up, is the post. Two
    columns side by side are no such family: each sticks out past the other's ends."""
    lib, path, truth, r = _draw(tmp_path, library_index, seed, "generator", style, paper, rotation, page, n_blocks,
                                label=label, bench_seed=53)
    assert r.extras.get("hatched")
    matched, _ = _scores(path, lib, truth)
    assert matched == len(truth)


def test_filled_posts_side_by_side_are_no_hatching(tmp_path):
    """Seed 54, sketch 006: four filled posts drawn flush side by side are alike, thin, evenly spaced upright
    cells, as upright hatching's are; but their interiors are tinted and hatching leaves the paper bare, so
    each stays a post (the cell search, before this check, read them as one hatched block)."""
    lib, path, truth, _ = _draw(tmp_path, 9, 1753576286, "generator", "marker-fill", "photo", -1.591, 1569, 10,
                                label=True, arrows=True, bench_seed=54)
    matched, found = _scores(path, lib, truth)
    assert matched == found == len(truth)


@pytest.mark.parametrize("library_index, seed, source, rotation, page, n_blocks, label, dimensions, least", [
    (15, 1305830340, "generator", 0.249, 696, 3, False, False, 2),  # sketch 034: 0 of 2 read before
    (3, 1298517308, "generator", -8.371, 411, 5, True, True, 4),  # sketch 113: 0 of 5 read before
])
def test_a_sloppy_sketch_is_not_taken_for_a_filled_one(tmp_path, library_index, seed, source, rotation, page,
                                                        n_blocks, label, dimensions, least):
    """Thin interiors, where every pixel is the strokes' blurred rim, and hatching's pieces looked tinted, so
    the sketch was read as a filled one and its untinted (real) blocks dropped as gaps. Fills are now measured
    over the paper's own level and only away from the strokes, and hatching is no fill."""
    lib, path, truth, _ = _draw(tmp_path, library_index, seed, source, "sloppy", "photo", rotation, page, n_blocks,
                                label=label, dimensions=dimensions)
    assert not detect_boxes(path).filled
    matched, _ = _scores(path, lib, truth)
    assert matched >= least


def test_a_plank_cut_by_the_block_on_it_is_read_whole(tmp_path):
    """Sketch 059 (an arch): the brick on the lintel plank is drawn over it, its sides overshooting down
    through the plank, which falls into four pieces; the thin end pieces lie along the columns and were flagged
    as strips and dropped, the middle ones kept as blocks of the wrong size (before: 5 of 6 blocks read, 3
    extra). Each piece misfits the type its colour names, their union fits it: one plank."""
    lib, path, truth, _ = _draw(tmp_path, 21, 449346218, "arch", "sloppy", "plain", -6.166, 531, 3, label=True,
                                arrows=True, dimensions=True)
    matched, found = _scores(path, lib, truth)
    assert matched == found == len(truth)



@pytest.mark.parametrize("mode", ["colour", "shape"])
def test_pieces_flagged_as_strips_join_their_plank(mode):
    """The default library's 'long' plank (240 x 20 mm, at 1 mm/px) in three pieces end to end, two of them
    flagged as strips (thin, along blocks) and dropped, plus a bar elsewhere. In a colour reading each piece's
    misfit is judged against the type its colour names (the plank: off by a factor 3), so the pieces join, even
    when all of them were strips; read by shape, an 80 x 20 px piece is within 0.41 (log) of the 'bar', no
    evidence that the pieces are one block, and they stay as they are."""
    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.sketch.block_types import TypeFit, hex_to_lab
    from stackitup_drake.sketch.reader import _merge_pieces

    lib = BlockLibrary.default()
    colour = {t.name: t.color for t in lib}
    boxes = np.array([[0, 0, 80, 20], [80, 0, 160, 21], [160, 1, 240, 20], [400, 0, 520, 30]], float)
    colours = hex_to_lab([colour["long"]] * 3 + [colour["bar"]])
    fit = TypeFit(["long"] * 3 + ["bar"], np.ones(4), 0.001, mode)
    strokes = np.full(4, 3.0)
    for keep in ([True, False, False, True], [False, False, False, True]):
        keep = np.array(keep)
        merged = _merge_pieces(boxes, keep, strokes, fit, lib, spare=~keep, colours=colours)
        if mode == "shape":
            assert merged is None
            continue
        out, kept = merged
        assert kept.tolist() == [True, False, False, True]
        assert np.allclose(out[0], [0, 0, 240, 21]) and np.allclose(out[3], boxes[3])


@pytest.mark.parametrize("library_index, seed, style, paper, rotation, page, n_blocks, label, arrows", [
    (2, 1253800333, "sloppy", "plain", 2.407, 1076, 4, False, True),  # sketch 065: 3 extra boxes before
    (1, 1634013577, "sloppy-ink", "lined", -6.768, 702, 8, True, False),  # sketch 019: 1 extra box before
])
def test_the_slot_between_two_blocks_drawn_apart_is_no_block(tmp_path, library_index, seed, style, paper, rotation,
                                                               page, n_blocks, label, arrows):
    """Seed 53: blocks drawn a little apart leave a slot between them, walled by their sides, which one's edge
    overshooting its corner closes; it read as a thin block. A hole walled along both long sides by other
    boxes, far longer than wide, with an end on a wall's edge line, is now judged against the library like a
    strip, and no type has its size."""
    lib, path, truth, _ = _draw(tmp_path, library_index, seed, "generator", style, paper, rotation, page, n_blocks,
                                label=label, arrows=arrows, bench_seed=53)
    matched, found = _scores(path, lib, truth)
    assert matched == found == len(truth)


@pytest.mark.parametrize("library_index, seed, paper, rotation, page, n_blocks, dimensions, least", [
    (12, 1473100976, "lined", -1.779, 390, 9, False, 6),  # sketch 034: 5 of 8 read before
    (13, 957009569, "plain", -6.572, 3055, 8, True, 7),  # sketch 041: 6 of 8 read (and 3 extra) before
])
def test_a_post_joined_to_a_gap_beside_it_is_read(tmp_path, library_index, seed, paper, rotation, page, n_blocks,
                                                   dimensions, least):
    """Seed 53: a sloppy post whose outline breaks beside the thin gap next to it (an edge traced twice, a
    neighbour drawn a little apart) is one hole with that gap as drawn; a gap closing cuts the post out, alone,
    which was taken for that region squared off (as a letter's would be) and dropped. A thin box drawn nearly
    all along its sides is a post's outline, whatever region it was part of."""
    lib, path, truth, _ = _draw(tmp_path, library_index, seed, "generator", "sloppy-ink", paper, rotation, page,
                                n_blocks, label=True, dimensions=dimensions, bench_seed=53)
    matched, found = _scores(path, lib, truth)
    assert matched >= least and found - matched <= 1


# --- ruled and grid paper (fresh seed 41): a block edge drawn along a printed line stays when the line goes


@pytest.mark.parametrize("library_index, seed, source, rotation, page, n_blocks, arrows, dimensions, label, least", [
    (16, 1498395111, "generator", -0.236, 1309, 5, True, False, False, 7),  # sketch 028: 6 of 8 read before
    (24, 2080652906, "arch", 4.059, 2269, 6, True, True, True, 4),  # sketch 056: 2 of 5 (and 18 extra) before
])
def test_an_edge_drawn_along_a_grid_line_survives_its_removal(tmp_path, library_index, seed, source, rotation,
                                                               page, n_blocks, arrows, dimensions, label, least):
    """Pencil fainter than the grid's lines in places: where a block edge runs along a line, the line's
    removal left the edge in dashes and the block open. Dense dashes along a line are now the drawn edge."""
    lib, path, truth, _ = _draw(tmp_path, library_index, seed, source, "pencil", "grid", rotation, page, n_blocks,
                                label=label, arrows=arrows, dimensions=dimensions, bench_seed=41)
    matched, found = _scores(path, lib, truth)
    assert matched >= least and found - matched <= 2


def test_the_stronger_stretches_of_a_rule_go_with_it(tmp_path):
    """Seed 97, sketch 081: the photo's light makes each rule of the lined page stronger in stretches than its
    faintest quarter, whose level decides what is the rule's. The stretches left behind joined a post and a
    block across the paper between them into a box of empty paper (8 boxes for 7). Ink of the rule's colour
    still faint beside the drawing's is the rule's."""
    lib, path, truth, _ = _draw(tmp_path, 14, 2053293734, "generator", "sloppy-ink", "lined", -7.008, 666, 9,
                                bench_seed=97)
    matched, found = _scores(path, lib, truth)
    assert matched == found == len(truth)


def test_an_edge_drawn_just_off_a_major_grid_line_survives(tmp_path):
    """Seed 54, sketch 042 (both slabs missed before): grid paper's major lines go by their colour alone, and
    took every pixel of their band, a faint pencil edge drawn a pixel or two beside the line with them. Only
    the line's own width about its centre goes."""
    lib, path, truth, _ = _draw(tmp_path, 10, 1810237605, "generator", "pencil", "grid", 7.599, 1233, 6, label=True,
                                bench_seed=54)
    matched, found = _scores(path, lib, truth)
    assert matched == found == len(truth)


def test_a_turned_grid_page_is_deskewed_to_its_rules(tmp_path):
    """Sketch 175 (a page turned by 9 degrees): the gradient estimate left it 0.8 degrees off, the grid's lines
    were not removed and tiled the page with 27 boxes for the 3 drawn; refined by the sharpest projection of the
    ink, the page angle is the grid's."""
    lib, path, truth, _ = _draw(tmp_path, 29, 886563257, "temple", "pencil", "grid", -8.999, 3335, 10, label=True,
                                arrows=True, bench_seed=41)
    assert detect_boxes(path).angle_deg == pytest.approx(-8.999, abs=0.15)
    matched, found = _scores(path, lib, truth)
    assert matched == len(truth) and found <= len(truth) + 1


def test_the_bowed_rules_of_a_grid_photo_are_no_blocks(tmp_path):
    """Seed 51, sketch 031 (a 2804 px page; 6 blocks read and 5 more boxes before): the photo bows the grid's
    major lines by several pixels across the page, more than the row-wise search follows, so their cells came
    back as blocks. Long hairlines running from margin to margin, three or more of them, are rules."""
    lib, path, truth, _ = _draw(tmp_path, 10, 1335003367, "floating", "pencil", "grid", -2.075, 2804, 6, arrows=True,
                                bench_seed=51)
    matched, found = _scores(path, lib, truth)
    assert matched == found == len(truth)


def test_the_cells_of_a_hatched_post_are_no_slots(tmp_path):
    """Seed 43, sketch 022 (17 boxes read for 9, and the structure built from them fell): each cell of a post
    hatched level lies between two alike cells, so it was flagged as the slot between two blocks drawn apart,
    judged alone against the library, and kept as a cube. A hole whose neighbours on both sides are its own
    size is one of a row of alike boxes, not a slot; the cells join into the post again."""
    lib, path, truth, r = _draw(tmp_path, 0, 1824235550, "trilithons", "sloppy-ink", "plain", -1.3, 2236, 5,
                                label=True, arrows=True, bench_seed=43)
    assert r.extras.get("hatched")
    matched, found = _scores(path, lib, truth)
    assert found == len(truth) and matched >= len(truth) - 1


@pytest.mark.parametrize("library_index, seed, source, rotation, page, n_blocks, dimensions, bench_seed", [
    (28, 1767470441, "porch-roof", -2.884, 337, 8, True, 103),  # seed 103, sketch 135: a crane, 5 blocks
    (25, 1686309565, "twin-towers", -3.16, 580, 3, False, 102),  # seed 102, sketch 122: twin towers, 9 blocks
])
def test_a_small_grid_page_where_nothing_closes_is_read_again_enlarged(tmp_path, library_index, seed, source,
                                                                        rotation, page, n_blocks, dimensions,
                                                                        bench_seed):
    """Faint pencil on a small grid page: at the working scale the rules and strokes, a pixel or two wide, merge
    and no outline closes, so the whole sketch was refused. Read again at twice the scale, its blocks close."""
    from stackitup_drake.sketch import raster

    lib, path, truth, _ = _draw(tmp_path, library_index, seed, source, "pencil", "grid", rotation, page, n_blocks,
                                label=True, dimensions=dimensions, bench_seed=bench_seed)
    assert raster._blocks(raster._prepare(path)) is None  # nothing closes at the working scale
    matched, found = _scores(path, lib, truth)
    assert matched >= len(truth) - 1 and found <= len(truth)
