"""The exact refinement after sampling: where the graph speaks, a wrong sample does not decide."""

import numpy as np
import pytest

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.grounding.refine import refine
from stackitup_drake.grounding.ground import relation_satisfaction
from stackitup_drake.relations import ALL_RELATIONS, GEOMETRIC_RELATIONS, RelationInstance, graph_from_structure
from stackitup_drake.relations.geometric import Refinement
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.synth.generator import GeneratorConfig, StructureGenerator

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


def test_every_registered_relation_carries_its_refinement_and_keeps_it():
    """Each geometric entry has its Refinement; one instance of every relation (24 geometric, 10 patterns),
    refined alone from a generated structure that has it, still holds."""
    for name, rel in GEOMETRIC_RELATIONS.items():
        assert isinstance(rel.refine, Refinement) and callable(rel.refine.add), name
    gen = StructureGenerator(LIB, GeneratorConfig(min_blocks=3, max_blocks=12))
    found: dict[str, tuple[Structure, RelationInstance]] = {}
    for seed in range(200):
        structure = gen.generate(seed)
        for r in graph_from_structure(structure).relations:
            found.setdefault(r.type, (structure, r))
        if len(found) == len(ALL_RELATIONS):
            break
    assert set(found) == set(ALL_RELATIONS)
    for name, (structure, r) in found.items():
        blocks = [b for b in structure.blocks if b.id in r.blocks]
        sizes = np.array([b.size for b in blocks])
        positions = refine(np.array([b.position for b in blocks]), sizes, [r], [b.id for b in blocks])
        refined = Structure([Block(b.id, b.type, sizes[k], positions[k]) for k, b in enumerate(blocks)])
        assert relation_satisfaction(refined, [r]) == 1.0, name


def test_refine_names_a_relation_it_has_no_constraint_for():
    with pytest.raises(ValueError, match="'leaning-on'"):
        refine(np.array([[0.0, 0.0, 0.02], [0.1, 0.0, 0.02]]), _sizes(["cube_s", "cube_s"]),
               [RelationInstance("leaning-on", (0, 1))])


def test_the_registry_says_which_relations_stack_and_which_fix_a_side():
    rests = {n for n, r in GEOMETRIC_RELATIONS.items() if r.refine.rests}
    assert rests == {"supported-by-fully", "supported-by-partially", "vertical-aligned-centroid",
                     "vertical-aligned-left", "vertical-aligned-right"}
    sides = {n: r.refine.precedes for n, r in GEOMETRIC_RELATIONS.items() if r.refine.precedes is not None}
    assert sides == {
        "left-of": 0, "near-along-x": 0, "horizontal-aligned": 0, "touching-along-x": 0,
        "front-of": 1, "near-along-y": 1, "depth-aligned": 1, "touching-along-y": 1,
    }


@pytest.mark.parametrize("use_sketch", [True, False])
def test_a_tower_taller_than_the_build_site_grounds_whole_and_stands(use_sketch):
    """Big blocks can draw a tower taller than the 0.5 m build site the models were trained in. It is
    sampled shrunk into the site and refined in a site grown to hold it: each block rests on the one below,
    none is crushed into another (seed 96's lighthouses and twin towers fell that way)."""
    from stackitup_drake.diffusion.sampler import RelationModels
    from stackitup_drake.grounding.ground import ground_graph

    lib = BlockLibrary.from_dict({"name": "big", "units": "m", "types": {
        "base": {"size": [0.16, 0.16, 0.08], "color": "#c08a00", "mass": 1.2},
        "column": {"size": [0.08, 0.15, 0.30], "color": "#00cae3", "mass": 2.0},
        "cap": {"size": [0.15, 0.08, 0.035], "color": "#940f24", "mass": 0.25},
    }})
    types, heights = ["base", "column", "column", "column", "cap"], [0.08, 0.30, 0.30, 0.30, 0.035]
    tops = np.cumsum(heights)
    tower = Structure([Block(k, t, lib[t].size, [0.0, 0.0, top - h / 2])
                       for k, (t, top, h) in enumerate(zip(types, tops, heights))])
    graph = graph_from_structure(tower)
    result = ground_graph(graph, lib, RelationModels(), candidates=4, seed=0, use_sketch=use_sketch)
    lo, hi = result.structure.lo_hi()
    assert result.satisfaction == 1.0
    np.testing.assert_allclose(hi[:, 2], tops, atol=1e-6)  # stacked in order, to its full 1.015 m
    assert np.all(lo[1:, 2] >= hi[:-1, 2] - 1e-6)
    assert result.stable and lp_stability(result.structure, lib).stable
