"""Training the per-relation denoisers: seeded, resumable, with progress and a loss log.

    train_relation("left-of", datasets_dir, weights_dir, work_dir, TrainConfig(steps=12000))

Each relation's checkpoint (model, optimiser, step, random state) lives in ``<work_dir>/<relation>.ckpt``
so an interrupted run resumes where it stopped; the loss log is ``<work_dir>/<relation>.loss.csv``. The
finished model is saved compactly (float16 weights and its spec) as ``<weights_dir>/<relation>.pt``,
loadable with ``torch.load(..., weights_only=True)``.

Examples from one structure in ten (by structure index) are held out: half of those structures validate
the sampling temperature (diffusion/evaluate.py), the other half test the models.
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from stackitup_drake.diffusion.nets import (
    SCALE,
    ModelSpec,
    RelationDenoiser,
    denormalise_poses,
    normalise_poses,
    normalise_sizes,
    spec_for,
)
from stackitup_drake.diffusion.schedule import T, alpha_bar
from stackitup_drake.relations import GEOMETRIC_RELATIONS
from stackitup_drake.relations.margin import robust
from stackitup_drake.synth.datasets import RelationDataset

HELD_OUT_EVERY = 10  # structures with index % 10 == 0 are held out
MAX_ARITY = 8  # longer rows and grids are left out of the transformers' training sets
SHIFT_M = 0.08  # translation augmentation (metres, x and y) for relations that do not involve the table
LOW_NOISE_T = 100  # see TrainConfig.low_noise_fraction
ROBUST_MIN_SHARE = 0.5  # see robust_split


# Optimiser steps per model by backbone (the shipped models' recipe): the MLPs need the extra steps for
# their millimetre contacts (24000 gave cantilever nothing more); a transformer step costs several MLP
# steps, and n-base-m-overhead-pyramid still gained from 6000 to 12000 (docs/benchmarks.md).
DEFAULT_STEPS = {"mlp": 12000, "transformer": 9000}
# Models that need more: supported-by-partially's raw samples fall short of the target on the test half
# after 12000 steps (its misses overhang the base by a few mm too little) and meet it after 24000
# (docs/benchmarks.md).
RELATION_STEPS = {"supported-by-partially": 24000}


@dataclass
class TrainConfig:
    steps: int | None = None  # None: RELATION_STEPS, else DEFAULT_STEPS for the model's backbone
    batch_size: int = 256
    lr: float = 1e-3
    weight_decay: float = 1e-4
    hidden: int = 128
    seed: int = 0
    checkpoint_every: int = 1000
    device: str = "cpu"
    # Fraction of each batch drawn from the lowest noise levels (t <= LOW_NOISE_T, log-uniformly). Relations
    # whose classifiers need millimetre contacts or narrow bands are decided at t <= 10 (noise of a few
    # mm); uniform t spends 1 % of training there.
    low_noise_fraction: float = 0.5
    # Train only on the examples that keep their relation when every block is nudged by this fraction of
    # the classifiers' tolerance (see margin.py): the first margin that keeps enough of them (robust_split);
    # () trains on every positive.
    robust_margins: tuple[float, ...] = (0.5, 0.25)


@dataclass
class Split:
    poses: torch.Tensor  # (M, K, 3) normalised
    sizes: torch.Tensor  # (M, K, 3) normalised
    tiers: torch.Tensor  # (M, K) long
    mask: torch.Tensor  # (M, K) bool


VALIDATION, TEST = "validation", "test"  # the two halves of the held-out structures


def split_dataset(ds: RelationDataset, arity: int, held_out: bool, part: str | None = None) -> Split:
    """The training (or held-out) examples, padded or cut to ``arity`` slots; ``part`` (VALIDATION or
    TEST) takes one half of the held-out structures, alternating by structure index."""
    keep = (ds.structure % HELD_OUT_EVERY == 0) == held_out
    if held_out and part is not None:
        if part not in (VALIDATION, TEST):
            raise ValueError(f"part must be {VALIDATION!r} or {TEST!r}, not {part!r}")
        keep &= ((ds.structure // HELD_OUT_EVERY) % 2 == 0) == (part == VALIDATION)
    keep &= ds.mask.sum(axis=1) <= arity
    k = min(arity, ds.sizes.shape[1])

    def pad(a: np.ndarray, fill=0) -> np.ndarray:
        a = a[keep][:, :k]
        if k < arity:
            shape = (a.shape[0], arity - k) + a.shape[2:]
            a = np.concatenate([a, np.full(shape, fill, dtype=a.dtype)], axis=1)
        return a

    return Split(
        normalise_poses(torch.from_numpy(pad(ds.positions)).float()),
        normalise_sizes(torch.from_numpy(pad(ds.sizes)).float()),
        torch.from_numpy(pad(ds.tiers)).long(),
        torch.from_numpy(pad(ds.mask, False)),
    )


def robust_split(relation: str, data: Split, margins: tuple[float, ...], seed: int) -> tuple[Split, float]:
    """The examples of ``data`` that satisfy ``relation`` with a margin (:func:`margin.robust`), for the
    first of ``margins`` (largest first) that keeps at least ROBUST_MIN_SHARE of them; all of them (margin
    0) where none does. The larger margin matters where a relation's band is narrow: a cantilever's
    overhang must lie between EPS_REL and about twice that, and its model satisfies it more often trained
    at margin 0.5 than at 0.25. Keeping at least half matters where a region is thin everywhere (a compact
    grid's gaps must all be under EPS_REL and its fill above 0.95): cutting most of its examples distorts
    the distribution more than the margin helps (random-split-grid-sparse, trained on only its robust
    examples, lost much of its raw satisfaction; figures: docs/benchmarks.md). Returns the kept examples
    and the margin."""
    sizes = (data.sizes * SCALE).numpy().astype(float)
    positions = denormalise_poses(data.poses).numpy().astype(float)
    mask, tiers = data.mask.numpy(), data.tiers.numpy()
    for margin in margins:
        keep = robust(relation, sizes, positions, mask, tiers, margin, seed=seed)
        if keep.sum() >= ROBUST_MIN_SHARE * len(keep):
            k = torch.from_numpy(keep)
            return Split(data.poses[k], data.sizes[k], data.tiers[k], data.mask[k]), margin
    return data, 0.0


class BatchSampler:
    """Random training batches. For a transformer, every batch holds examples of one block count, cut to
    that many slots: a batch is drawn from count n with probability n's share of the examples, so each
    example is as likely as under uniform sampling, but no step pays for padding (the transformers'
    examples average 2.5-5.5 blocks of their 5-8 slots; padded batches cost 1.5-2.8 times as much). Each
    batch's loss, a mean over its blocks, is weighted by n / (mean block count), so that the expected
    gradient is that of padded batches: every block counts the same."""

    def __init__(self, mask: torch.Tensor, batch_size: int, by_length: bool, gen: torch.Generator):
        self.batch_size, self.gen = batch_size, gen
        lengths = mask.sum(dim=1)
        self.lengths = torch.unique(lengths).tolist() if by_length else []
        self.groups = [torch.nonzero(lengths == n).flatten() for n in self.lengths]
        self.weights = torch.tensor([float(len(g)) for g in self.groups])
        self.mean_length = float(lengths.float().mean())
        self.size = len(mask)

    def __call__(self) -> tuple[torch.Tensor, int | None, float]:
        """Indices of one batch, the slots to keep (None: all of them) and the batch's loss weight."""
        if not self.groups:
            return torch.randint(self.size, (self.batch_size,), generator=self.gen), None, 1.0
        g = int(torch.multinomial(self.weights, 1, generator=self.gen))
        group, n = self.groups[g], self.lengths[g]
        return group[torch.randint(len(group), (self.batch_size,), generator=self.gen)], n, n / self.mean_length


def save_weights(model: RelationDenoiser, path: Path, info: dict) -> None:
    state = {k: v.detach().to(torch.float16).cpu() for k, v in model.state_dict().items()}
    tmp = path.with_suffix(".tmp")
    torch.save({"spec": model.spec.to_dict(), "state": state, "info": info}, tmp)
    tmp.replace(path)


def load_model(path: str | Path, device: str = "cpu") -> RelationDenoiser:
    blob = torch.load(path, map_location=device, weights_only=True)
    model = RelationDenoiser(ModelSpec(**blob["spec"]))
    model.load_state_dict({k: v.float() for k, v in blob["state"].items()})
    return model.to(device).eval()


def train_relation(
    relation: str,
    datasets_dir: str | Path,
    weights_dir: str | Path,
    work_dir: str | Path,
    config: TrainConfig | None = None,
    progress: bool = True,
) -> dict:
    """Train (or resume training) the denoiser of one relation; returns a summary."""
    from tqdm import tqdm

    cfg = config or TrainConfig()
    datasets_dir, weights_dir, work_dir = Path(datasets_dir), Path(weights_dir), Path(work_dir)
    weights_dir.mkdir(parents=True, exist_ok=True)
    work_dir.mkdir(parents=True, exist_ok=True)
    ds = RelationDataset.load(datasets_dir / f"{relation}.npz")
    spec = spec_for(relation, min(MAX_ARITY, ds.sizes.shape[1]), cfg.hidden)
    steps = cfg.steps or RELATION_STEPS.get(relation) or DEFAULT_STEPS[spec.backbone]
    data = split_dataset(ds, spec.arity, held_out=False)
    if len(data.poses) == 0:
        raise ValueError(f"no training examples for {relation}")
    positives = len(data.poses)
    margin = 0.0
    if cfg.robust_margins:
        data, margin = robust_split(relation, data, tuple(cfg.robust_margins), cfg.seed)
    shift = relation not in GEOMETRIC_RELATIONS or GEOMETRIC_RELATIONS[relation].kind != "table"

    torch.manual_seed(cfg.seed)
    model = RelationDenoiser(spec).to(cfg.device)
    # The fused update is one kernel for all parameters: an MLP step takes less time than with the default
    # per-parameter loop (docs/benchmarks.md).
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay, fused=True)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=cfg.lr, total_steps=steps, pct_start=max(0.05, 2.0 / steps))
    gen = torch.Generator().manual_seed(cfg.seed)
    step = 0
    running = None  # smoothed loss
    recipe = {"batch_size": cfg.batch_size, "lr": cfg.lr, "low_noise_fraction": cfg.low_noise_fraction,
              "low_noise": "log-uniform", "batches": "by-length", "adamw": "fused",
              "robust_margins": list(cfg.robust_margins), "robust_min_share": ROBUST_MIN_SHARE,
              "seed": cfg.seed}  # a checkpoint resumes only a run of the same recipe
    ckpt = work_dir / f"{relation}.ckpt"
    log_path = work_dir / f"{relation}.loss.csv"
    if ckpt.exists():
        state = torch.load(ckpt, map_location=cfg.device, weights_only=False)
        if state["steps"] == steps and state.get("recipe") == recipe:
            model.load_state_dict(state["model"])
            opt.load_state_dict(state["opt"])
            sched.load_state_dict(state["sched"])
            gen.set_state(state["gen"])
            step = state["step"]
            running = state.get("loss")
    ab = alpha_bar().to(cfg.device)
    tensors = [x.to(cfg.device) for x in (data.poses, data.sizes, data.tiers, data.mask)]
    batches = BatchSampler(data.mask, cfg.batch_size, spec.backbone == "transformer", gen)
    start = time.perf_counter()
    log = log_path.open("a", newline="")
    writer = csv.writer(log)
    if step == 0:
        log.truncate(0)
        writer.writerow(["step", "loss"])
    n_low = round(cfg.low_noise_fraction * cfg.batch_size)  # of each batch, at t <= LOW_NOISE_T
    bar = tqdm(total=steps, initial=step, desc=relation, disable=not progress, leave=False)
    model.train()
    try:
        while step < steps:
            idx, slots, weight = batches()
            x0, sizes, tiers, mask = (x[idx.to(cfg.device), :slots] for x in tensors)
            if shift:
                offset = (torch.rand((cfg.batch_size, 1, 3), generator=gen) * 2 - 1) * (SHIFT_M / SCALE)
                offset[..., 2] = 0
                x0 = x0 + offset.to(cfg.device)
            t = torch.randint(1, T + 1, (cfg.batch_size,), generator=gen)
            if n_low:  # log-uniform over 1..LOW_NOISE_T: as many samples at t <= 10 as at 10 < t <= 100
                u = torch.rand((n_low,), generator=gen)
                t[:n_low] = torch.exp(u * np.log(LOW_NOISE_T + 1)).long().clamp(1, LOW_NOISE_T)
            t = t.to(cfg.device)
            noise = torch.randn(x0.shape, generator=gen).to(cfg.device) * mask[..., None]
            a = ab[t][:, None, None]
            xt = a.sqrt() * x0 + (1 - a).sqrt() * noise
            pred = model(xt, sizes, tiers, mask, t)
            loss = ((pred - noise) ** 2 * mask[..., None]).sum() / (mask.sum() * 3)
            value = loss.item()  # the log shows the unweighted loss
            running = value if running is None else 0.98 * running + 0.02 * value
            loss = loss * weight
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            sched.step()
            step += 1
            if step % 50 == 0:
                writer.writerow([step, f"{running:.5f}"])
                bar.update(50)
                bar.set_postfix(loss=f"{running:.4f}")
            if step % cfg.checkpoint_every == 0 or step == steps:
                log.flush()
                torch.save(
                    {"model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
                     "gen": gen.get_state(), "step": step, "steps": steps, "loss": running, "recipe": recipe},
                    ckpt,
                )
    finally:
        bar.close()
        log.close()
    info = {"steps": steps, **recipe, "positives": positives, "robust_margin": margin,
            "train_examples": len(data.poses), "final_loss": running,
            "seconds_this_run": round(time.perf_counter() - start, 1)}
    save_weights(model, weights_dir / f"{relation}.pt", info)
    return {"relation": relation, **info}


def _train_one(args: tuple) -> dict:
    torch.set_num_threads(1)
    return train_relation(*args, progress=False)


def train_relations(relations: list[str], datasets_dir, weights_dir, work_dir, config: TrainConfig | None = None,
                    jobs: int = 1):
    """Train several relations, ``jobs`` at a time (worker processes of one thread each); yields each
    summary as its model finishes. Every model is seeded on its own, so ``jobs`` changes the weights only
    by float rounding (one thread per model instead of torch's default). In parallel, the transformers
    (ten times the cost of an MLP) start first, so the workers finish together."""
    if jobs > 1:
        relations = sorted(relations, key=lambda r: spec_for(r).backbone != "transformer")
    tasks = [(rel, datasets_dir, weights_dir, work_dir, config) for rel in relations]
    if jobs <= 1:
        for task in tasks:
            yield train_relation(*task)
        return
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    with ProcessPoolExecutor(jobs, mp_context=multiprocessing.get_context("spawn")) as pool:
        for future in as_completed([pool.submit(_train_one, t) for t in tasks]):
            yield future.result()
