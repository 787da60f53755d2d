"""Composed sampling: the product of the relation models' distributions by annealed ULA.

For a graph with N blocks and relation instances r, the composite noise estimate of block i is the mean of
the estimates of the relation instances it takes part in (each model sees only its own blocks), so a block
in many relations moves no faster than one in a single relation. At each of ``levels`` noise levels,
``langevin_steps`` unadjusted Langevin steps sample the product at that level, then one ancestral step
moves on to the next, lower level. All instances of one relation type are batched into one forward pass,
for all K candidate structures at once, and MLP models of one arity run stacked (see composite.py).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import torch

from stackitup_drake import defaults
from stackitup_drake.diffusion.composite import CompositeEps, InstanceBatch
from stackitup_drake.diffusion.nets import RelationDenoiser, denormalise_poses, normalise_poses, normalise_sizes
from stackitup_drake.diffusion.schedule import T, alpha_bar
from stackitup_drake.diffusion.train import load_model

LEVEL_SPACING_POWER = 2.0
# 20 noise levels x 2 Langevin steps (40 composite evaluations, 60 with the ancestral steps) ground as well
# as 30 x 3 (120): as many relations kept and structures stable after refinement on generator graphs, and
# the same `stackitup evaluate` table on the development sketches, in less time (figures: docs/benchmarks.md).
DEFAULT_LEVELS = 20
DEFAULT_LANGEVIN_STEPS = 2


def default_weights_dir() -> Path:
    return Path(str(resources.files("stackitup_drake").joinpath("data", "weights")))


SAMPLING_FILE = "sampling.json"  # per-relation sampling temperatures, beside the weights


class RelationModels:
    """The trained denoisers, loaded lazily from a weights folder (default: the package's)."""

    def __init__(self, weights_dir: str | Path | None = None, device: str = "cpu"):
        self.dir = Path(weights_dir) if weights_dir else default_weights_dir()
        self.device = device
        self._models: dict[str, RelationDenoiser] = {}
        self._sampling: dict | None = None

    def temperature(self, relation: str) -> float:
        """The single-relation sampling temperature calibrated for ``relation`` (``stackitup calibrate``,
        stored in the weights folder's sampling.json); 1 where none was calibrated."""
        if self._sampling is None:
            path = self.dir / SAMPLING_FILE
            self._sampling = json.loads(path.read_text()) if path.exists() else {}
        return float(self._sampling.get(relation, {}).get("temperature", 1.0))

    def available(self) -> list[str]:
        return sorted(p.stem for p in self.dir.glob("*.pt"))

    def __contains__(self, relation: str) -> bool:
        return relation in self._models or (self.dir / f"{relation}.pt").exists()

    def __getitem__(self, relation: str) -> RelationDenoiser:
        if relation not in self._models:
            self._models[relation] = load_model(self.dir / f"{relation}.pt", self.device)
        return self._models[relation]


@dataclass(frozen=True)
class Instance:
    """A relation instance over block indices (0..N-1); tiers 1 = base, 2 = top for patterns."""

    relation: str
    blocks: tuple[int, ...]
    tiers: tuple[int, ...] = ()


def _batches(models: RelationModels, instances: list[Instance]) -> list[InstanceBatch]:
    by_type: dict[str, list[Instance]] = {}
    for inst in instances:
        if inst.relation in models:
            by_type.setdefault(inst.relation, []).append(inst)
    batches = []
    for name, insts in sorted(by_type.items()):
        model = models[name]
        arity = model.spec.arity
        insts = [i for i in insts if len(i.blocks) <= arity]  # longer rows are left to the refinement
        if not insts:
            continue
        index = torch.zeros((len(insts), arity), dtype=torch.long)
        mask = torch.zeros((len(insts), arity), dtype=torch.bool)
        tiers = torch.zeros((len(insts), arity), dtype=torch.long)
        for r, inst in enumerate(insts):
            k = len(inst.blocks)
            index[r, :k] = torch.tensor(inst.blocks)
            mask[r, :k] = True
            if inst.tiers:
                tiers[r, :k] = torch.tensor(inst.tiers)
        batches.append(InstanceBatch(model, index, mask, tiers))
    return batches


def _levels(levels: int, start: int = T) -> list[int]:
    """``levels`` noise levels from ``start`` down to 1, spaced quadratically: dense at low noise, where
    millimetre contacts and alignments are decided (the modes of a narrow overhang are a few mm apart),
    sparse at high noise, where little but the coarse layout changes."""
    u = np.linspace(1.0, 0.0, levels)
    return sorted({int(round(1 + (start - 1) * v**LEVEL_SPACING_POWER)) for v in u}, reverse=True)


@torch.no_grad()
def sample_poses(
    models: RelationModels,
    sizes_m: np.ndarray,
    instances: list[Instance],
    candidates: int = defaults.CANDIDATES,
    levels: int = DEFAULT_LEVELS,
    langevin_steps: int = DEFAULT_LANGEVIN_STEPS,
    step_scale: float = 0.05,
    seed: int = 0,
    init_m: np.ndarray | None = None,
    init_level: int | None = None,
) -> np.ndarray:
    """K candidate centroid sets (K, N, 3) in metres for blocks of sizes ``sizes_m`` (N, 3).

    With ``init_m`` (N, 3) the chain starts from those positions noised to ``init_level`` (SDEdit), so a
    sketch's front view guides the sample; otherwise from pure noise."""
    gen = torch.Generator().manual_seed(seed)
    n = len(sizes_m)
    sizes = normalise_sizes(torch.as_tensor(np.asarray(sizes_m), dtype=torch.float32))
    ab = alpha_bar()
    start = T if init_m is None or init_level is None else init_level
    ts = _levels(levels, start)
    composite_eps = CompositeEps(_batches(models, instances), sizes, candidates, ts)
    noise = torch.randn((candidates, n, 3), generator=gen)
    if init_m is None or init_level is None:
        x = noise
    else:
        x0 = normalise_poses(torch.as_tensor(np.asarray(init_m), dtype=torch.float32))[None]
        x = ab[start].sqrt() * x0 + (1 - ab[start]).sqrt() * noise
    for i, t in enumerate(ts):
        sigma2 = float(1 - ab[t])
        for _ in range(langevin_steps):  # ULA at this level: x += eta * score + sqrt(2 eta) xi
            eps = composite_eps(x, t, np.sqrt(sigma2))
            eta = step_scale * sigma2
            x = x - eta / np.sqrt(sigma2) * eps + np.sqrt(2 * eta) * torch.randn(x.shape, generator=gen)
        s = ts[i + 1] if i + 1 < len(ts) else 0
        eps = composite_eps(x, t, np.sqrt(sigma2))
        x = _ancestral_step(x, eps, float(ab[t]), float(ab[s]), gen)
    return denormalise_poses(x).numpy().astype(float)


def _ancestral_step(x: torch.Tensor, eps: torch.Tensor, ab_t: float, ab_s: float, gen,
                    temperature: float = 1.0) -> torch.Tensor:
    """One DDPM reverse step from level t to the lower level s (strided), with a clipped x0 estimate;
    ``temperature`` scales the step's noise."""
    x0 = ((x - np.sqrt(1 - ab_t) * eps) / np.sqrt(ab_t)).clamp(-2, 2)
    if ab_s >= 1.0:
        return x0
    beta = 1 - ab_t / ab_s
    mean = (np.sqrt(ab_s) * beta / (1 - ab_t)) * x0 + (np.sqrt(ab_t / ab_s) * (1 - ab_s) / (1 - ab_t)) * x
    var = beta * (1 - ab_s) / (1 - ab_t)
    return mean + temperature * np.sqrt(var) * torch.randn(x.shape, generator=gen)


@torch.no_grad()
def sample_single(model: RelationDenoiser, sizes_m: np.ndarray, mask: np.ndarray, tiers: np.ndarray,
                  levels: int = 100, seed: int = 0, temperature: float = 1.0) -> np.ndarray:
    """Raw samples of one relation model: (B, A, 3) centroids in metres for (B, A, 3) sizes (ancestral
    sampling over ``levels`` strided steps, no composition, no refinement). A ``temperature`` below 1
    scales down each step's noise, drawing samples closer to the model's modes (see
    RelationModels.temperature)."""
    gen = torch.Generator().manual_seed(seed)
    sizes = normalise_sizes(torch.as_tensor(sizes_m, dtype=torch.float32))
    m = torch.as_tensor(mask, dtype=torch.bool)
    tr = torch.as_tensor(tiers, dtype=torch.long)
    ab = alpha_bar()
    ts = _levels(levels)
    x = torch.randn(sizes.shape, generator=gen) * m[..., None]
    for i, t in enumerate(ts):
        eps = model(x, sizes, tr, m, torch.full((len(x),), t, dtype=torch.long))
        s = ts[i + 1] if i + 1 < len(ts) else 0
        x = _ancestral_step(x, eps, float(ab[t]), float(ab[s]), gen, temperature) * m[..., None]
    return denormalise_poses(x).numpy().astype(float)
