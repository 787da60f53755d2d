"""The composite noise estimate of a relation graph, evaluated fast for many small models at once.

A graph's score is the sum of one model's estimate per relation instance. Called naively, that is a
dozen or more small forward passes per Langevin step, each dominated by per-call overhead rather than
arithmetic. :class:`CompositeEps` computes the same numbers with far fewer calls:

- everything that does not change during sampling is computed once: the shape (and tier) encodings of
  each instance's blocks, and each model's time encoding at every noise level the sampler visits;
- MLP denoisers of the same arity (and similar instance counts) run together, their weights stacked, as
  batched matrix products (``torch.baddbmm``) over zero-padded instance rows.

Transformers run one model at a time (their fused encoder kernel is already efficient), with the same
precomputed tokens.

Where the CPU multiplies bfloat16 matrices natively (AMX or AVX512-BF16), the per-step layers run in
bfloat16 with float32 accumulation: 4-6x faster products for the stacked MLPs, 1.4x for the small
transformers, and estimates within about 1 % of float32, far below the models' own error. Elsewhere
everything stays float32.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import torch
from torch import nn

from stackitup_drake.diffusion.nets import OffsetFrame, RelationDenoiser


@dataclass
class InstanceBatch:
    """All instances of one relation type: block indices (R, A), padded with 0, and their mask/tiers."""

    model: RelationDenoiser
    index: torch.Tensor  # (R, A) long
    mask: torch.Tensor  # (R, A) bool
    tiers: torch.Tensor  # (R, A) long


def fast_dtype() -> torch.dtype:
    """bfloat16 where the CPU has native bfloat16 matrix units, else float32."""
    probes = ("_is_amx_tile_supported", "_is_avx512_bf16_supported")  # private torch.cpu helpers
    native = any(getattr(torch.cpu, name, lambda: False)() for name in probes)
    return torch.bfloat16 if native else torch.float32


def _add_estimates(batch: InstanceBatch, eps: torch.Tensor, total: torch.Tensor, count: torch.Tensor) -> None:
    """Add one relation type's estimates (K, R, A, 3) to its blocks' totals (K, N, 3) and counts (N,)."""
    flat = batch.index[batch.mask]
    total.index_add_(1, flat, eps[:, batch.mask])
    count.index_add_(0, flat, torch.ones(len(flat), dtype=count.dtype))


def _linears(seq: nn.Sequential) -> list[nn.Linear]:
    return [m for m in seq if isinstance(m, nn.Linear)]


class _StackedEncoder:
    """G pose encoders (Linear, SiLU, Linear) of the same shape, run as batched products. With offset
    encoders as well, the two run as one encoder of twice the width: block-diagonal first layer, summed
    second layer (the same numbers as two encoders added, with half the calls)."""

    def __init__(self, pose: list[nn.Sequential], offset: list[nn.Sequential] | None, dtype: torch.dtype):
        def params(encoders):
            layers = [_linears(e) for e in encoders]
            return ([p[0].weight.T for p in layers], [p[0].bias for p in layers],
                    [p[1].weight.T for p in layers], [p[1].bias for p in layers])

        w1, b1, w2, b2 = params(pose)
        if offset is not None:
            ow1, ob1, ow2, ob2 = params(offset)
            w1 = [torch.block_diag(a, b) for a, b in zip(w1, ow1)]  # (6, 2h)
            b1 = [torch.cat([a, b]) for a, b in zip(b1, ob1)]
            w2 = [torch.cat([a, b]) for a, b in zip(w2, ow2)]  # (2h, h)
            b2 = [a + b for a, b in zip(b2, ob2)]
        self.w1, self.w2 = torch.stack(w1).to(dtype), torch.stack(w2).to(dtype)
        self.b1, self.b2 = torch.stack(b1)[:, None].to(dtype), torch.stack(b2)[:, None].to(dtype)

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        """(G, M, 3 or 6) -> (G, M, h)"""
        return torch.baddbmm(self.b2, nn.functional.silu(torch.baddbmm(self.b1, x, self.w1)), self.w2)


class _MLPGroup:
    """MLP denoisers of one arity and size, stacked: G models, each over its own R_g instances x K candidates."""

    def __init__(self, batches: list[InstanceBatch], sizes: torch.Tensor, k: int, levels: list[int],
                 dtype: torch.dtype = torch.float32):
        self.batches = batches
        self.k = k
        models = [b.model for b in batches]
        arity, h = models[0].spec.arity, models[0].spec.hidden
        self.rows = max(len(b.index) for b in batches) * k  # padded rows per model
        g = len(models)
        # Per model, row = candidate * R + instance, zero-padded to ``rows``. Constant per-block features:
        # shape encoding (+ tier embedding), (G, rows, A, h).
        const = torch.zeros((g, self.rows, arity, h))
        block_sizes = torch.zeros((g, self.rows, arity, 3))
        self.index = torch.zeros((g, self.rows, arity), dtype=torch.long)
        self.mask = torch.zeros((g, self.rows, arity), dtype=torch.bool)
        for i, b in enumerate(batches):
            feats = b.model.shape_encoder(sizes[b.index])
            if b.model.tier_embedding is not None:
                feats = feats + b.model.tier_embedding(b.tiers)
            used = len(b.index) * k
            const[i, :used] = feats.repeat(k, 1, 1)
            block_sizes[i, :used] = sizes[b.index].repeat(k, 1, 1)
            self.index[i, :used] = b.index.repeat(k, 1)
            self.mask[i, :used] = b.mask.repeat(k, 1)
        counts = torch.tensor([len(b.index) for b in batches])[:, None]
        self.candidate = (torch.arange(self.rows) // counts).clamp(max=k - 1)  # padded rows: masked out later

        def stack(layer: int, which: str) -> torch.Tensor:
            return torch.stack([getattr(_linears(m.backbone)[layer], which) for m in models])

        relative = models[0].spec.relative  # one group, one kind (the group key says so)
        self.encoder = _StackedEncoder([m.pose_encoder for m in models],
                                       [m.offset_encoder for m in models] if relative else None, dtype)
        self.offsets = OffsetFrame(block_sizes, self.mask) if relative else None
        # The first backbone layer sees [block tokens, time]: split it so the time part and the constant
        # block features are folded into a per-level bias.
        w1 = stack(0, "weight")  # (G, 4h, A*h + h)
        w1_tokens, w1_time = w1[:, :, : arity * h], w1[:, :, arity * h:]
        self.w1 = w1_tokens.transpose(1, 2)  # (G, A*h, 4h)
        const_term = torch.bmm(const.reshape(g, self.rows, arity * h), self.w1)  # (G, rows, 4h)
        time = torch.stack([m.time_encoder(torch.tensor(levels)) for m in models])  # (G, L, h)
        time_term = torch.bmm(time, w1_time.transpose(1, 2)) + stack(0, "bias")[:, None]  # (G, L, 4h)
        self.bias1 = {t: (const_term + time_term[:, j][:, None]).to(dtype) for j, t in enumerate(levels)}
        self.rest = [(stack(i, "weight").transpose(1, 2).to(dtype), stack(i, "bias")[:, None].to(dtype))
                     for i in (1, 2, 3)]
        self.w1 = self.w1.to(dtype)
        self.arity, self.h, self.dtype = arity, h, dtype

    def __call__(self, x: torch.Tensor, t: int) -> torch.Tensor:
        """(G, rows, A, 3) noise estimates for candidate poses x (K, N, 3) at level t."""
        g = len(self.batches)
        cand = self.candidate
        poses = x[cand[..., None].expand_as(self.index), self.index]  # (G, rows, A, 3)
        if self.offsets is not None:
            poses = torch.cat([poses, self.offsets(poses)], dim=-1)
        tokens = self.encoder(poses.reshape(g, self.rows * self.arity, -1).to(self.dtype))
        hidden = torch.baddbmm(self.bias1[t], tokens.reshape(g, self.rows, self.arity * self.h), self.w1)
        for w, b in self.rest:
            hidden = torch.baddbmm(b, nn.functional.silu(hidden), w)
        return hidden.float().reshape(g, self.rows, self.arity, 3) * self.mask[..., None]

    def accumulate(self, eps: torch.Tensor, total: torch.Tensor, count: torch.Tensor) -> None:
        """Add each real instance's estimate to its blocks' totals (K, N, 3) and counts (N,)."""
        for i, b in enumerate(self.batches):
            r = len(b.index)
            _add_estimates(b, eps[i, : r * self.k].reshape(self.k, r, self.arity, 3), total, count)


class _Transformer:
    """One transformer denoiser over its instances x K candidates, with the constant tokens precomputed."""

    def __init__(self, batch: InstanceBatch, sizes: torch.Tensor, k: int, levels: list[int],
                 dtype: torch.dtype = torch.float32):
        model = batch.model
        # Trailing padding slots change nothing for the real tokens (they are masked out of attention):
        # cut them to the longest instance.
        longest = int(batch.mask.sum(dim=1).max())
        batch = InstanceBatch(model, batch.index[:, :longest], batch.mask[:, :longest], batch.tiers[:, :longest])
        self.batch, self.model, self.k = batch, model, k
        r, a = batch.index.shape
        const = model.shape_encoder(sizes[batch.index])
        if model.tier_embedding is not None:
            const = const + model.tier_embedding(batch.tiers)
        const = const + model.slot_embedding(torch.arange(a))[None]
        self.const = const.repeat(k, 1, 1).to(dtype)  # (K*R, A, h)
        self.padding = ~batch.mask.repeat(k, 1)
        time = model.time_encoder(torch.tensor(levels)).to(dtype)
        self.time = {t: time[j] for j, t in enumerate(levels)}
        # The per-step layers, in the arithmetic asked for (copies: the shared model stays float32).
        self.pose_encoder, self.backbone, self.head = (
            copy.deepcopy(m).to(dtype) for m in (model.pose_encoder, model.backbone, model.head))
        self.offset_encoder = None
        if model.offset_encoder is not None:
            self.offset_encoder = copy.deepcopy(model.offset_encoder).to(dtype)
            self.offsets = OffsetFrame(sizes[batch.index].repeat(k, 1, 1), ~self.padding)  # over (K*R, A, 3)
        self.dtype = dtype

    def __call__(self, x: torch.Tensor, t: int) -> torch.Tensor:
        r, a = self.batch.index.shape
        poses = x[:, self.batch.index].reshape(self.k * r, a, 3).to(self.dtype)
        tokens = self.const + self.pose_encoder(poses) + self.time[t]
        if self.offset_encoder is not None:
            tokens = tokens + self.offset_encoder(self.offsets(poses).to(self.dtype))
        out = self.head(self.backbone(tokens, src_key_padding_mask=self.padding))
        return out.float().reshape(self.k, r, a, 3)

    def accumulate(self, eps: torch.Tensor, total: torch.Tensor, count: torch.Tensor) -> None:
        _add_estimates(self.batch, eps, total, count)


class CompositeEps:
    """eps(x, t) for K candidate structures: per block, the mean estimate over its relation instances;
    blocks in no relation get the estimate of a standard normal prior (sigma_t x). ``dtype`` is the per-step
    layers' arithmetic (default: :func:`fast_dtype`)."""

    @torch.no_grad()
    def __init__(self, batches: list[InstanceBatch], sizes: torch.Tensor, k: int, levels: list[int],
                 dtype: torch.dtype | None = None):
        dtype = dtype or fast_dtype()
        self.parts: list[_MLPGroup | _Transformer] = []
        groups: dict[tuple[int, int, bool, int], list[InstanceBatch]] = {}
        for b in batches:
            if b.model.spec.backbone == "mlp":
                # Stack models of one shape whose instance counts are within a factor of two, so that
                # padding at most doubles the rows.
                bucket = (len(b.index) - 1).bit_length()
                spec = b.model.spec
                groups.setdefault((spec.arity, spec.hidden, spec.relative, bucket), []).append(b)
            else:
                self.parts.append(_Transformer(b, sizes, k, levels, dtype))
        self.parts += [_MLPGroup(group, sizes, k, levels, dtype) for group in groups.values()]
        self.n = len(sizes)

    @torch.no_grad()
    def __call__(self, x: torch.Tensor, t: int, sigma: float) -> torch.Tensor:
        total = torch.zeros_like(x)
        count = torch.zeros((self.n,), dtype=x.dtype)
        for part in self.parts:
            part.accumulate(part(x, t), total, count)
        lonely = count == 0
        out = total / count.clamp(min=1)[None, :, None]
        out[:, lonely] = sigma * x[:, lonely]
        return out
