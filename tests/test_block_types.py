"""Block typing (sketch/block_types.py): one pen against colour labels, and the scale fit of ink-only sketches."""

from __future__ import annotations

import numpy as np

from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.sketch.block_types import assign_types, fit_types, hex_to_lab

# A blue slab among warm cubes: a blue-black whiteboard marker is nearer the slab's blue than any other type.
BLUE_SLAB = BlockLibrary.from_dict({"name": "blue-slab", "units": "m", "types": {
    "cube_s": {"size": [0.039, 0.039, 0.039], "color": "#e6730c", "mass": 0.05},
    "slab": {"size": [0.227, 0.04, 0.054], "color": "#2a7ce7", "mass": 0.3},
    "brick": {"size": [0.171, 0.05, 0.069], "color": "#005b16", "mass": 0.3},
    "cube_l": {"size": [0.06, 0.06, 0.06], "color": "#fb4d49", "mass": 0.1},
}})


def _pen(centre_lab, n: int, seed: int, spread=(6.0, 1.5, 2.5)) -> np.ndarray:
    """n outline colours of one pen: its Lab colour, lighter or darker (light, photo) and a little off-hue."""
    rng = np.random.default_rng(seed)
    return np.asarray(centre_lab, float) + rng.normal(0.0, spread, (n, 3))


def test_a_tinted_pen_near_one_types_colour_is_a_pen():
    """Cubes drawn with a blue-black marker (some outlines just chromatic enough to read as colour, near the
    slab's blue): one pen, so the types come from the shapes, with a warning naming the pen."""
    sizes = np.array([[224, 280], [179, 148], [170, 152], [166, 168], [156, 165], [168, 154]], float)
    for seed in range(5):
        colours = _pen([52.0, 5.0, -13.0], len(sizes), seed)
        fit = assign_types(sizes, colours, BLUE_SLAB)
        assert fit.mode == "shape"
        assert fit.types == ["cube_l"] + ["cube_s"] * 5
        assert len(fit.warnings) == 1 and "one pen" in fit.warnings[0]


def test_one_type_drawn_in_its_colour_stays_labelled():
    """Every block a slab, drawn in the slab's blue: the colour fits the shapes, so it labels them."""
    slab = hex_to_lab(["#2a7ce7"])[0]
    sizes = np.array([[227, 54], [220, 57], [231, 52]], float)
    fit = assign_types(sizes, _pen(slab, 3, 0, (2.0, 1.5, 1.5)), BLUE_SLAB)
    assert fit.mode == "colour" and fit.types == ["slab"] * 3 and not fit.warnings


def test_two_clear_colours_are_labels_even_when_near_each_other():
    """Outlines in two colours that clearly name two types are labels, not one pen, even where a box's shape
    is off its colour's type (it is reconsidered by colour and shape, not read as ink)."""
    lib = BlockLibrary.from_dict({"name": "purples", "units": "m", "types": {
        "cube": {"size": [0.017, 0.017, 0.017], "color": "#b26ec5", "mass": 0.01},
        "plank": {"size": [0.177, 0.03, 0.014], "color": "#ff87b5", "mass": 0.05},
        "post": {"size": [0.013, 0.03, 0.105], "color": "#006ad0", "mass": 0.03},
    }})
    cube, plank = hex_to_lab(["#b26ec5", "#ff87b5"])
    colours = np.vstack([_pen(cube, 4, 1, (1.5, 1.0, 1.0)), _pen(plank, 1, 2, (1.0, 1.0, 1.0))])
    sizes = np.array([[55, 52], [49, 61], [60, 63], [57, 61], [600, 48]], float)
    fit = assign_types(sizes, colours, lib)
    assert fit.mode == "colour" and fit.types == ["cube"] * 4 + ["plank"]


# Two slabs 1.2 times apart on one side, and a bar: two boxes drawn between the slabs, side by side about the
# same size, are one type read together, not one of each.
SLABS = BlockLibrary.from_dict({"name": "slabs", "units": "m", "types": {
    "slab1": {"size": [0.09, 0.03, 0.022], "color": "#e6194b", "mass": 0.05},
    "slab2": {"size": [0.09, 0.03, 0.027], "color": "#f58231", "mass": 0.06},
    "bar": {"size": [0.24, 0.03, 0.035], "color": "#3cb44b", "mass": 0.2},
    "brick": {"size": [0.11, 0.03, 0.075], "color": "#4363d8", "mass": 0.2},
}})


def test_near_identical_boxes_between_two_types_share_one():
    sizes = np.array([[231, 35], [107, 73], [90, 25.0], [88, 23.8], [251, 34]], float)  # px at 1 mm
    fit = assign_types(sizes, None, SLABS)
    assert fit.types[:2] == ["bar", "brick"] and fit.types[4] == "bar"
    assert fit.types[2] == fit.types[3] and fit.types[2] in ("slab1", "slab2")
    assert fit.confidence[2] < 0.9 or fit.confidence[3] < 0.9  # one of them moved: not a sure reading


def test_scaled_copies_warn_that_the_scale_is_ambiguous():
    """Only cubes of a library of several cube sizes: any cube type fits at its own scale. The reading says
    so (a warning, low confidence) instead of silently picking one."""
    lib = BlockLibrary.from_dict({"name": "cubes", "units": "m", "types": {
        "cube_s": {"size": [0.032, 0.032, 0.032], "color": "#e6194b", "mass": 0.03},
        "cube_m": {"size": [0.057, 0.057, 0.057], "color": "#f58231", "mass": 0.1},
        "cube_l": {"size": [0.079, 0.079, 0.079], "color": "#3cb44b", "mass": 0.3},
        "plank": {"size": [0.219, 0.03, 0.017], "color": "#4363d8", "mass": 0.1},
    }})
    rng = np.random.default_rng(0)
    sizes = 50.0 * np.exp(rng.normal(0.0, 0.06, (6, 2)))
    fit = fit_types(sizes, lib)
    assert len(set(fit.types)) == 1 and fit.types[0].startswith("cube")
    assert np.all(fit.confidence < 0.5)
    assert len(fit.warnings) == 1 and "two scales" in fit.warnings[0]
    # a plank beside them pins the scale: no warning
    fit = fit_types(np.vstack([sizes, [[0.219 * 50 / 0.057, 0.017 * 50 / 0.057]]]), lib)
    assert fit.types == ["cube_m"] * 6 + ["plank"] and not fit.warnings


# A blue ballpoint a few colour units from a blue slab's colour, drawing a long plank and eight 2:1 bricks (as read
# from a generated ballpoint sketch).
BLUE_PEN_LIB = BlockLibrary.from_dict({"name": "blue-pen", "units": "m", "types": {
    "brick1": {"size": [0.108, 0.082, 0.051], "color": "#009cdf", "mass": 0.3},
    "plank1": {"size": [0.2, 0.072, 0.018], "color": "#e17faf", "mass": 0.2},
    "brick2": {"size": [0.058, 0.048, 0.028], "color": "#d03cdb", "mass": 0.05},
    "slab1": {"size": [0.143, 0.054, 0.024], "color": "#0056b3", "mass": 0.1},
    "cube1": {"size": [0.064, 0.064, 0.064], "color": "#c99f56", "mass": 0.2},
}})
BALLPOINT_SIZES = np.array([[837, 87], [280, 122], [292, 125], [255, 127], [237, 119], [281, 120], [292, 121],
                            [247, 126], [232, 124]], float)
BALLPOINT_COLOURS = np.array([[45.3, 7.0, -36.5], [45.6, 5.6, -33.5], [45.7, 6.2, -34.8], [45.4, 5.8, -34.8],
                              [45.9, 5.6, -33.6], [46.0, 6.1, -34.4], [45.7, 7.1, -34.7], [45.6, 6.2, -36.0],
                              [45.2, 5.9, -34.3]])


def test_a_pen_clearly_of_one_types_colour_drawing_other_shapes_is_a_pen():
    """A blue ballpoint a few colour units from a blue slab's colour, drawing 2:1 bricks and a long plank: the
    slab's colour explains none of the shapes, so the drawing is read by shape (not every block a doubtful
    slab)."""
    fit = assign_types(BALLPOINT_SIZES, BALLPOINT_COLOURS, BLUE_PEN_LIB)
    assert fit.mode == "shape" and fit.types == ["plank1"] + ["brick2"] * 8
    assert "one pen" in fit.warnings[0]


# Trilithons drawn with dried-out whiteboard markers (as read from a generated whiteboard photo): every outline
# is the type's sRGB colour c seen as about 0.67 c + 91, so the blue posts land nearer a lighter blue bar's
# colour than their own and the red-brown slabs between the slab and a pink plank.
TRILITHON_LIB = BlockLibrary.from_dict({"name": "faded", "units": "m", "types": {
    "cube1": {"size": [0.017, 0.017, 0.017], "color": "#b26ec5", "mass": 0.01},
    "bar2": {"size": [0.208, 0.019, 0.027], "color": "#00b7ff", "mass": 0.1},
    "slab1": {"size": [0.087, 0.019, 0.021], "color": "#a0454d", "mass": 0.05},
    "column1": {"size": [0.038, 0.019, 0.173], "color": "#cd3011", "mass": 0.1},
    "post1": {"size": [0.013, 0.019, 0.105], "color": "#006ad0", "mass": 0.03},
    "plank1": {"size": [0.177, 0.019, 0.014], "color": "#ff87b5", "mass": 0.05},
}})
TRILITHON_SIZES = np.array([[266, 57], [262, 64], [250, 61], [37, 333], [33, 325], [28, 327], [36, 322], [36, 319],
                            [31, 295], [29, 330], [29, 331]], float)
TRILITHON_COLOURS = np.array([[75.5, 14.3, 4.7], [61.7, 24.6, 7.0], [64.1, 21.7, 8.2], [65.4, -2.0, -39.9],
                              [64.4, -2.9, -40.1], [64.7, -4.7, -38.9], [63.9, -2.6, -39.5], [64.7, -4.0, -37.9],
                              [63.3, -2.3, -40.7], [65.1, -3.2, -34.3], [65.0, -4.0, -38.0]])


def test_faded_outlines_are_read_against_faded_type_colours():
    fit = assign_types(TRILITHON_SIZES, TRILITHON_COLOURS, TRILITHON_LIB)
    assert fit.types == ["slab1"] * 3 + ["post1"] * 8
    assert "faded" in fit.warnings[0]


def test_outlines_in_their_types_colours_are_not_faded():
    """The same drawing in the types' own colours (a little noise): read as drawn, no fade warning."""
    truth = ["slab1"] * 3 + ["post1"] * 8
    colours = hex_to_lab([TRILITHON_LIB[t].color for t in truth]) + _pen([0, 0, 0], len(truth), 3, (3.0, 2.0, 2.0))
    fit = assign_types(TRILITHON_SIZES, colours, TRILITHON_LIB)
    assert fit.types == truth and fit.mode == "colour"
    assert not any("faded" in w for w in fit.warnings)


def test_one_stray_box_of_another_colour_leaves_a_pen_a_pen():
    """The blue ballpoint drawing above with one pale box closed by the red margin rule: one stray of ten, of a small
    area, naming no type clearly, does not make the pen's blocks colour labels."""
    sizes = np.vstack([BALLPOINT_SIZES, [[300, 40]]])
    colours = np.vstack([BALLPOINT_COLOURS, [[80.0, 16.0, 10.0]]])  # a pale red margin rule
    fit = assign_types(sizes, colours, BLUE_PEN_LIB)
    assert fit.mode == "shape" and fit.types[:9] == ["plank1"] + ["brick2"] * 8
    assert "every block but 1 is drawn in one pen" in fit.warnings[0]
    # two strays of ten by count but most of the area: not a minority, the colours are read as labels
    big = np.vstack([sizes[:9], [[2000, 600], [2000, 600]]])
    assert assign_types(big, np.vstack([colours, colours[-1:]]), BLUE_PEN_LIB).mode != "shape"
