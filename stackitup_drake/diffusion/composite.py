"""The composite noise estimate of a relation graph, evaluated fast for many small models at once.

A graph's score is the sum of one model's estimate per relation instance. Called naively, that is a
dozen or more small forward passes per Langevin step, each dominated by per-call overhead rather than
arithmetic. :class:`CompositeEps` computes the same numbers with far fewer calls:

- everything that does not change during sampling is computed once: the shape (and tier) encodings of
  each instance's blocks, and each model's time encoding at every noise level the sampler visits;
- denoisers of the same shape (and similar instance counts) run together, their weights stacked, as
  batched matrix products (``torch.baddbmm``) over zero-padded instance rows: MLPs of one arity, and the
  transformers, whose attention runs over each instance's own blocks.

Where the CPU multiplies bfloat16 matrices natively (AMX or AVX512-BF16), the per-step layers run in
bfloat16 with float32 accumulation: faster products for the stacked MLPs (and, less so, for the small
transformers), and estimates close to float32's, far below the models' own error (figures:
docs/benchmarks.md). Elsewhere everything stays float32.
"""

from __future__ import annotations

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


class _StackedGroup:
    """Denoisers of one shape, stacked: G models, each over its own R_g instances x K candidates, in
    zero-padded rows (row = candidate * R_g + instance) of ``arity`` block slots. Holds what the MLP and
    transformer groups share: the rows' blocks, their constant shape (+ tier) encodings and offset frames."""

    def __init__(self, batches: list[InstanceBatch], sizes: torch.Tensor, k: int, arity: int,
                 dtype: torch.dtype):
        self.batches, self.k, self.arity, self.dtype = batches, k, arity, dtype
        models = [b.model for b in batches]
        h = models[0].spec.hidden
        g = len(models)
        self.rows = max(len(b.index) for b in batches) * k  # padded rows per model
        self.const = torch.zeros((g, self.rows, arity, h))
        block_sizes = torch.zeros((g, self.rows, arity, 3))
        self.index = torch.zeros((g, self.rows, arity), dtype=torch.long)
        self.mask = torch.zeros((g, self.rows, arity), dtype=torch.bool)
        for i, b in enumerate(batches):
            index, mask, tiers = b.index[:, :arity], b.mask[:, :arity], b.tiers[:, :arity]
            feats = b.model.shape_encoder(sizes[index])
            if b.model.tier_embedding is not None:
                feats = feats + b.model.tier_embedding(tiers)
            used = len(index) * k
            self.const[i, :used] = feats.repeat(k, 1, 1)
            block_sizes[i, :used] = sizes[index].repeat(k, 1, 1)
            self.index[i, :used] = index.repeat(k, 1)
            self.mask[i, :used] = mask.repeat(k, 1)
        counts = torch.tensor([len(b.index) for b in batches])[:, None]
        self.candidate = (torch.arange(self.rows) // counts).clamp(max=k - 1)  # padded rows: masked out later
        # Where each real block slot's estimate goes in the candidates' totals, flattened (K * N).
        self.target = (self.candidate[..., None] * len(sizes) + self.index)[self.mask]
        relative = models[0].spec.relative  # one group, one kind (the group key says so)
        self.encoder = _StackedEncoder([m.pose_encoder for m in models],
                                       [m.offset_encoder for m in models] if relative else None, dtype)
        self.offsets = OffsetFrame(block_sizes, self.mask) if relative else None

    def _stack(self, get) -> torch.Tensor:
        return torch.stack([get(b.model) for b in self.batches])

    def _tokens(self, x: torch.Tensor) -> torch.Tensor:
        """The pose (+ offset) encodings (G, rows * A, h) of candidate poses x (K, N, 3)."""
        poses = x[self.candidate[..., None].expand_as(self.index), self.index]  # (G, rows, A, 3)
        if self.offsets is not None:
            poses = torch.cat([poses, self.offsets(poses)], dim=-1)
        return self.encoder(poses.reshape(len(self.batches), self.rows * self.arity, -1).to(self.dtype))

    def accumulate(self, eps: torch.Tensor, total: torch.Tensor) -> None:
        """Add the real block slots' estimates eps (G, rows, A, 3) to their candidates' totals (K, N, 3)."""
        total.view(-1, 3).index_add_(0, self.target, eps[self.mask])


class _MLPGroup(_StackedGroup):
    """MLP denoisers of one arity and size, stacked."""

    def __init__(self, batches: list[InstanceBatch], sizes: torch.Tensor, k: int, levels: list[int],
                 dtype: torch.dtype = torch.float32):
        arity, h = batches[0].model.spec.arity, batches[0].model.spec.hidden
        super().__init__(batches, sizes, k, arity, dtype)
        g = len(batches)

        def stack(layer: int, which: str) -> torch.Tensor:
            return self._stack(lambda m: getattr(_linears(m.backbone)[layer], which))

        # The first backbone layer sees [block tokens, time]: split it so the time part and the constant
        # block features are folded into a per-level bias.
        w1 = stack(0, "weight")  # (G, 4h, A*h + h)
        w1_tokens, w1_time = w1[:, :, : arity * h], w1[:, :, arity * h:]
        self.w1 = w1_tokens.transpose(1, 2)  # (G, A*h, 4h)
        const_term = torch.bmm(self.const.reshape(g, self.rows, arity * h), self.w1)  # (G, rows, 4h)
        time = self._stack(lambda m: m.time_encoder(torch.tensor(levels)))  # (G, L, h)
        time_term = torch.bmm(time, w1_time.transpose(1, 2)) + stack(0, "bias")[:, None]  # (G, L, 4h)
        self.bias1 = {t: (const_term + time_term[:, j][:, None]).to(dtype) for j, t in enumerate(levels)}
        self.rest = [(stack(i, "weight").transpose(1, 2).to(dtype), stack(i, "bias")[:, None].to(dtype))
                     for i in (1, 2, 3)]
        self.w1 = self.w1.to(dtype)
        self.h = h

    def __call__(self, x: torch.Tensor, t: int) -> torch.Tensor:
        """(G, rows, A, 3) noise estimates for candidate poses x (K, N, 3) at level t."""
        g = len(self.batches)
        tokens = self._tokens(x)
        hidden = torch.baddbmm(self.bias1[t], tokens.reshape(g, self.rows, self.arity * self.h), self.w1)
        for w, b in self.rest:
            hidden = torch.baddbmm(b, nn.functional.silu(hidden), w)
        return hidden.float().reshape(g, self.rows, self.arity, 3) * self.mask[..., None]


class _TransformerGroup(_StackedGroup):
    """Transformer denoisers of one size (pre-norm encoder layers, ReLU feed-forward), stacked: every
    linear layer runs as one batched product over the G models, attention over each instance's own
    blocks. Trailing padding slots are cut to the longest instance: masked out of attention, they change
    nothing for the real blocks."""

    def __init__(self, batches: list[InstanceBatch], sizes: torch.Tensor, k: int, levels: list[int],
                 dtype: torch.dtype = torch.float32):
        longest = max(int(b.mask.sum(dim=1).max()) for b in batches)
        super().__init__(batches, sizes, k, longest, dtype)
        self.const = (self.const + self._stack(lambda m: m.slot_embedding.weight[:longest])[:, None]).to(dtype)
        times = self._stack(lambda m: m.time_encoder(torch.tensor(levels)))  # (G, L, h)
        self.time = {t: times[:, j][:, None, None].to(dtype) for j, t in enumerate(levels)}
        # Attend to the real blocks of each row; a padded row attends to all (its output is discarded, and
        # a row with nothing to attend to would give NaN).
        attend = self.mask | ~self.mask.any(dim=-1, keepdim=True)
        self.attend = attend.reshape(-1, 1, 1, longest)
        self.heads = batches[0].model.spec.heads

        models = [b.model for b in batches]

        def affine(weights: list[torch.Tensor], biases: list[torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
            """A linear layer per model as (G, in, out) weights and (G, 1, out) biases."""
            return torch.stack([w.T for w in weights]).to(dtype), torch.stack(biases)[:, None].to(dtype)

        def linear(layers: list[nn.Linear]) -> tuple[torch.Tensor, torch.Tensor]:
            return affine([m.weight for m in layers], [m.bias for m in layers])

        def norm(norms: list[nn.LayerNorm]) -> tuple[torch.Tensor, torch.Tensor, float]:
            w, b = (torch.stack([getattr(m, which) for m in norms])[:, None, None].to(dtype)
                    for which in ("weight", "bias"))
            return w, b, norms[0].eps  # (G, 1, 1, h)

        self.layers = []
        for i in range(models[0].spec.layers):
            layers = [m.backbone.layers[i] for m in models]
            assert all(layer.norm_first and layer.activation_relu_or_gelu == 1 for layer in layers)  # pre-norm, ReLU
            attn = [layer.self_attn for layer in layers]
            self.layers.append((
                norm([layer.norm1 for layer in layers]),
                affine([a.in_proj_weight for a in attn], [a.in_proj_bias for a in attn]),
                linear([a.out_proj for a in attn]),
                norm([layer.norm2 for layer in layers]),
                linear([layer.linear1 for layer in layers]),
                linear([layer.linear2 for layer in layers]),
            ))
        head_layers = [_linears(m.head) for m in models]
        self.head = (norm([m.head[0] for m in models]), linear([h[0] for h in head_layers]),
                     linear([h[1] for h in head_layers]))

    @staticmethod
    def _norm(x: torch.Tensor, params) -> torch.Tensor:
        w, b, eps = params
        return nn.functional.layer_norm(x, x.shape[-1:], eps=eps) * w + b

    def __call__(self, x: torch.Tensor, t: int) -> torch.Tensor:
        """(G, rows, A, 3) noise estimates for candidate poses x (K, N, 3) at level t."""
        g, rows, a = len(self.batches), self.rows, self.arity
        h = self.const.shape[-1]
        d = h // self.heads
        tokens = self.const + self._tokens(x).reshape(g, rows, a, h) + self.time[t]
        for norm1, (w_in, b_in), (w_out, b_out), norm2, (w1, b1), (w2, b2) in self.layers:
            qkv = torch.baddbmm(b_in, self._norm(tokens, norm1).reshape(g, rows * a, h), w_in)
            q, k, v = qkv.reshape(g * rows, a, 3, self.heads, d).permute(2, 0, 3, 1, 4)
            att = nn.functional.scaled_dot_product_attention(q, k, v, attn_mask=self.attend)
            att = att.transpose(1, 2).reshape(g, rows * a, h)
            tokens = tokens + torch.baddbmm(b_out, att, w_out).reshape(g, rows, a, h)
            y = self._norm(tokens, norm2).reshape(g, rows * a, h)
            tokens = tokens + torch.baddbmm(b2, torch.relu(torch.baddbmm(b1, y, w1)), w2).reshape(g, rows, a, h)
        norm, (w1, b1), (w2, b2) = self.head
        y = self._norm(tokens, norm).reshape(g, rows * a, h)
        out = torch.baddbmm(b2, nn.functional.silu(torch.baddbmm(b1, y, w1)), w2)
        return out.float().reshape(g, rows, a, 3) * self.mask[..., None]


class CompositeEps:
    """eps(x, t) for K candidate structures: per block, the mean estimate over its relation instances;
    blocks in no relation get the estimate of a standard normal prior (sigma_t x). ``dtype`` is the per-step
    layers' arithmetic (default: :func:`fast_dtype`)."""

    @torch.no_grad()
    def __init__(self, batches: list[InstanceBatch], sizes: torch.Tensor, k: int, levels: list[int],
                 dtype: torch.dtype | None = None):
        dtype = dtype or fast_dtype()
        groups: dict[tuple, list[InstanceBatch]] = {}
        for b in batches:
            # Stack models of one shape whose instance counts are within a factor of two, so that padding
            # at most doubles the rows.
            bucket = (len(b.index) - 1).bit_length()
            spec = b.model.spec
            key = (spec.backbone, spec.arity, spec.hidden, spec.layers, spec.heads, spec.relative, bucket)
            groups.setdefault(key, []).append(b)
        self.parts = [(_MLPGroup if key[0] == "mlp" else _TransformerGroup)(group, sizes, k, levels, dtype)
                      for key, group in groups.items()]
        count = torch.zeros(len(sizes))  # relation instances per block
        for b in batches:
            count.index_add_(0, b.index[b.mask], torch.ones(int(b.mask.sum())))
        self.lonely = count == 0
        self.weight = 1.0 / count.clamp(min=1)[None, :, None]

    @torch.no_grad()
    def __call__(self, x: torch.Tensor, t: int, sigma: float) -> torch.Tensor:
        total = torch.zeros_like(x)
        for part in self.parts:
            part.accumulate(part(x, t), total)
        out = total * self.weight
        out[:, self.lonely] = sigma * x[:, self.lonely]
        return out
