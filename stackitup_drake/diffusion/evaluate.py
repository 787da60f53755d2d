"""How often a relation model's raw samples satisfy its relation (by the relation's own classifier)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from stackitup_drake.diffusion.nets import SCALE, denormalise_poses
from stackitup_drake.diffusion.sampler import sample_single
from stackitup_drake.diffusion.train import TrainConfig, split_dataset
from stackitup_drake.relations.margin import robust, satisfied
from stackitup_drake.synth.datasets import RelationDataset


@dataclass
class HeldOutResult:
    satisfied: float  # share of raw samples that satisfy the relation, over all held-out examples drawn
    robust_share: float  # share of those examples that satisfy it with the training margin themselves
    satisfied_on_robust: float  # the satisfied share over those examples alone (nan if none)


# Knife edge: a held-out example that fails even the smallest margin the training filter tries.
KNIFE_EDGE_MARGIN = min(TrainConfig().robust_margins)


def held_out_satisfaction(model, dataset: RelationDataset, n: int = 500, seed: int = 0, levels: int = 100,
                          margin: float = KNIFE_EDGE_MARGIN) -> HeldOutResult:
    """Raw samples (for held-out geometries) checked by the model's relation classifier. Also split by
    whether the held-out example itself keeps its relation under nudges of ``margin`` (the training
    filter, :func:`margin.robust`): an example that holds only on a classifier's knife edge is a geometry
    the generator should not have produced, and one the filter keeps out of training."""
    split = split_dataset(dataset, model.spec.arity, held_out=True)
    if len(split.sizes) == 0:
        return HeldOutResult(float("nan"), float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    idx = rng.choice(len(split.sizes), size=min(n, len(split.sizes)), replace=False)
    sizes = (split.sizes[idx] * SCALE).numpy().astype(float)
    mask, tiers = split.mask[idx].numpy(), split.tiers[idx].numpy()
    with torch.no_grad():
        pos = sample_single(model, sizes, mask, tiers, levels=levels, seed=seed)
    ok = satisfied(model.spec.relation, sizes, pos, mask, tiers)
    truth = denormalise_poses(split.poses[idx]).numpy().astype(float)
    keep = robust(model.spec.relation, sizes, truth, mask, tiers, margin, seed=seed)
    return HeldOutResult(float(ok.mean()), float(keep.mean()), float(ok[keep].mean()) if keep.any() else float("nan"))
