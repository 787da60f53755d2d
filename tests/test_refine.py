"""The exact refinement after sampling: where the graph speaks, a wrong sample does not decide."""

import numpy as np

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.grounding.refine import refine
from stackitup_drake.grounding.ground import relation_satisfaction
from stackitup_drake.relations import RelationInstance
from stackitup_drake.stability.lp import lp_stability

LIB = BlockLibrary.default()


def _structure(types: list[str], positions: np.ndarray) -> Structure:
    return Structure([Block(k, t, LIB[t].size, p) for k, (t, p) in enumerate(zip(types, positions))])


def _sizes(types: list[str]) -> np.ndarray:
    return np.array([LIB[t].size for t in types])


def test_graph_decides_stacking_and_order_where_the_sample_is_wrong():
    types = ["cube_l", "cube_s", "cube_l", "cube_l"]
    relations = [
        RelationInstance("supported-by-fully", (1, 0)),  # the sample has the small cube beside the big one
        RelationInstance("left-of", (2, 3)),  # the sample has them the other way round
    ]
    sample = np.array([[0.0, 0.0, 0.025], [0.05, 0.0, 0.02], [0.2, 0.0, 0.025], [0.14, 0.0, 0.025]])
    positions = refine(sample, _sizes(types), relations)
    structure = _structure(types, positions)
    assert relation_satisfaction(structure, relations) == 1.0
    assert positions[1, 2] > positions[0, 2]  # on top, not beside
    assert lp_stability(structure, LIB).stable


def test_a_load_stands_over_its_support_as_a_whole():
    """Two cubes on a board on a column: each block's own centre over its support is not enough when the
    cubes both lean one way; the refinement keeps the load's combined centre of mass over the column."""
    types = ["column", "board", "cube_l", "cube_l"]
    relations = [
        RelationInstance("supported-by-partially", (1, 0)),
        RelationInstance("supported-by-fully", (2, 1)),
        RelationInstance("supported-by-fully", (3, 1)),
        RelationInstance("left-of", (2, 3)),
    ]
    # Board centred 1 cm off the column, both cubes far out on the right: each centre alone is fine.
    sample = np.array([[0.0, 0.0, 0.05], [0.01, 0.0, 0.11], [0.02, 0.0, 0.145], [0.075, 0.0, 0.145]])
    assert not lp_stability(_structure(types, sample), LIB).stable
    positions = refine(sample, _sizes(types), relations)
    structure = _structure(types, positions)
    assert relation_satisfaction(structure, relations) == 1.0
    assert lp_stability(structure, LIB).stable
