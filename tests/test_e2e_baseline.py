"""The end-to-end diffusion baseline (stackitup_drake.baselines.e2e): data preparation, a few training steps,
a prediction on a development sketch, and the shipped weights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from stackitup_drake.baselines.e2e import (
    E2EModel,
    E2ESpec,
    pack,
    predict_structure,
    settle,
    sketch_order,
    train_e2e,
    training_example,
    visible_blocks,
)
from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.sketch.reader import read_sketch
from stackitup_drake.stability.geometry import validate_structure
from stackitup_drake.synth.generator import StructureGenerator

DATA = Path(__file__).resolve().parent / "data"
SKETCHES = DATA  # the suite's own sketches (../shared/sketches is a benchmark, not a fixture)
DEV = SKETCHES / "dev"


def _block(bid, lib, name, lo):
    size = np.array(lib[name].size)
    return Block(bid, name, size, np.asarray(lo, float) + size / 2)


def _resting(structure: Structure) -> bool:
    """Every block's bottom is on the table or on the top of a block under its footprint."""
    lo, hi = structure.lo_hi()
    for i in range(len(lo)):
        if abs(lo[i, 2]) < 1e-9:
            continue
        under = [j for j in range(len(lo)) if j != i and abs(hi[j, 2] - lo[i, 2]) < 1e-9
                 and (np.minimum(hi[i, :2], hi[j, :2]) - np.maximum(lo[i, :2], lo[j, :2]) > 0).all()]
        if not under:
            return False
    return True


def test_visible_blocks_drop_occluded_ones():
    lib = BlockLibrary.default()
    s = Structure([
        _block(0, lib, "cube_l", [0.0, 0.0, 0.0]),  # front
        _block(1, lib, "cube_s", [0.01, 0.06, 0.0]),  # right behind block 0: hidden
        _block(2, lib, "cube_s", [0.10, 0.06, 0.0]),  # behind, but to the side: visible
        _block(3, lib, "bar", [-0.03, 0.01, 0.05]),  # on top
    ])
    assert sorted(visible_blocks(s)) == [0, 2, 3]


def test_sketch_order_is_rows_bottom_up_then_left_to_right():
    boxes = np.array([[0.1, 0.05, 0.2, 0.08], [0.0, 0.0, 0.05, 0.05], [-0.1, 0.001, -0.05, 0.05]])
    assert sketch_order(boxes).tolist() == [2, 1, 0]


def test_settle_drops_floating_blocks_and_resolves_overlaps():
    sizes = np.array([[0.05, 0.05, 0.05], [0.03, 0.03, 0.03], [0.12, 0.03, 0.03]])
    pos = np.array([[0.0, 0.0, 0.1], [0.2, 0.0, 0.3], [0.0, 0.0, 0.12]])  # floating; block 2 inside block 0
    out = settle(sizes, pos)
    assert np.allclose(out[:, :2], pos[:, :2])
    assert np.allclose(out[:, 2], [0.025, 0.015, 0.065])
    snapped = settle(sizes, pos + np.array([0.0, 0.0, -0.07]), mode="snap")  # block 0's bottom 5 mm up
    assert np.allclose(snapped[:, 2], [0.025, 0.23, 0.065])  # block 1 stays in mid-air; 2 lifted out of 0


def test_tiny_training_run_and_prediction_on_a_dev_sketch(tmp_path):
    lib = BlockLibrary.default()
    gen = StructureGenerator(lib)
    rng = np.random.default_rng(0)
    examples = [e for e in (training_example(gen.generate(i, n_blocks=4), lib, rng) for i in range(4)) if e]
    assert examples
    data = pack(examples)
    assert data["images"].shape[1:] == (64, 64) and data["images"].dtype == np.uint8
    assert (np.abs(data["poses"][data["mask"]][:, 0]) < 0.3).all()  # centred in x
    out = tmp_path / "e2e.pt"
    model = train_e2e(out, data, steps=3, seed=0, spec=E2ESpec(hidden=32, layers=1, heads=2), batch=4,
                      log_every=0)
    assert out.is_file()
    again = E2EModel.load(out)
    assert again.net.spec.hidden == 32 and again.info["steps"] == 3

    dev_lib = BlockLibrary.load(SKETCHES / "library.json")
    sketch = read_sketch(DEV / "bridge--ink.jpg", dev_lib)
    structure = predict_structure(sketch, dev_lib, seed=0, model=model, steps=10)
    assert [b.id for b in structure.blocks] == [b.id for b in sketch.boxes]
    assert [b.type for b in structure.blocks] == sketch.types
    assert not any(b.hidden for b in structure.blocks)
    validate_structure(structure)
    assert _resting(structure)
    # seeded: the same seed gives the same structure
    same = predict_structure(sketch, dev_lib, seed=0, model=model, steps=10)
    assert np.allclose([b.position for b in same.blocks], [b.position for b in structure.blocks])


def test_shipped_weights_load_and_predict():
    path = E2EModel.default_path()
    assert path.is_file() and path.stat().st_size <= 5_000_000
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    assert all(v.dtype == torch.float16 for v in ckpt["state"].values() if v.is_floating_point())
    model = E2EModel.load()
    assert model.info["steps"] > 0
    dev_lib = BlockLibrary.load(SKETCHES / "library.json")
    sketch = read_sketch(DEV / "step_pyramid--marker.jpg", dev_lib)
    structure = predict_structure(sketch, dev_lib, seed=1, model=model, steps=20)
    assert len(structure) == len(sketch.boxes)
    validate_structure(structure)
    assert _resting(structure)
