"""Positive and negative examples for every relation and stability pattern, including cases at the
tolerances (EPS = 0.15 x the smaller extent: 6 mm between 4 cm blocks)."""

import numpy as np
import pytest

from stackitup_drake.relations import (
    DEPTH_RELATIONS,
    FRONT_VIEW_RELATIONS,
    GEOMETRIC_RELATIONS,
    STABILITY_PATTERNS,
    GraphBlock,
    RelationGraph,
    extrude_front_view,
    front_view_relations,
    graph_from_front_boxes,
    pattern_holds,
    relation_holds,
    support_units,
)
from stackitup_drake.relations.tolerances import D_NEAR_REL, EPS_REL, GAP_REL

S = 0.04  # the edge of the test cube
EPS = EPS_REL * S  # 6 mm


def box(x0, y0, z0, w=S, l=S, h=S):
    """(lo, hi) of a box with its lower corner at (x0, y0, z0)."""
    return np.array([x0, y0, z0]), np.array([x0 + w, y0 + l, z0 + h])


def holds(name, *boxes):
    lo = np.array([b[0] for b in boxes])
    hi = np.array([b[1] for b in boxes])
    return relation_holds(name, lo, hi)


def test_a_relation_without_a_refinement_constraint_is_refused():
    from stackitup_drake.relations.geometric import GeometricRelation

    with pytest.raises(ValueError, match="'leaning-on'.*refinement"):
        GeometricRelation("leaning-on", "front", "pair", lambda g: g.on_top(), "A leans on B")


def test_library_has_all_relations_of_the_paper():
    assert len(FRONT_VIEW_RELATIONS) == 13
    assert len(DEPTH_RELATIONS) == 11
    assert len(GEOMETRIC_RELATIONS) == 24
    assert len(STABILITY_PATTERNS) == 10
    for p in STABILITY_PATTERNS.values():
        d = p.descriptors()
        assert set(d) == {"counts", "supported_by", "base", "top"}


A = box(0, 0, 0)
ON_A = S  # z of A's top face

# (relation, positive boxes, negative boxes, why the negative fails)
CASES = [
    ("left-of", [A, box(S + 0.01, 0, 0)], [A, box(S + GAP_REL * S + 0.001, 0, 0)], "gap above GAP"),
    ("left-of", [A, box(S - 0.9 * EPS, 0, 0)], [A, box(S - 1.1 * EPS, 0, 0)], "overlap beyond EPS"),
    ("left-of", [A, box(S + 0.01, 0, 0)], [A, box(S + 0.01, 0, 1.1 * EPS)], "not on the same level"),
    ("left-of", [A, box(S + 0.01, 0.4 * S, 0)], [A, box(S + 0.01, 0.6 * S, 0)], "too little depth overlap"),
    ("left-in", [box(-S - 0.001, 0, 0)], [box(-S + 0.001, 0, 0)], "crosses the table centre"),
    ("right-in", [box(0.001, 0, 0)], [box(-0.001, 0, 0)], "crosses the table centre"),
    ("center-in", [box(-S / 2 + 0.9 * EPS, -S / 2, 0)], [box(-S / 2 + 1.1 * EPS, -S / 2, 0)], "off centre in x"),
    ("center-in", [box(-S / 2, -S / 2 - 0.9 * EPS, 0)], [box(-S / 2, -S / 2 - 1.1 * EPS, 0)], "off centre in y"),
    ("supported-by-partially", [box(S / 2, 0, ON_A), A], [box(0, 0, ON_A), A], "fully inside"),
    ("supported-by-partially", [box(S / 2, 0, ON_A + 0.9 * EPS), A], [box(S / 2, 0, ON_A + 1.1 * EPS), A], "lifted"),
    ("supported-by-fully", [box(0.01, 0.01, ON_A, 0.02, 0.02), A], [box(0.03, 0.01, ON_A, 0.02, 0.02), A], "sticks out"),
    (
        "supported-by-fully",
        [box(S - 0.02 + 0.9 * 0.003, 0.01, ON_A, 0.02, 0.02), A],
        [box(S - 0.02 + 1.1 * 0.003, 0.01, ON_A, 0.02, 0.02), A],
        "sticks out by more than EPS of the small block",
    ),
    ("horizontal-aligned", [A, box(0.1, 0.9 * EPS, 0)], [A, box(0.1, 1.1 * EPS, 0)], "other depth"),
    ("horizontal-aligned", [A, box(0.1, 0, 0, l=2 * S)], [A, box(0.1, 0.2 * S, 0, l=2 * S)], "no face or centre matches"),
    ("vertical-aligned-centroid", [box(0.9 * EPS, 0, ON_A), A], [box(1.1 * EPS, 0, ON_A), A], "centres apart"),
    ("vertical-aligned-centroid", [box(0, 0.9 * EPS, ON_A), A], [box(0, 1.1 * EPS, ON_A), A], "centres apart in y"),
    ("vertical-aligned-left", [box(0.9 * EPS, 0, ON_A, w=2 * S), A], [box(1.1 * EPS, 0, ON_A, w=2 * S), A], "left sides apart"),
    ("vertical-aligned-right", [box(-S - 0.9 * EPS, 0, ON_A, w=2 * S), A], [box(-S - 1.1 * EPS, 0, ON_A, w=2 * S), A], "right sides apart"),
    ("horizontal-aligned-in-a-line", [A, box(0.06, 0, 0), box(0.12, 0, 0)], [A, box(0.06, 0, 0), box(0.15, 0, 0)], "irregular spacing"),
    ("horizontal-aligned-in-a-line", [A, box(0.06, 0, 0), box(0.12, 0, 0)], [A, box(0.06, 0, 0), box(0.12, 0.01, 0)], "one out of line"),
    ("horizontal-aligned-in-a-line", [A, box(0.06, 0, 0), box(0.12, 0, 0)], [A, box(0.06, 0, 0)], "only two blocks"),
    ("touching-along-x", [A, box(S + 0.9 * EPS, 0, 0)], [A, box(S + 1.1 * EPS, 0, 0)], "gap beyond EPS"),
    ("touching-along-x", [A, box(S, 0, 0.5 * S)], [A, box(S, 0, S + 0.001)], "no height overlap"),
    ("near-along-x", [A, box(S + 1.1 * EPS, 0, 0)], [A, box(S + 0.9 * EPS, 0, 0)], "touching, not near"),
    ("near-along-x", [A, box(S + 0.9 * D_NEAR_REL * S, 0, 0)], [A, box(S + 1.1 * D_NEAR_REL * S, 0, 0)], "too far"),
    ("front-of", [A, box(0, S + 0.01, 0)], [A, box(0, S + GAP_REL * S + 0.001, 0)], "gap above GAP"),
    ("front-of", [A, box(0.4 * S, S + 0.01, 0)], [A, box(0.6 * S, S + 0.01, 0)], "too little width overlap"),
    ("front-in", [box(0, -S - 0.001, 0)], [box(0, -S + 0.001, 0)], "crosses the table centre"),
    ("back-in", [box(0, 0.001, 0)], [box(0, -0.001, 0)], "crosses the table centre"),
    ("touching-along-y", [A, box(0, S + 0.9 * EPS, 0)], [A, box(0, S + 1.1 * EPS, 0)], "gap beyond EPS"),
    ("near-along-y", [A, box(0, S + 1.1 * EPS, 0)], [A, box(0, S + 0.9 * EPS, 0)], "touching, not near"),
    ("depth-aligned", [A, box(0.9 * EPS, 0.1, 0)], [A, box(1.1 * EPS, 0.1, 0)], "x centres apart"),
    ("depth-aligned", [A, box(0, 0.1, 0, w=2 * S)], [A, box(-0.2 * S, 0.1, 0, w=2 * S)], "no side or centre matches"),
    ("depth-aligned-in-a-line", [A, box(0, 0.06, 0), box(0, 0.12, 0)], [A, box(0, 0.06, 0), box(0, 0.15, 0)], "irregular"),
]

GRID2x2_SPARSE = [box(0, 0, 0), box(0.06, 0, 0), box(0, 0.06, 0), box(0.06, 0.06, 0)]
GRID2x2_COMPACT = [box(0, 0, 0), box(S, 0, 0), box(0, S, 0), box(S, S, 0)]
# Irregular covers of a 8 x 8 cm square: a 8 x 4 block, then two blocks behind it.
SPLIT_COMPACT = [box(0, 0, 0, w=0.08), box(0, S, 0), box(S, S, 0)]
SPLIT_SPARSE = [box(0, 0, 0, w=0.08), box(0, S, 0), box(0.05, S, 0, w=0.03)]  # fill 0.9375
SPLIT_HOLEY = [box(0, 0, 0, w=0.08), box(0, S, 0)]  # fill 0.75
CASES += [
    ("regular-grid-sparse", GRID2x2_SPARSE, GRID2x2_COMPACT, "blocks touch"),
    ("regular-grid-sparse", GRID2x2_SPARSE, GRID2x2_SPARSE[:3] + [box(0.08, 0.06, 0)], "irregular"),
    ("regular-grid-compact", GRID2x2_COMPACT, GRID2x2_SPARSE, "gaps"),
    ("regular-grid-compact", GRID2x2_COMPACT, GRID2x2_COMPACT[:3] + [box(S, S, 0.01)], "not one level"),
    ("random-split-grid-compact", SPLIT_COMPACT, SPLIT_SPARSE, "a gap: fill below 0.95"),
    ("random-split-grid-compact", SPLIT_COMPACT, GRID2x2_COMPACT, "a regular grid"),
    ("random-split-grid-sparse", SPLIT_SPARSE, SPLIT_HOLEY, "fill below 0.9"),
    ("random-split-grid-sparse", SPLIT_SPARSE, SPLIT_COMPACT, "compact, not sparse"),
]


@pytest.mark.parametrize("name,positive,negative,why", CASES, ids=[f"{c[0]}:{c[3]}" for c in CASES])
def test_relation_positive_and_negative(name, positive, negative, why):
    assert holds(name, *positive), f"{name} should hold"
    assert not holds(name, *negative), f"{name} should not hold: {why}"


def test_every_relation_has_a_case():
    assert {c[0] for c in CASES} == set(GEOMETRIC_RELATIONS)


def test_pairwise_classifiers_are_vectorised():
    lo = np.array([[0, 0, 0], [0.05, 0, 0]], float)
    hi = lo + S
    batch_lo = np.repeat(lo[None], 1000, axis=0)
    batch_hi = np.repeat(hi[None], 1000, axis=0)
    batch_lo[500:, 1, 0] += 0.1  # second half: too far apart for left-of
    batch_hi[500:, 1, 0] += 0.1
    from stackitup_drake.relations import pair_holds

    out = pair_holds("left-of", batch_lo[:, 0], batch_hi[:, 0], batch_lo[:, 1], batch_hi[:, 1])
    assert out.shape == (1000,) and out[:500].all() and not out[500:].any()


def test_front_view_relations_read_the_same_on_a_sketch_and_on_the_3d_front_view():
    # A 3D structure whose blocks differ in depth: its front-view relations equal those of its projection.
    lo = np.array([[0, 0, 0], [0.045, 0.005, 0], [0.0, 0.0, S]])
    hi = lo + np.array([[S, S, S], [S, 0.03, S], [0.085, S, 0.02]])
    from stackitup_drake.relations import find_relations, front_view_boxes

    rel3d, _, _ = find_relations(lo, hi, [0, 1, 2], FRONT_VIEW_RELATIONS, patterns=False)
    got3d = {(r.type, r.args) for r in rel3d}
    got2d = front_view_relations(front_view_boxes(lo, hi))
    assert got3d <= got2d  # a 3D front-view relation implies the front view's
    assert ("left-of", (0, 1)) in got2d and ("supported-by-partially", (2, 1)) in got2d


def test_depth_relations_never_hold_on_extruded_front_view_boxes():
    lo, hi = extrude_front_view(np.array([[0, 0, S, S], [S, 0, 2 * S, S], [0, S, 2 * S, 2 * S]]))
    from stackitup_drake.relations import find_relations

    rel, _, _ = find_relations(lo, hi, [0, 1, 2], DEPTH_RELATIONS, patterns=False)
    pairwise_depth = [r for r in rel if GEOMETRIC_RELATIONS[r.type].kind == "pair"]
    assert pairwise_depth == []


# --- stability patterns ---------------------------------------------------------------------------------

PILLAR = dict(w=0.03, l=0.03, h=0.1)
BOARD = dict(w=0.18, l=0.05, h=0.02)


def _pattern(boxes):
    lo = np.array([b[0] for b in boxes])
    hi = np.array([b[1] for b in boxes])
    return lo, hi


PATTERN_CASES = [
    # name, boxes, base, top, expected
    ("single-block-stack", [box(0, 0, 0), box(0.005, 0.005, S, 0.03, 0.03, 0.03)], [0], [1], True),
    ("single-block-stack", [box(0, 0, 0), box(0.02, 0.005, S, 0.03, 0.03, 0.03)], [0], [1], False),
    ("cantilever-with-counterbalance", [box(0, 0, 0, 0.12, 0.03, 0.03), box(-0.01, 0, 0.03, **BOARD)], [0], [1], True),
    ("cantilever-with-counterbalance", [box(0, 0, 0, 0.12, 0.03, 0.03), box(0.05, 0, 0.03, **BOARD)], [0], [1], False),
    ("two-pillar-single-top-bridge", [box(0.01, 0.01, 0, **PILLAR), box(0.14, 0.01, 0, **PILLAR), box(0, 0, 0.1, **BOARD)], [0, 1], [2], True),
    ("two-pillar-single-top-bridge", [box(0.01, 0.01, 0, **PILLAR), box(0.04, 0.01, 0, **PILLAR), box(0, 0, 0.1, **BOARD)], [0, 1], [2], False),
    ("n-pillar-single-top-bridge", [box(x, 0.01, 0, **PILLAR) for x in (0.0, 0.075, 0.15)] + [box(0, 0, 0.1, **BOARD)], [0, 1, 2], [3], True),
    ("n-pillar-single-top-bridge", [box(x, 0.01, 0, **PILLAR) for x in (0.0, 0.04, 0.15)] + [box(0, 0, 0.1, **BOARD)], [0, 1, 2], [3], False),
    ("single-base-n-pillar-bridge", [box(0, 0, 0, **BOARD), box(0.01, 0.01, 0.02, **PILLAR), box(0.14, 0.01, 0.02, **PILLAR)], [0], [1, 2], True),
    ("single-base-n-pillar-bridge", [box(0, 0, 0, **BOARD), box(0.01, 0.01, 0.02, **PILLAR), box(0.04, 0.01, 0.02, **PILLAR)], [0], [1, 2], False),
    ("two-base-single-overhead-pyramid", [box(0, 0, 0), box(S, 0, 0), box(0.02, 0, S)], [0, 1], [2], True),
    ("two-base-single-overhead-pyramid", [box(0, 0, 0), box(S, 0, 0), box(0.06, 0, S)], [0, 1], [2], False),
    ("n-base-single-overhead-pyramid", [box(0, 0, 0), box(S, 0, 0), box(2 * S, 0, 0), box(0.02, 0, S, w=0.08)], [0, 1, 2], [3], True),
    ("n-base-single-overhead-pyramid", [box(0, 0, 0), box(0.05, 0, 0), box(0.1, 0, 0), box(0.02, 0, S, w=0.1)], [0, 1, 2], [3], False),
    ("single-base-n-overhead-pyramid", [box(0, 0, 0, **BOARD), box(0.02, 0.01, 0.02), box(0.06, 0.01, 0.02)], [0], [1, 2], True),
    ("single-base-n-overhead-pyramid", [box(0, 0, 0, **BOARD), box(0.02, 0.01, 0.02), box(0.1, 0.01, 0.02)], [0], [1, 2], False),
    ("n-base-m-overhead-pyramid", [box(0, 0, 0), box(S, 0, 0), box(2 * S, 0, 0), box(0.02, 0, S), box(0.06, 0, S)], [0, 1, 2], [3, 4], True),
    ("n-base-m-overhead-pyramid", [box(0, 0, 0), box(0.05, 0, 0), box(0.1, 0, 0), box(0.02, 0, S), box(0.07, 0, S)], [0, 1, 2], [3, 4], False),
    ("basic-arc", [box(0, 0, 0, **PILLAR), box(0.1, 0, 0, **PILLAR), box(0.02, 0, 0.1, w=0.09, l=0.03, h=0.02)], [0, 1], [2], True),
    ("basic-arc", [box(0, 0, 0, **PILLAR), box(0.1, 0, 0, **PILLAR), box(-0.01, 0, 0.1, w=0.15, l=0.03, h=0.02)], [0, 1], [2], False),
]


@pytest.mark.parametrize("name,boxes,base,top,expected", PATTERN_CASES, ids=[f"{c[0]}:{c[4]}" for c in PATTERN_CASES])
def test_stability_pattern(name, boxes, base, top, expected):
    lo, hi = _pattern(boxes)
    assert pattern_holds(name, lo, hi, base, top) is expected


def test_every_pattern_has_a_positive_and_a_negative_case():
    for name in STABILITY_PATTERNS:
        assert {c[4] for c in PATTERN_CASES if c[0] == name} == {True, False}, name


def test_each_positive_pattern_case_is_found_as_one_unit_with_that_pattern():
    for name, boxes, base, top, expected in PATTERN_CASES:
        if not expected:
            continue
        lo, hi = _pattern(boxes)
        units = support_units(lo, hi)
        matching = [u for u in units if u.base == base and u.top == top]
        assert len(matching) == 1 and name in matching[0].patterns, (name, [(u.base, u.top, u.patterns) for u in units])


def test_pattern_counts_are_enforced():
    lo, hi = _pattern([box(0, 0, 0), box(0.005, 0.005, S, 0.03, 0.03, 0.03)])
    assert not pattern_holds("two-pillar-single-top-bridge", lo, hi, [0], [1])


# --- graphs ---------------------------------------------------------------------------------------------


def _front_graph(boxes_xz, types):
    blocks = [GraphBlock(i, t) for i, t in enumerate(types)]
    return graph_from_front_boxes(blocks, np.array(boxes_xz, float))


def test_front_graph_of_a_bridge_with_a_cube_on_top():
    g = _front_graph(
        [[-0.075, 0, -0.045, 0.1], [0.045, 0, 0.075, 0.1], [-0.09, 0.1, 0.09, 0.12], [-0.015, 0.12, 0.015, 0.15]],
        ["column", "column", "board", "cube_s"],
    )
    pats = {(r.type, r.base, r.top) for r in g.relations if r.is_pattern}
    assert ("two-pillar-single-top-bridge", (0, 1), (2,)) in pats
    assert ("single-block-stack", (2,), (3,)) in pats
    assert ("vertical-aligned-centroid", (3, 2)) in {(r.type, r.args) for r in g.relations}
    assert g.unsupported == [] and g.unmatched_units == []


def test_front_graph_flags_what_needs_hidden_support():
    overhang = _front_graph([[-0.06, 0, -0.02, 0.15], [-0.07, 0.15, 0.17, 0.17]], ["tall", "long"])
    assert overhang.unmatched_units == [{"base": [0], "top": [1]}]
    floating = _front_graph([[-0.08, 0, -0.04, 0.15], [0.04, 0, 0.08, 0.15], [-0.015, 0.17, 0.015, 0.2]], ["tall"] * 2 + ["cube_s"])
    assert floating.unsupported == [2]


def test_graph_json_round_trip_networkx_and_drawing(tmp_path):
    g = _front_graph([[-0.075, 0, -0.045, 0.1], [0.045, 0, 0.075, 0.1], [-0.09, 0.1, 0.09, 0.12]], ["column", "column", "board"])
    g.save(tmp_path / "graph.json")
    back = RelationGraph.load(tmp_path / "graph.json")
    assert back.to_dict() == g.to_dict()
    nxg = g.to_networkx()
    rel_nodes = [n for n, d in nxg.nodes(data=True) if d["kind"] == "relation"]
    assert len(rel_nodes) == len(g.relations)
    bridge = next(k for k, r in enumerate(g.relations) if r.type == "two-pillar-single-top-bridge")
    tiers = {nxg.edges[("relation", bridge), ("block", b)]["tier"] for b in (0, 1, 2)}
    assert tiers == {"base", "top"}
    g.write_svg(tmp_path / "graph.svg", {"column": "#4363d8", "board": "#911eb4"})
    svg = (tmp_path / "graph.svg").read_text()
    assert svg.lstrip().startswith("<?xml") and "two&#45;pillar&#45;single&#45;top&#45;bridge" in svg
