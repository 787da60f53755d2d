"""The diffusion code kept honest: a tiny model trains, resumes, saves compact weights, samples, composes."""

import numpy as np
import torch

from stackitup_drake import BlockLibrary
from stackitup_drake.diffusion.nets import RelationDenoiser, spec_for
from stackitup_drake.diffusion.sampler import Instance, RelationModels, sample_poses, sample_single
from stackitup_drake.diffusion.train import TrainConfig, load_model, train_relation, train_relations
from stackitup_drake.synth.datasets import build_datasets


def test_spec_picks_mlp_for_fixed_arity_and_transformer_for_groups():
    assert spec_for("left-of").backbone == "mlp" and spec_for("left-of").arity == 2
    assert spec_for("center-in").arity == 1
    assert spec_for("two-pillar-single-top-bridge").arity == 3 and spec_for("two-pillar-single-top-bridge").tiers
    assert spec_for("regular-grid-compact").backbone == "transformer"
    assert spec_for("n-base-m-overhead-pyramid").backbone == "transformer"


def test_transformer_respects_the_padding_mask():
    torch.manual_seed(0)
    model = RelationDenoiser(spec_for("horizontal-aligned-in-a-line", max_arity=5)).eval()
    poses, sizes = torch.randn(1, 5, 3), torch.rand(1, 5, 3)
    mask = torch.tensor([[True, True, True, False, False]])
    tiers = torch.zeros(1, 5, dtype=torch.long)
    t = torch.tensor([10])
    a = model(poses, sizes, tiers, mask, t)
    poses2 = poses.clone()
    poses2[0, 3:] = 100.0  # padded slots must not change the real ones
    b = model(poses2, sizes, tiers, mask, t)
    assert torch.allclose(a[0, :3], b[0, :3], atol=1e-5) and torch.all(b[0, 3:] == 0)


def test_transformer_batches_hold_one_block_count_and_weight_every_block_alike():
    from stackitup_drake.diffusion.train import BatchSampler

    lengths = torch.tensor([2] * 600 + [3] * 300 + [5] * 100)  # mean 2.6 blocks
    mask = torch.arange(6)[None] < lengths[:, None]
    batches = BatchSampler(mask, 32, by_length=True, gen=torch.Generator().manual_seed(0))
    seen = {2: 0, 3: 0, 5: 0}
    for _ in range(2000):
        idx, slots, weight = batches()
        assert torch.all(lengths[idx] == slots) and abs(weight - slots / 2.6) < 1e-6
        seen[slots] += 1
    assert abs(seen[2] / 2000 - 0.6) < 0.04 and abs(seen[3] / 2000 - 0.3) < 0.04 and abs(seen[5] / 2000 - 0.1) < 0.03
    idx, slots, weight = BatchSampler(mask, 32, by_length=False, gen=torch.Generator().manual_seed(0))()
    assert len(idx) == 32 and slots is None and weight == 1.0  # MLPs: plain uniform batches


def test_tiny_training_run_learns_resumes_and_samples(tmp_path):
    lib = BlockLibrary.default()
    build_datasets(lib, tmp_path / "data", min_per_relation=3, workers=1, batch_size=20, progress=False)
    cfg = TrainConfig(steps=60, batch_size=64, checkpoint_every=30)
    first = train_relation("left-of", tmp_path / "data", tmp_path / "w", tmp_path / "work", cfg, progress=False)
    log = (tmp_path / "work" / "left-of.loss.csv").read_text().splitlines()
    assert log[0] == "step,loss" and len(log) == 1 + 60 // 50
    losses = [float(line.split(",")[1]) for line in log[1:]]
    assert all(np.isfinite(losses))
    again = train_relation("left-of", tmp_path / "data", tmp_path / "w", tmp_path / "work", cfg, progress=False)
    assert again["seconds_this_run"] < first["seconds_this_run"] + 1  # resumed at the end: nothing to do
    assert again["final_loss"] == first["final_loss"]
    blob = torch.load(tmp_path / "w" / "left-of.pt", weights_only=True)
    assert all(v.dtype == torch.float16 for v in blob["state"].values())
    model = load_model(tmp_path / "w" / "left-of.pt")
    sizes = np.tile([[0.04, 0.04, 0.04]], (4, 2, 1))
    out = sample_single(model, sizes, np.ones((4, 2), bool), np.zeros((4, 2), int), levels=10)
    assert out.shape == (4, 2, 3) and np.isfinite(out).all()
    models = RelationModels(tmp_path / "w")
    poses = sample_poses(models, np.array([[0.04, 0.04, 0.04]] * 3), [Instance("left-of", (0, 1)), Instance("left-of", (1, 2))],
                         candidates=2, levels=5, langevin_steps=1)
    assert poses.shape == (2, 3, 3) and np.isfinite(poses).all()


def test_parallel_training_matches_sequential_and_resumes_only_its_own_recipe(tmp_path):
    build_datasets(BlockLibrary.default(), tmp_path / "data", min_per_relation=3, workers=1, batch_size=20,
                   progress=False)
    cfg = TrainConfig(steps=20, batch_size=32, checkpoint_every=20)
    rels = ["left-of", "center-in"]
    seq = {s["relation"]: s for s in train_relations(rels, tmp_path / "data", tmp_path / "seq", tmp_path / "ws", cfg)}
    par = {s["relation"]: s for s in train_relations(rels, tmp_path / "data", tmp_path / "par", tmp_path / "wp", cfg, jobs=2)}
    assert set(seq) == set(par) == set(rels)
    for rel in rels:
        a = torch.load(tmp_path / "seq" / f"{rel}.pt", weights_only=True)["state"]
        b = torch.load(tmp_path / "par" / f"{rel}.pt", weights_only=True)["state"]
        assert all(torch.allclose(a[k].float(), b[k].float(), atol=2e-3) for k in a)
    # The finished checkpoint of one recipe is not resumed by another: the run trains from scratch.
    uniform = TrainConfig(steps=20, batch_size=32, checkpoint_every=20, low_noise_fraction=0.0)
    again = train_relation("left-of", tmp_path / "data", tmp_path / "seq", tmp_path / "ws", uniform, progress=False)
    assert again["low_noise_fraction"] == 0.0 and again["final_loss"] != seq["left-of"]["final_loss"]


def test_noise_levels_are_dense_where_contacts_are_decided():
    from stackitup_drake.diffusion.sampler import _levels

    ts = _levels(30)
    assert ts[0] == 1000 and ts[-1] == 1 and ts == sorted(set(ts), reverse=True)
    gaps = -np.diff(ts)
    assert gaps[-1] < gaps[0] / 10 and sum(t <= 100 for t in ts) >= 8  # a uniform spacing gives 3 below 100
    assert _levels(10, start=300)[0] == 300


def test_grounding_a_sketch_graph_with_freshly_trained_models(tmp_path):
    """The whole grounding path on real trained (tiny) models: sample, refine, pick; a missing model is a
    clear error."""
    import pytest

    from stackitup_drake import api
    from stackitup_drake.errors import StackitupError
    from stackitup_drake.grounding.ground import ground_graph

    lib = BlockLibrary.default()
    parsed = api.parse()  # the shipped example: a bridge with a cube on top, and a tower with a bar
    needed = sorted({r.type for r in parsed.graph.relations})
    with pytest.raises(StackitupError, match="no trained diffusion model"):
        ground_graph(parsed.graph, lib, RelationModels(tmp_path / "empty"))
    build_datasets(lib, tmp_path / "data", min_per_relation=3, workers=1, batch_size=20, progress=False)
    cfg = TrainConfig(steps=20, batch_size=32, checkpoint_every=20)
    for rel in needed:
        train_relation(rel, tmp_path / "data", tmp_path / "w", tmp_path / "work", cfg, progress=False)
    result = ground_graph(parsed.graph, lib, RelationModels(tmp_path / "w"), candidates=2, levels=5)
    lo, hi = result.structure.lo_hi()
    assert len(result.structure) == len(parsed.sketch.boxes) and np.all(lo[:, 2] >= -1e-9)
    assert len(result.candidates) == 2 and 0.0 <= result.satisfaction <= 1.0


def test_stacked_composite_estimate_equals_one_model_call_per_instance(tmp_path):
    """CompositeEps (stacked MLPs and transformers, precomputed encodings) gives exactly what calling each
    model on each relation instance and averaging per block gives, for models with and without block-offset
    features."""
    from stackitup_drake.diffusion.composite import CompositeEps, _TransformerGroup
    from stackitup_drake.diffusion.nets import normalise_sizes
    from stackitup_drake.diffusion.sampler import _batches, _levels
    from stackitup_drake.diffusion.train import save_weights

    torch.manual_seed(0)
    for relation, relative in [("center-in", False), ("left-of", True), ("touching-along-x", True),
                               ("near-along-x", False), ("two-pillar-single-top-bridge", True),
                               ("horizontal-aligned-in-a-line", True), ("n-pillar-single-top-bridge", True),
                               ("depth-aligned-in-a-line", False)]:
        model = RelationDenoiser(spec_for(relation, max_arity=5, relative=relative))
        save_weights(model, tmp_path / f"{relation}.pt", {})
    models = RelationModels(tmp_path)
    instances = [  # MLPs of arity 1, 2 (two instance-count buckets, with and without offsets) and 3;
        # transformers stacked (one with tiers, instances of different lengths) and alone; block 5 in none
        Instance("center-in", (0,)), Instance("left-of", (0, 1)), Instance("left-of", (1, 2)),
        Instance("left-of", (2, 3)), Instance("touching-along-x", (3, 4)), Instance("near-along-x", (0, 4)),
        Instance("two-pillar-single-top-bridge", (0, 1, 2), (1, 1, 2)),
        Instance("horizontal-aligned-in-a-line", (1, 2, 3, 4)), Instance("horizontal-aligned-in-a-line", (0, 3)),
        Instance("n-pillar-single-top-bridge", (0, 1, 3, 2), (1, 1, 1, 2)),
        Instance("n-pillar-single-top-bridge", (1, 2, 3, 4, 0), (1, 1, 1, 1, 2)),
        Instance("depth-aligned-in-a-line", (0, 4, 2)),
    ]
    sizes = normalise_sizes(torch.tensor([[0.05, 0.05, 0.05], [0.03, 0.03, 0.1], [0.12, 0.03, 0.03]] * 2))
    k, levels = 3, _levels(5)
    batches = _batches(models, instances)
    composite = CompositeEps(batches, sizes, k, levels, dtype=torch.float32)
    fast = CompositeEps(batches, sizes, k, levels)  # bfloat16 where the CPU has it
    stacked = [len(part.batches) for part in composite.parts if isinstance(part, _TransformerGroup)]
    assert sorted(stacked) == [1, 2]
    x = torch.randn((k, 6, 3), generator=torch.Generator().manual_seed(0))
    with torch.no_grad():
        for t in levels[::2]:
            total, count = torch.zeros_like(x), torch.zeros(6)
            for b in batches:
                for row, m, tiers in zip(b.index, b.mask, b.tiers):
                    eps = b.model(x[:, row], sizes[row].expand(k, -1, -1), tiers.expand(k, -1), m.expand(k, -1),
                                  torch.full((k,), t))
                    total[:, row[m]] += eps[:, m]
                    count[row[m]] += 1
            expected = total / count.clamp(min=1)[None, :, None]
            expected[:, 5] = 0.3 * x[:, 5]
            assert torch.allclose(composite(x, t, 0.3), expected, atol=1e-4)
            assert (fast(x, t, 0.3) - expected).norm() <= 0.02 * expected.norm()


def test_training_keeps_only_positives_with_a_margin_from_the_classifiers_boundaries():
    from stackitup_drake.relations.margin import robust, satisfied

    # A 3 cm cube on a 3 cm cube: the cantilever needs an overhang beyond EPS_REL x 3 cm = 4.5 mm and the top's
    # centre over the base (under 15 mm). 4.6 mm is a positive on the boundary; 9 mm is in the middle of the band.
    sizes = np.full((3, 2, 3), 0.03)
    positions = np.zeros((3, 2, 3))
    positions[:, 0, 2], positions[:, 1, 2] = 0.015, 0.045
    positions[:, 1, 0] = [0.0046, 0.009, 0.002]  # the last one is "fully" supported: no cantilever at all
    mask, tiers = np.ones((3, 2), dtype=bool), np.tile([1, 2], (3, 1))
    rel = "cantilever-with-counterbalance"
    assert satisfied(rel, sizes, positions, mask, tiers).tolist() == [True, True, False]
    assert robust(rel, sizes, positions, mask, tiers, margin=0.25, trials=16).tolist() == [False, True, False]
    assert robust(rel, sizes, positions, mask, tiers, margin=0.0).tolist() == [True, True, False]

    # Training keeps the examples robust to the largest margin that keeps at least half of them; all of them
    # where no margin does (then the relation's region is thin everywhere and filtering would distort it).
    from stackitup_drake.diffusion.nets import normalise_poses, normalise_sizes
    from stackitup_drake.diffusion.train import Split, robust_split

    def split(offsets):
        p = np.zeros((len(offsets), 2, 3))
        p[:, 0, 2], p[:, 1, 2], p[:, 1, 0] = 0.015, 0.045, offsets
        return Split(normalise_poses(torch.tensor(p, dtype=torch.float32)),
                     normalise_sizes(torch.full((len(offsets), 2, 3), 0.03)),
                     torch.tensor([[1, 2]] * len(offsets)), torch.ones((len(offsets), 2), dtype=torch.bool))

    kept, margin = robust_split(rel, split([0.0046, 0.009, 0.010]), (0.25,), seed=0)
    assert len(kept.poses) == 2 and margin == 0.25
    kept, margin = robust_split(rel, split([0.0046, 0.0047, 0.009]), (0.25,), seed=0)
    assert len(kept.poses) == 3 and margin == 0.0
    # Two blocks move by up to 2 x margin x 4.5 mm relative to each other: a 9.75 mm overhang keeps its
    # cantilever (4.5-15 mm) under any nudge of margin 0.5, 7 mm under any of 0.25 (under 0.5 in ~43 % of
    # cases), 4.6 mm under almost none.
    kept, margin = robust_split(rel, split([0.00975] * 10 + [0.0046] * 5), (0.5, 0.25), seed=0)
    assert len(kept.poses) == 10 and margin == 0.5
    kept, margin = robust_split(rel, split([0.00975] * 10 + [0.007] * 40 + [0.0046] * 30), (0.5, 0.25), seed=0)
    assert 50 <= len(kept.poses) <= 52 and margin == 0.25


def test_vectorised_satisfaction_of_fixed_arity_relations_matches_the_classifiers():
    """satisfied() checks pair and table relations in one vectorised call; it must give what each example's
    classifier gives, on boxes that satisfy and violate each relation."""
    from stackitup_drake.relations.margin import satisfied
    from stackitup_drake.relations import relation_holds

    rng = np.random.default_rng(0)
    n = 400
    sizes = rng.choice([0.03, 0.05, 0.1], size=(n, 2, 3))
    positions = np.zeros((n, 2, 3))
    positions[:, 0, 2] = sizes[:, 0, 2] / 2
    # The second block beside, on top of, or near the first, with small offsets, so every relation is met
    # by some examples and missed by others.
    positions[:, 1] = positions[:, 0] + rng.choice([-1, 0, 1], size=(n, 3)) * (sizes[:, 0] + sizes[:, 1]) / 2
    positions[:, 1] += rng.normal(0, 1, size=(n, 3)) * [0.006, 0.006, 0.0005]
    positions[:, 1, 2] = np.maximum(positions[:, 1, 2], sizes[:, 1, 2] / 2)
    swap = rng.random(n) < 0.5  # either argument on top
    sizes[swap], positions[swap] = sizes[swap][:, ::-1], positions[swap][:, ::-1]
    mask, tiers = np.ones((n, 2), dtype=bool), np.zeros((n, 2), dtype=int)
    for relation in ["left-of", "touching-along-x", "supported-by-partially", "vertical-aligned-left", "near-along-y"]:
        lo, hi = positions - sizes / 2, positions + sizes / 2
        expected = [relation_holds(relation, lo[i], hi[i]) for i in range(n)]
        got = satisfied(relation, sizes, positions, mask, tiers)
        assert got.tolist() == expected and 0 < sum(expected) < n, relation
    one = (sizes[:, :1], positions[:, :1], mask[:, :1], tiers[:, :1])
    for relation in ["center-in", "left-in"]:
        lo, hi = one[1] - one[0] / 2, one[1] + one[0] / 2
        assert satisfied(relation, *one).tolist() == [relation_holds(relation, lo[i], hi[i]) for i in range(n)]


def test_sampling_temperature_is_calibrated_on_validation_structures_and_recorded(tmp_path):
    """The held-out structures split into disjoint validation and test halves; calibration samples the
    shipped left-of model at each temperature on the validation half and records its pick where
    RelationModels finds it."""
    import json
    import shutil

    from stackitup_drake.diffusion.evaluate import (
        TEMPERATURES,
        calibrate_temperature,
        held_out_satisfaction,
        record_temperatures,
    )
    from stackitup_drake.diffusion.sampler import default_weights_dir
    from stackitup_drake.diffusion.train import TEST, VALIDATION, split_dataset
    from stackitup_drake.synth.datasets import RelationDataset, examples_from_structure
    from stackitup_drake.synth.generator import StructureGenerator

    gen = StructureGenerator(BlockLibrary.default())
    examples, sources = [], []
    for index in range(40):  # held out: structures 0, 10, 20, 30; validation 0 and 20, test 10 and 30
        found = examples_from_structure(gen.generate(index)).get("left-of", [])
        examples += found
        sources += [index] * len(found)
    ds = RelationDataset.from_examples("left-of", examples, sources)
    held = len(split_dataset(ds, 2, held_out=True).poses)
    halves = [len(split_dataset(ds, 2, held_out=True, part=p).poses) for p in (VALIDATION, TEST)]
    assert min(halves) > 0 and sum(halves) == held

    shutil.copy(default_weights_dir() / "left-of.pt", tmp_path / "left-of.pt")
    models = RelationModels(tmp_path)
    assert models.temperature("left-of") == 1.0  # nothing calibrated yet
    best, rates = calibrate_temperature(models["left-of"], ds, n=100)
    assert best in TEMPERATURES and set(rates) == set(TEMPERATURES)
    assert rates[best] == max(rates.values()) and rates[best] > 0.9
    record_temperatures(tmp_path, {"left-of": (best, rates)})
    assert json.loads((tmp_path / "sampling.json").read_text())["left-of"]["temperature"] == best
    assert RelationModels(tmp_path).temperature("left-of") == best
    result = held_out_satisfaction(models["left-of"], ds, n=100, temperature=best)
    assert result.examples == min(100, halves[1]) and result.satisfied > 0.9
