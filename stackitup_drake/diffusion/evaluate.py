"""How often a relation model's raw samples satisfy its relation (by the relation's own classifier), and the
sampling temperature that makes them satisfy it most often.

The held-out structures (never trained on) are split in two halves: the *validation* half picks each
model's temperature (:func:`calibrate_temperature`), the *test* half measures it
(:func:`held_out_satisfaction`), so the reported rate is not fitted to the examples it is measured on.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from stackitup_drake.diffusion.nets import SCALE, denormalise_poses
from stackitup_drake.diffusion.sampler import SAMPLING_FILE, sample_single
from stackitup_drake.diffusion.train import TEST, VALIDATION, TrainConfig, split_dataset
from stackitup_drake.io import write_json_atomic
from stackitup_drake.relations.margin import robust, satisfied
from stackitup_drake.synth.datasets import RelationDataset

# Temperatures tried, best first on ties. Lower ones draw samples nearer the modes: the n-base-m pyramid's
# tops then stay over its bases' outline (more of its samples satisfy it at 0.4 than at 1), but a
# cantilever's two modes (overhanging left or right) blur towards the middle, inside its base (fewer satisfy
# it at 0.4; figures: docs/benchmarks.md). Each model gets the one its validation examples favour.
TEMPERATURES = (1.0, 0.7, 0.4)


@dataclass
class HeldOutResult:
    satisfied: float  # share of raw samples that satisfy the relation, over all held-out examples drawn
    robust_share: float  # share of those examples that satisfy it with the training margin themselves
    satisfied_on_robust: float  # the satisfied share over those examples alone (nan if none)
    examples: int  # examples drawn


# Knife edge: a held-out example that fails even the smallest margin the training filter tries.
KNIFE_EDGE_MARGIN = min(TrainConfig().robust_margins)


@dataclass
class _Draw:
    """Up to ``n`` held-out examples of one part, drawn once: sizes and true centroids in metres."""

    sizes: np.ndarray
    truth: np.ndarray
    mask: np.ndarray
    tiers: np.ndarray


def _draw(model, dataset: RelationDataset, n: int, seed: int, part: str | None) -> _Draw | None:
    split = split_dataset(dataset, model.spec.arity, held_out=True, part=part)
    if len(split.sizes) == 0:
        return None
    idx = np.random.default_rng(seed).choice(len(split.sizes), size=min(n, len(split.sizes)), replace=False)
    return _Draw((split.sizes[idx] * SCALE).numpy().astype(float),
                 denormalise_poses(split.poses[idx]).numpy().astype(float),
                 split.mask[idx].numpy(), split.tiers[idx].numpy())


def _satisfied(model, draw: _Draw, seed: int, levels: int, temperature: float) -> np.ndarray:
    """(B,) bool: does each raw sample for the drawn geometries satisfy the model's relation?"""
    with torch.no_grad():
        pos = sample_single(model, draw.sizes, draw.mask, draw.tiers, levels=levels, seed=seed,
                            temperature=temperature)
    return satisfied(model.spec.relation, draw.sizes, pos, draw.mask, draw.tiers)


def held_out_satisfaction(model, dataset: RelationDataset, n: int = 500, seed: int = 0, levels: int = 100,
                          temperature: float = 1.0, part: str | None = TEST,
                          margin: float = KNIFE_EDGE_MARGIN) -> HeldOutResult:
    """Raw samples at ``temperature`` for up to ``n`` held-out geometries of ``part`` (TEST, VALIDATION or
    None for both), checked by the model's relation classifier. Also split by whether the held-out example
    itself keeps its relation under nudges of ``margin`` (the training filter, :func:`margin.robust`): an
    example that holds only on a classifier's knife edge is a geometry the generator should not have
    produced, and one the filter keeps out of training."""
    draw = _draw(model, dataset, n, seed, part)
    if draw is None:
        return HeldOutResult(float("nan"), float("nan"), float("nan"), 0)
    ok = _satisfied(model, draw, seed, levels, temperature)
    keep = robust(model.spec.relation, draw.sizes, draw.truth, draw.mask, draw.tiers, margin, seed=seed)
    on_robust = float(ok[keep].mean()) if keep.any() else float("nan")
    return HeldOutResult(float(ok.mean()), float(keep.mean()), on_robust, len(ok))


def calibrate_temperature(model, dataset: RelationDataset, n: int = 500, seed: int = 0, levels: int = 100,
                          temperatures: tuple[float, ...] = TEMPERATURES) -> tuple[float, dict[float, float]]:
    """The temperature (of ``temperatures``, the first on ties) whose raw samples satisfy the relation most
    often on the validation half of the held-out structures, and every temperature's rate (nan: no
    validation examples)."""
    draw = _draw(model, dataset, n, seed, VALIDATION)
    rates = {t: float("nan") if draw is None else float(_satisfied(model, draw, seed, levels, t).mean())
             for t in temperatures}
    best = max(temperatures, key=lambda t: (np.nan_to_num(rates[t], nan=-1.0), -temperatures.index(t)))
    return best, rates


def record_temperatures(weights_dir: str | Path, calibrated: dict[str, tuple[float, dict[float, float]]]) -> Path:
    """Merge ``{relation: (temperature, rates)}`` into the weights folder's sampling.json (atomically)."""
    path = Path(weights_dir) / SAMPLING_FILE
    table = json.loads(path.read_text()) if path.exists() else {}
    for relation, (temperature, rates) in calibrated.items():
        table[relation] = {"temperature": temperature,
                           "validation_satisfied": {str(t): None if np.isnan(r) else round(r, 4)
                                                    for t, r in rates.items()}}  # None: no validation examples
    write_json_atomic(path, dict(sorted(table.items())))
    return path
