"""The synthetic structure generator and the per-relation datasets built from it."""

import json

import numpy as np
import pytest

from stackitup_drake import BlockLibrary
from stackitup_drake.relations import ALL_RELATIONS, support_units
from stackitup_drake.contacts import interpenetrating_pairs
from stackitup_drake.stability.lp import lp_stability
from stackitup_drake.synth.datasets import RelationDataset, build_datasets, examples_from_structure, load_datasets
from stackitup_drake.synth.generator import WORKSPACE_HI, WORKSPACE_LO, GeneratorConfig, StructureGenerator

OTHER_LIBRARY = BlockLibrary.from_dict(
    {
        "name": "wooden-bricks",
        "units": "m",
        "types": {
            "brick": {"size": [0.08, 0.04, 0.02], "color": "#aa3300", "mass": 0.05},
            "post": {"size": [0.025, 0.025, 0.08], "color": "#0033aa", "mass": 0.03},
            "plank": {"size": [0.20, 0.06, 0.015], "color": "#33aa00", "mass": 0.1},
            "cube": {"size": [0.045, 0.045, 0.045], "color": "#aaaa00", "mass": 0.06},
        },
    }
)


@pytest.mark.parametrize("library", [BlockLibrary.default(), OTHER_LIBRARY], ids=["default", "other"])
def test_generated_structures_are_stable_pattern_compositions(library):
    gen = StructureGenerator(library)
    for seed in range(12):
        s = gen.generate(seed)
        lo, hi = s.lo_hi()
        assert 2 <= len(s) <= 30
        assert np.all(lo >= WORKSPACE_LO - 1e-9) and np.all(hi <= WORKSPACE_HI + 1e-9)
        assert len(interpenetrating_pairs(lo, hi)[0]) == 0
        assert all(u.patterns for u in support_units(lo, hi)), "every two-tier unit is a stability pattern"
        assert lp_stability(s, library).stable
        assert {b.type for b in s.blocks} <= set(library.names)


def test_generator_is_reproducible_and_seeds_differ():
    gen = StructureGenerator(BlockLibrary.default())
    a, b, c = gen.generate(3), gen.generate(3), gen.generate(4)
    assert a.to_dict() == b.to_dict()
    assert a.to_dict() != c.to_dict()


def test_generator_reaches_multi_level_structures_and_the_size_range():
    gen = StructureGenerator(BlockLibrary.default(), GeneratorConfig(min_blocks=20, max_blocks=30))
    s = gen.generate(0)
    lo, hi = s.lo_hi()
    assert 20 <= len(s) <= 30 and hi[:, 2].max() > 0.1


def test_examples_satisfy_their_relation():
    from stackitup_drake.relations import STABILITY_PATTERNS, pattern_holds, relation_holds

    s = StructureGenerator(BlockLibrary.default()).generate(1)
    exs = examples_from_structure(s)
    assert exs
    for name, examples in exs.items():
        for e in examples:
            lo, hi = e.positions - e.sizes / 2, e.positions + e.sizes / 2
            if name in STABILITY_PATTERNS:
                base = list(np.flatnonzero(e.tiers == 1))
                top = list(np.flatnonzero(e.tiers == 2))
                assert pattern_holds(name, lo, hi, base, top)
            else:
                assert relation_holds(name, lo, hi), name


def test_build_datasets_writes_every_relation_with_one_worker_or_two(tmp_path):
    lib = BlockLibrary.default()
    one = build_datasets(lib, tmp_path / "one", min_per_relation=3, workers=1, batch_size=20, progress=False)
    two = build_datasets(lib, tmp_path / "two", min_per_relation=3, workers=2, batch_size=20, progress=False)
    assert min(one.counts.values()) >= 3 and set(one.counts) == set(ALL_RELATIONS)
    assert one.counts == two.counts and one.structures == two.structures  # independent of the worker count
    sets = load_datasets(tmp_path / "one")
    assert set(sets) == set(ALL_RELATIONS)
    bridge = sets["two-pillar-single-top-bridge"]
    assert bridge.sizes.shape[1:] == (3, 3) and bridge.mask.all() and set(bridge.tiers[0]) == {1, 2}
    manifest = json.loads((tmp_path / "one" / "manifest.json").read_text())
    assert manifest["structures"] == one.structures
    lines = (tmp_path / "one" / "structures.jsonl").read_text().splitlines()
    assert len(lines) == one.structures and json.loads(lines[0])["blocks"]
    round_trip = RelationDataset.load(tmp_path / "one" / "left-of.npz")
    assert len(round_trip) == one.counts["left-of"]


def test_build_datasets_on_a_local_ray_instance(tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        lib = BlockLibrary.default()
        r = build_datasets(lib, tmp_path / "ray", min_per_relation=2, ray_address="auto", batch_size=20, progress=False)
        local = build_datasets(lib, tmp_path / "local", min_per_relation=2, workers=1, batch_size=20, progress=False)
        assert r.counts == local.counts
    finally:
        ray.shutdown()


def test_generator_accepts_pattern_tiers_only_with_a_margin():
    """A 4 cm column centred on three 3 cm cubes in a row is a pyramid by its classifier, but only on its knife
    edge (it overlaps the outer cubes by 5 mm, the classifier asks for 4.5): the generator must not build it."""
    from stackitup_drake.relations import pattern_holds
    from stackitup_drake.synth.generator import _arrays, _box, _holds_with_margin

    types = {"cube_s": {"size": [0.03, 0.03, 0.03], "color": "#e6194b", "mass": 0.03},
             "tall": {"size": [0.04, 0.04, 0.15], "color": "#3cb44b", "mass": 0.17}}
    lib = BlockLibrary.from_dict({"name": "knife-edge", "units": "m", "types": types})
    gen = StructureGenerator(lib)
    name = "n-base-single-overhead-pyramid"
    bases = gen._row(["cube_s"] * 3, 0, [0.0, 0.0], np.zeros(2), 0.0, flush_front=True)
    lo, hi = _arrays(bases + [_box(lib, "tall", (0.0, 0.0), 0.03)])
    assert pattern_holds(name, lo, hi, [0, 1, 2], [3])
    assert not _holds_with_margin(name, lo, hi, np.array([1, 1, 1, 2]))
    assert all(gen._sample_tops(np.random.default_rng(s), name, bases, bases) is None for s in range(5))

    # An 8 cm brick across all three holds with a margin (it overlaps the outer cubes by 2.5 cm).
    types["brick"] = {"size": [0.08, 0.03, 0.02], "color": "#911eb4", "mass": 0.04}
    wide = StructureGenerator(BlockLibrary.from_dict({"name": "with-brick", "units": "m", "types": types}))
    tops = wide._sample_tops(np.random.default_rng(0), name, bases, bases)
    assert tops is not None and tops[0].type == "brick"


def test_generator_builds_pyramids_on_square_and_l_shaped_bases():
    config = GeneratorConfig(pattern_weights={"n-base-single-overhead-pyramid": 50})
    gen = StructureGenerator(BlockLibrary.default(), config)
    shapes = set()
    for seed in range(20):
        lo, hi = gen.generate(seed).lo_hi()
        for unit in support_units(lo, hi):
            if "n-base-single-overhead-pyramid" in unit.patterns:
                centres = (lo[unit.base] + hi[unit.base])[:, :2] / 2
                columns = [len(np.unique(np.round(centres[:, a], 6))) for a in (0, 1)]
                shapes.add("row" if min(columns) == 1 else "2d")
    assert shapes == {"row", "2d"}
