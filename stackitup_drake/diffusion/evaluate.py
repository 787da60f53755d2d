"""How often a relation model's raw samples satisfy its relation (by the relation's own classifier)."""

from __future__ import annotations

import numpy as np
import torch

from stackitup_drake.diffusion.margin import satisfied
from stackitup_drake.diffusion.nets import SCALE
from stackitup_drake.diffusion.sampler import sample_single
from stackitup_drake.diffusion.train import split_dataset
from stackitup_drake.synth.datasets import RelationDataset


def held_out_satisfaction(model, dataset: RelationDataset, n: int = 500, seed: int = 0, levels: int = 100) -> float:
    """Fraction of raw samples (for held-out geometries) that satisfy the model's relation."""
    split = split_dataset(dataset, model.spec.arity, held_out=True)
    if len(split.sizes) == 0:
        return float("nan")
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(split.sizes), size=min(n, len(split.sizes)), replace=False)
    sizes = (split.sizes[idx] * SCALE).numpy()
    mask, tiers = split.mask[idx].numpy(), split.tiers[idx].numpy()
    with torch.no_grad():
        pos = sample_single(model, sizes, mask, tiers, levels=levels, seed=seed)
    return float(satisfied(model.spec.relation, sizes, pos, mask, tiers).mean())
