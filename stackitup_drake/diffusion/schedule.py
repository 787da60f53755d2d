"""The cosine noise schedule (Nichol and Dhariwal 2021) shared by training and sampling."""

from __future__ import annotations

import math

import torch

T = 1000  # diffusion steps


def alpha_bar(steps: int = T, s: float = 0.008) -> torch.Tensor:
    """alpha_bar_t for t = 0..steps (alpha_bar_0 = 1), clipped so every beta_t <= 0.999."""
    t = torch.linspace(0, steps, steps + 1, dtype=torch.float64)
    f = torch.cos(((t / steps) + s) / (1 + s) * math.pi / 2) ** 2
    ab = f / f[0]
    betas = (1 - ab[1:] / ab[:-1]).clamp(max=0.999)
    return torch.cat([torch.ones(1, dtype=torch.float64), torch.cumprod(1 - betas, 0)]).float()
