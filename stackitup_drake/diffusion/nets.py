"""Denoisers epsilon_R(p_t, g, t), one per relation type (appendix C of the paper).

Every model shares one design: a shape encoder (block size -> H), a pose encoder (noisy centroid -> H), a
sinusoidal time encoder, and, for stability patterns, a tier embedding (base / top). Fixed-arity relations
use an MLP backbone over the concatenated block features; variable-arity ones (rows, grids, n-block
patterns) a transformer over one token per block, padded and masked.

Poses and sizes are normalised by the workspace (:data:`CENTRE`, :data:`SCALE`) before they reach a model.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import torch
from torch import nn

from stackitup_drake.relations import GEOMETRIC_RELATIONS, STABILITY_PATTERNS

# Workspace normalisation: x in [-0.3, 0.3], y in [-0.2, 0.2], z in [0, 0.5] m -> about [-1, 1].
CENTRE = (0.0, 0.0, 0.25)
SCALE = 0.3


@dataclass(frozen=True)
class ModelSpec:
    relation: str
    backbone: str  # "mlp" | "transformer"
    arity: int  # number of blocks (the maximum, padded, for transformers)
    hidden: int = 128
    layers: int = 3
    heads: int = 4
    tiers: bool = False  # stability patterns embed each block's tier
    relative: bool = False  # also encode each block's offset from the group in units of its block sizes

    def to_dict(self) -> dict:
        return asdict(self)


def spec_for(relation: str, max_arity: int = 8, hidden: int = 128, relative: bool = True) -> ModelSpec:
    """The model a relation gets: an MLP for fixed arity, a transformer otherwise."""
    if relation in STABILITY_PATTERNS:
        p = STABILITY_PATTERNS[relation]
        fixed = p.n_base.low == p.n_base.high and p.n_top.low == p.n_top.high
        if fixed:
            return ModelSpec(relation, "mlp", p.n_base.low + p.n_top.low, hidden, tiers=True, relative=relative)
        return ModelSpec(relation, "transformer", max_arity, hidden, tiers=True, relative=relative)
    rel = GEOMETRIC_RELATIONS[relation]
    if rel.kind == "group":
        return ModelSpec(relation, "transformer", max_arity, hidden, relative=relative)
    if rel.kind == "table":  # one block: there is no offset between blocks to encode
        return ModelSpec(relation, "mlp", 1, hidden)
    return ModelSpec(relation, "mlp", 2, hidden, relative=relative)


class SinusoidalTime(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.dim = dim
        self.mlp = nn.Sequential(nn.Linear(dim, 2 * dim), nn.Mish(), nn.Linear(2 * dim, dim))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(10000.0) * torch.arange(half, device=t.device) / half)
        angles = t.float()[:, None] * freqs[None]
        return self.mlp(torch.cat([angles.sin(), angles.cos()], dim=-1))


def _encoder(hidden: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(3, hidden), nn.SiLU(), nn.Linear(hidden, hidden))


class RelationDenoiser(nn.Module):
    """epsilon_R: (noisy poses (B, K, 3), sizes (B, K, 3), tiers (B, K), mask (B, K), t (B,)) -> (B, K, 3)."""

    def __init__(self, spec: ModelSpec):
        super().__init__()
        self.spec = spec
        h = spec.hidden
        self.shape_encoder = _encoder(h)
        self.pose_encoder = _encoder(h)
        self.offset_encoder = _encoder(h) if spec.relative else None
        self.time_encoder = SinusoidalTime(h)
        self.tier_embedding = nn.Embedding(3, h) if spec.tiers else None
        if spec.backbone == "mlp":
            k = spec.arity
            self.backbone = nn.Sequential(
                nn.Linear(k * h + h, 4 * h), nn.SiLU(),
                nn.Linear(4 * h, 4 * h), nn.SiLU(),
                nn.Linear(4 * h, 2 * h), nn.SiLU(),
                nn.Linear(2 * h, k * 3),
            )
        else:
            self.slot_embedding = nn.Embedding(spec.arity, h)
            layer = nn.TransformerEncoderLayer(h, spec.heads, 2 * h, dropout=0.0, batch_first=True, norm_first=True)
            self.backbone = nn.TransformerEncoder(layer, spec.layers, enable_nested_tensor=False)
            self.head = nn.Sequential(nn.LayerNorm(h), nn.Linear(h, h), nn.SiLU(), nn.Linear(h, 3))

    def forward(self, poses, sizes, tiers, mask, t) -> torch.Tensor:
        b, k, _ = poses.shape
        tokens = self.shape_encoder(sizes) + self.pose_encoder(poses)
        if self.offset_encoder is not None:
            tokens = tokens + self.offset_encoder(block_offsets(poses, sizes, mask))
        if self.tier_embedding is not None:
            tokens = tokens + self.tier_embedding(tiers.long())
        time = self.time_encoder(t)
        if self.spec.backbone == "mlp":
            x = torch.cat([tokens.reshape(b, -1), time], dim=-1)
            return self.backbone(x).reshape(b, k, 3) * mask[..., None]
        tokens = tokens + time[:, None] + self.slot_embedding(torch.arange(k, device=poses.device))[None]
        out = self.backbone(tokens, src_key_padding_mask=~mask.bool())
        return self.head(out) * mask[..., None]


# Offsets beyond this many block sizes carry no contact information; clipping keeps the inputs bounded at
# high noise, where poses are far apart.
MAX_OFFSET = 8.0


def block_offsets(poses: torch.Tensor, sizes: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Each block's offset from its group's mean centroid, per axis in units of the group's mean block
    extent, for blocks along the second-last axis (..., K, 3). In workspace units a cantilever's 5 mm
    overhang band is 0.015 wide; in block units it is about 0.2, so narrow bands and millimetre contacts
    stand out at low noise."""
    return OffsetFrame(sizes, mask)(poses)


class OffsetFrame:
    """:func:`block_offsets` for fixed sizes and mask, with what depends on them alone computed once."""

    def __init__(self, sizes: torch.Tensor, mask: torch.Tensor):
        m = mask[..., None].to(sizes.dtype)
        n = m.sum(dim=-2, keepdim=True).clamp(min=1)
        self.share = m / n  # each block's weight in its group's mean
        self.inv_extent = 1.0 / ((sizes * m).sum(dim=-2, keepdim=True) / n).clamp(min=1e-3)
        self.mask = m

    def __call__(self, poses: torch.Tensor) -> torch.Tensor:
        centre = (poses * self.share).sum(dim=-2, keepdim=True)
        return ((poses - centre) * self.inv_extent).clamp(-MAX_OFFSET, MAX_OFFSET) * self.mask


def normalise_poses(positions: torch.Tensor) -> torch.Tensor:
    return (positions - torch.tensor(CENTRE, dtype=positions.dtype, device=positions.device)) / SCALE


def denormalise_poses(poses: torch.Tensor) -> torch.Tensor:
    return poses * SCALE + torch.tensor(CENTRE, dtype=poses.dtype, device=poses.device)


def normalise_sizes(sizes: torch.Tensor) -> torch.Tensor:
    return sizes / SCALE
