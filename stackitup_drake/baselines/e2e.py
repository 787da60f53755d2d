"""The end-to-end diffusion baseline of the paper (appendix D, after StackGen): one transformer diffusion model
predicts the 3D centroids of all the drawn blocks directly from the sketch image, with no relation graph, no
compositional models and no hidden supports.

What it is given and what it predicts
-------------------------------------
* Given: the sketch image and the drawn blocks' sizes, in the reading order of
  :func:`stackitup_drake.sketch.reader.read_sketch` (bottom-to-top in rows, then left-to-right). The paper's
  baseline picks the block set with a small CNN; here the reader's typed boxes stand in for that CNN (the
  set of drawn blocks is what both StackItUp and this baseline start from), and the reader's boxes are used
  only for that and for framing the drawing. Their metric positions are *not* given to the model: it has to
  find where each block goes from the pixels.
* Predicted: every drawn block's centroid (x, y, z) in metres, by DDIM sampling of an epsilon model under
  the project's cosine schedule (:mod:`stackitup_drake.diffusion.schedule`, T = 1000) in the workspace
  normalisation of :mod:`stackitup_drake.diffusion.nets`.
* Post-processing: each block is dropped straight down onto whatever lies under its footprint (or the table),
  lowest first, so nothing floats or interpenetrates; x and y are left as predicted. Nothing else is fixed.

The model
---------
A small CNN (4 conv layers, batch norm, ReLU) turns the 64 x 64 ink image into 8 x 8 = 64 patch tokens and,
pooled, one sketch embedding. Each block is one token: size encoding + order (position) embedding + noisy
pose encoding + diffusion-time encoding + the broadcast sketch embedding (the paper's design). A pre-norm
transformer decoder (self-attention over the block tokens, padded and masked; cross-attention to the patch
tokens) outputs epsilon for each block.

Training data (``scripts/train_e2e_baseline.py``)
-------------------------------------------------
The project's synthetic stable structures (the same generator as StackItUp's training data). For each, the
blocks visible in the front view (x-z) are kept (:func:`visible_blocks`: at least half of a block's front
face is not hidden by blocks in front of it, and its face does not overlap a nearer kept one) and drawn with
:func:`stackitup_drake.synth.sketches.render_sketch` in a random style, paper and seed. The target is those
visible blocks' 3D centroids, centred in x and y; the occluded blocks (the hidden supports) are left out of
both the sketch and the target, as they are at test time.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.diffusion.nets import SinusoidalTime, denormalise_poses, normalise_poses, normalise_sizes
from stackitup_drake.diffusion.schedule import T, alpha_bar
from stackitup_drake.contacts import footprint_overlaps
from stackitup_drake.errors import StackitupError
from stackitup_drake.sketch.model import Sketch

IMG = 64  # model input: IMG x IMG ink image
MAX_BLOCKS = 32  # order embeddings (the most blocks a sketch may have)
TRAIN_MAX_BLOCKS = 20  # structures with more visible blocks are left out of training (cost)
FRAME_MARGIN = 0.15  # the crop is the drawing's box grown by this fraction of its larger side on every side
WEIGHTS_RESOURCE = ("data", "weights_e2e", "e2e_baseline.pt")
SAMPLE_STEPS = 100  # DDIM steps at inference


# ------------------------------------------------------------------------------------------------ model


@dataclass(frozen=True)
class E2ESpec:
    hidden: int = 96
    layers: int = 3
    heads: int = 4
    img: int = IMG
    max_blocks: int = MAX_BLOCKS

    def to_dict(self) -> dict:
        return asdict(self)


def _mlp(d_in: int, h: int) -> nn.Sequential:
    return nn.Sequential(nn.Linear(d_in, h), nn.SiLU(), nn.Linear(h, h))


def _conv(c_in: int, c_out: int, stride: int) -> list[nn.Module]:
    return [nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)]


class E2EDenoiser(nn.Module):
    """epsilon(noisy poses (B, K, 3), sizes (B, K, 3), mask (B, K), t (B,), image (B, 1, IMG, IMG)) -> (B, K, 3)."""

    def __init__(self, spec: E2ESpec = E2ESpec()):
        super().__init__()
        self.spec = spec
        h = spec.hidden
        self.cnn = nn.Sequential(*_conv(1, 32, 2), *_conv(32, 64, 2), *_conv(64, h, 2), *_conv(h, h, 1))
        n_patch = (spec.img // 8) ** 2
        self.patch_pos = nn.Parameter(torch.randn(1, n_patch, h) * 0.02)
        self.sketch_fc = nn.Linear(h, h)
        self.size_encoder = _mlp(3, h)
        self.pose_encoder = _mlp(3, h)
        self.order_embedding = nn.Embedding(spec.max_blocks, h)
        self.time_encoder = SinusoidalTime(h)
        layer = nn.TransformerDecoderLayer(h, spec.heads, 4 * h, dropout=0.0, batch_first=True, norm_first=True)
        self.transformer = nn.TransformerDecoder(layer, spec.layers)
        self.head = nn.Sequential(nn.LayerNorm(h), nn.Linear(h, 3))

    def encode_image(self, image: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f = self.cnn(image)  # (B, h, IMG/8, IMG/8)
        patches = f.flatten(2).transpose(1, 2) + self.patch_pos
        return patches, self.sketch_fc(f.mean(dim=(2, 3)))

    def forward(self, x_t, sizes, mask, t, image=None, encoded=None):
        patches, sketch = encoded if encoded is not None else self.encode_image(image)
        k = x_t.shape[1]
        order = torch.arange(k, device=x_t.device)
        tok = (
            self.size_encoder(normalise_sizes(sizes))
            + self.pose_encoder(x_t)
            + self.order_embedding(order)[None]
            + self.time_encoder(t)[:, None]
            + sketch[:, None]
        )
        out = self.transformer(tok, patches, tgt_key_padding_mask=~mask)
        return self.head(out) * mask[..., None]


# ------------------------------------------------------------------------------------- data preparation


def visible_blocks(structure: Structure, res: float = 0.001, min_visible: float = 0.5) -> list[int]:
    """Indices of the blocks a front-view (x-z) sketch of ``structure`` shows, nearest first resolved.

    The viewer looks along +y. A block is drawn when at least ``min_visible`` of its front face is not hidden
    by nearer blocks (rasterised at ``res`` metres) and its face does not overlap that of a nearer drawn
    block (a sketch's boxes do not overlap)."""
    if not structure.blocks:
        return []
    lo, hi = structure.lo_hi()
    x0, z1 = lo[:, 0].min(), hi[:, 2].max()
    nx = math.ceil((hi[:, 0].max() - x0) / res) + 1
    nz = math.ceil(z1 / res) + 1
    covered = np.zeros((nz, nx), bool)
    kept: list[int] = []
    tol = 1e-3
    for i in np.argsort(lo[:, 1], kind="stable"):
        a, b = round((lo[i, 0] - x0) / res), round((hi[i, 0] - x0) / res)
        c, d = round(lo[i, 2] / res), round(hi[i, 2] / res)
        face = covered[c:d, a:b]
        free = 1.0 - face.mean() if face.size else 0.0
        covered[c:d, a:b] = True
        if free < min_visible:
            continue
        clash = any(
            min(hi[i, 0], hi[j, 0]) - max(lo[i, 0], lo[j, 0]) > tol and min(hi[i, 2], hi[j, 2]) - max(lo[i, 2], lo[j, 2]) > tol
            for j in kept
        )
        if not clash:
            kept.append(int(i))
    return kept


def sketch_order(boxes_xz: np.ndarray) -> np.ndarray:
    """The reader's box order for [x0, z0, x1, z1] boxes (z up): bottom-to-top in rows, then left-to-right."""
    boxes_xz = np.asarray(boxes_xz, float).reshape(-1, 4)
    if len(boxes_xz) == 0:
        return np.zeros(0, int)
    tol = 0.25 * float(np.median(boxes_xz[:, 3] - boxes_xz[:, 1]))
    rows: list[list[int]] = []
    for i in np.argsort(boxes_xz[:, 1], kind="stable"):
        if rows and boxes_xz[i, 1] - boxes_xz[rows[-1][0], 1] <= tol:
            rows[-1].append(int(i))
        else:
            rows.append([int(i)])
    return np.array([i for row in rows for i in sorted(row, key=lambda j: boxes_xz[j, 0])], int)


def ink_image(bgr: np.ndarray, frame_px: np.ndarray, img: int = IMG, margin: float = FRAME_MARGIN,
              jitter: np.ndarray | None = None) -> np.ndarray:
    """(img, img) float32 ink in [0, 1] (paper 0) of the square crop around ``frame_px`` = [x0, y0, x1, y1].

    ``jitter`` (3,) = (dx, dy, log-scale) as fractions of the crop side, for training augmentation."""
    from stackitup_drake.sketch.raster import normalise_light

    light = normalise_light(bgr)
    ink = np.clip(1.0 - light.mean(axis=2), 0.0, 1.0).astype(np.float32)
    ink[ink < 0.08] = 0.0
    x0, y0, x1, y1 = [float(v) for v in frame_px]
    side = max(x1 - x0, y1 - y0) * (1 + 2 * margin)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    if jitter is not None:
        cx, cy, side = cx + jitter[0] * side, cy + jitter[1] * side, side * math.exp(jitter[2])
    s = img / side
    m = np.array([[s, 0, img / 2 - s * cx], [0, s, img / 2 - s * cy]], np.float32)
    if s < 1:  # area-average before the affine warp so thin strokes survive the downscale
        f = max(s, 1.0 / 16)
        ink = cv2.resize(ink, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
        m = m @ np.diag([1 / f, 1 / f, 1.0]).astype(np.float32)
    out = cv2.warpAffine(ink, m, (img, img), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    peak = float(out.max())
    return (out / peak if peak > 1e-6 else out).astype(np.float32)


def training_example(structure: Structure, library: BlockLibrary, rng: np.random.Generator,
                     img: int = IMG, max_blocks: int = TRAIN_MAX_BLOCKS) -> dict[str, np.ndarray] | None:
    """One (image, sizes, target centroids) example: the visible blocks of ``structure`` drawn as a sketch."""
    from stackitup_drake.relations import front_view_boxes
    from stackitup_drake.synth.sketches import PAPERS, STYLES, render_sketch

    keep = visible_blocks(structure)
    if not keep or len(keep) > max_blocks:
        return None
    blocks = [structure.blocks[i] for i in keep]
    lo, hi = Structure(blocks).lo_hi()
    fv = front_view_boxes(lo, hi)
    order = sketch_order(fv)
    blocks, lo, hi, fv = [blocks[i] for i in order], lo[order], hi[order], fv[order]
    style = str(rng.choice(STYLES))
    paper = str(rng.choice(PAPERS, p=[0.5, 0.25, 0.25]))
    r = render_sketch([[b.type, *f] for b, f in zip(blocks, fv)], library, style=style,
                      seed=int(rng.integers(2**31)), paper=paper)
    px = np.array([row[1:] for row in r.boxes_px], float)
    corners = np.concatenate([px[:, [0, 1]], px[:, [2, 1]], px[:, [0, 3]], px[:, [2, 3]]])
    corners = np.c_[corners, np.ones(len(corners))] @ np.asarray(r.rotation_matrix, float).T
    frame = np.array([*corners.min(axis=0), *corners.max(axis=0)])
    jitter = rng.normal(0, [0.02, 0.02, 0.05])
    image = ink_image(r.image, frame, img, jitter=jitter)
    centre = np.array([(lo[:, 0].min() + hi[:, 0].max()) / 2, (lo[:, 1].min() + hi[:, 1].max()) / 2, 0.0])
    pos = (lo + hi) / 2 - centre
    return {"image": (image * 255).round().astype(np.uint8), "sizes": hi - lo, "poses": pos}


def pack(examples: list[dict[str, np.ndarray]], k: int = MAX_BLOCKS) -> dict[str, np.ndarray]:
    """Stack examples into padded arrays: images (N, IMG, IMG) uint8, sizes/poses (N, k, 3), mask (N, k)."""
    n = len(examples)
    sizes, poses, mask = np.zeros((n, k, 3), np.float32), np.zeros((n, k, 3), np.float32), np.zeros((n, k), bool)
    for i, e in enumerate(examples):
        m = len(e["sizes"])
        sizes[i, :m], poses[i, :m], mask[i, :m] = e["sizes"], e["poses"], True
    return {"images": np.stack([e["image"] for e in examples]), "sizes": sizes, "poses": poses, "mask": mask}


# ------------------------------------------------------------------------------------------------ training


def train_e2e(out_path: str | Path | None, data: dict[str, np.ndarray], steps: int, seed: int = 0,
              spec: E2ESpec = E2ESpec(), batch: int = 32, lr: float = 1e-3, threads: int = 1,
              log_every: int = 200, meta: dict | None = None) -> E2EModel:
    """Train the denoiser on packed ``data`` (see :func:`pack`) for ``steps`` AdamW steps (seeded) and save
    fp16 weights to ``out_path`` (None: do not save). Returns the trained model."""
    torch.set_num_threads(threads)
    torch.manual_seed(seed)
    gen = np.random.default_rng(seed)
    net = E2EDenoiser(spec)
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    warm = max(1, min(200, steps // 10))
    sched = torch.optim.lr_scheduler.LambdaLR(
        opt, lambda s: min(1.0, (s + 1) / warm) * 0.5 * (1 + math.cos(math.pi * min(1.0, s / max(1, steps)))))
    ab = alpha_bar()
    k = int(data["mask"].sum(axis=1).max())
    images = torch.from_numpy(data["images"])
    sizes = torch.from_numpy(data["sizes"][:, :k])
    x0_all = normalise_poses(torch.from_numpy(data["poses"][:, :k]).float())
    mask_all = torch.from_numpy(data["mask"][:, :k])
    n = len(images)
    started, running = time.perf_counter(), 0.0
    net.train()
    for step in range(steps):
        idx = torch.from_numpy(gen.integers(0, n, min(batch, n)))
        m = mask_all[idx]
        kk = int(m.sum(dim=1).max())
        m, x0, sz = m[:, :kk], x0_all[idx, :kk], sizes[idx, :kk]
        img = images[idx].float().div(255.0)[:, None]
        t = torch.randint(1, T + 1, (len(idx),))
        a = ab[t][:, None, None]
        eps = torch.randn_like(x0)
        x_t = a.sqrt() * x0 + (1 - a).sqrt() * eps
        pred = net(x_t, sz, m, t, img)
        loss = (((pred - eps) ** 2).sum(-1) * m).sum() / (3 * m.sum())
        opt.zero_grad(set_to_none=True)
        loss.backward()
        nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        sched.step()
        running = 0.98 * running + 0.02 * loss.item() if step else loss.item()
        if log_every and (step % log_every == 0 or step == steps - 1):
            print(f"step {step:5d}  loss {running:.4f}  {time.perf_counter() - started:6.1f} s", flush=True)
    model = E2EModel(net.eval(), {"steps": steps, "seed": seed, "examples": n,
                                  "seconds": round(time.perf_counter() - started, 1), **(meta or {})})
    if out_path is not None:
        model.save(out_path)
    return model


# ----------------------------------------------------------------------------------------------- inference


class E2EModel:
    """The trained denoiser plus the record of how it was trained."""

    def __init__(self, net: E2EDenoiser, info: dict | None = None):
        self.net = net.eval()
        self.info = info or {}

    def save(self, path: str | Path) -> None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        state = {k: (v.half() if v.is_floating_point() else v) for k, v in self.net.state_dict().items()}
        tmp = path.with_suffix(path.suffix + ".tmp")
        torch.save({"spec": self.net.spec.to_dict(), "info": self.info, "state": state}, tmp)
        tmp.replace(path)

    @classmethod
    def default_path(cls) -> Path:
        return Path(str(resources.files("stackitup_drake").joinpath(*WEIGHTS_RESOURCE)))

    @classmethod
    def load(cls, path: str | Path | None = None) -> E2EModel:
        """The shipped weights (``path`` None) or those at ``path``; loaded with ``weights_only=True``."""
        path = Path(path) if path is not None else cls.default_path()
        if not path.is_file():
            raise StackitupError(f"{path}: no end-to-end baseline weights (train them with "
                                 "scripts/train_e2e_baseline.py)")
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
        net = E2EDenoiser(E2ESpec(**ckpt["spec"]))
        net.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in ckpt["state"].items()})
        return cls(net, dict(ckpt.get("info", {})))

    @torch.no_grad()
    def sample(self, image: np.ndarray, sizes: np.ndarray, seed: int = 0, steps: int = SAMPLE_STEPS) -> np.ndarray:
        """(K, 3) centroids in metres (x and y centred, z from the table) by deterministic DDIM from seeded noise."""
        k = len(sizes)
        if k == 0:
            return np.zeros((0, 3))
        if k > self.net.spec.max_blocks:
            raise StackitupError(f"the end-to-end baseline takes at most {self.net.spec.max_blocks} blocks, got {k}")
        g = torch.Generator().manual_seed(int(seed))
        ab = alpha_bar().double()
        img = torch.from_numpy(np.asarray(image, np.float32))[None, None]
        sz = torch.from_numpy(np.asarray(sizes, np.float32))[None]
        mask = torch.ones(1, k, dtype=torch.bool)
        encoded = self.net.encode_image(img)
        x = torch.randn(1, k, 3, generator=g, dtype=torch.float64)
        ts = np.linspace(T, 0, steps + 1).round().astype(int)
        for t, t_next in itertools.pairwise(ts):
            eps = self.net(x.float(), sz, mask, torch.tensor([int(t)]), encoded=encoded).double()
            a, a_next = ab[t], ab[t_next]
            x0 = ((x - (1 - a).sqrt() * eps) / a.sqrt()).clamp(-2.0, 2.0)
            eps = (x - a.sqrt() * x0) / (1 - a).sqrt()
            x = a_next.sqrt() * x0 + (1 - a_next).sqrt() * eps
        return denormalise_poses(x.float())[0].numpy().astype(float)


SETTLE_MODES = ("drop", "snap")
SNAP_TOL = 0.01  # "snap": a bottom within this of a support surface is put on it
_CLASH_TOL = 1e-6  # "snap": a block overlapping one below by more than this in height is lifted onto it


def settle(sizes: np.ndarray, positions: np.ndarray, mode: str = "drop") -> np.ndarray:
    """Put the predicted blocks on their supports; x and y always stay as predicted.

    * ``"drop"``: every block, lowest predicted bottom first, falls straight down onto the highest top under
      its footprint (or the table at z = 0): nothing floats or interpenetrates.
    * ``"snap"``: closer to the raw prediction (as StackGen-style baselines are judged): a bottom within
      :data:`SNAP_TOL` of a support surface under the footprint (a top, or the table) is put on it, a block
      predicted inside a lower one is lifted onto it (a structure cannot interpenetrate), and blocks
      predicted in mid-air stay there, to fall in the simulation."""
    if mode not in SETTLE_MODES:
        raise ValueError(f"settle mode must be one of {SETTLE_MODES}, got {mode!r}")
    sizes, pos = np.asarray(sizes, float), np.array(positions, float)
    lo, hi = pos - sizes / 2, pos + sizes / 2
    placed: list[int] = []
    for i in np.argsort(lo[:, 2], kind="stable"):
        under = [placed[k] for k in np.flatnonzero(footprint_overlaps(lo[placed], hi[placed], lo[i], hi[i]))]
        if mode == "drop":
            bottom = max([0.0] + [hi[j, 2] for j in under])
        else:
            bottom = max(lo[i, 2], 0.0)
            near = [z for z in [0.0] + [hi[j, 2] for j in under] if abs(z - bottom) <= SNAP_TOL]
            if near:
                bottom = min(near, key=lambda z: abs(z - bottom))
            while True:
                clash = [hi[j, 2] for j in under
                         if hi[j, 2] > bottom + _CLASH_TOL and lo[j, 2] < bottom + sizes[i, 2] - _CLASH_TOL]
                if not clash:
                    break
                bottom = max(clash)
        pos[i, 2] = bottom + sizes[i, 2] / 2
        lo[i, 2], hi[i, 2] = bottom, bottom + sizes[i, 2]
        placed.append(int(i))
    return pos


def sketch_frame(sketch: Sketch) -> np.ndarray:
    """[x0, y0, x1, y1] pixels around all the sketch's boxes."""
    px = sketch.boxes_px()
    return np.array([px[:, 0].min(), px[:, 1].min(), px[:, 2].max(), px[:, 3].max()])


def predict_structure(sketch: Sketch, library: BlockLibrary, seed: int = 0, model: E2EModel | None = None,
                      image: np.ndarray | None = None, steps: int = SAMPLE_STEPS, settle_mode: str = "drop") -> Structure:
    """The baseline's structure for a read sketch: one block per drawn box (same ids and types, sizes from
    ``library``, no hidden blocks) at the sampled centroids, settled so nothing floats.

    ``image`` is the sketch's BGR image (default: read from ``sketch.image``); ``settle_mode``: see
    :func:`settle` ("drop": nothing floats or interpenetrates)."""
    if not sketch.boxes:
        return Structure([])
    model = model or _default_model()
    if image is None:
        if sketch.image is None or not Path(sketch.image).is_file():
            raise StackitupError("the end-to-end baseline needs the sketch image (sketch.image is not a file)")
        image = cv2.imread(str(sketch.image), cv2.IMREAD_COLOR)
        if image is None:
            raise StackitupError(f"{sketch.image}: cannot decode the image")
    sizes = np.array([library[b.type].size for b in sketch.boxes], float)
    ink = ink_image(image, sketch_frame(sketch), model.net.spec.img)
    pos = settle(sizes, model.sample(ink, sizes, seed=seed, steps=steps), settle_mode)
    return Structure([Block(b.id, b.type, s, p, False, list(b.box_m)) for b, s, p in zip(sketch.boxes, sizes, pos)])


_MODEL: E2EModel | None = None


def _default_model() -> E2EModel:
    global _MODEL
    if _MODEL is None:
        _MODEL = E2EModel.load()
    return _MODEL


@dataclass
class E2EBuild:
    """What :func:`build_e2e` returns: duck-compatible with BuildResult for ``sketch_resemblance``
    (``.sketch``, ``.structure``) and the evaluate table (``.sim.stability``, ``.hidden_count``, ``.seconds``)."""

    source: Path
    sketch: Sketch
    library: BlockLibrary
    structure: Structure
    sim: Any  # SimResult
    seed: int
    seconds: float

    @property
    def hidden_count(self) -> int:
        return 0

    def to_json(self) -> dict:
        return {"sketch": str(self.source), "method": "end-to-end diffusion baseline",
                "library": self.library.to_dict(), "stable": bool(self.sim.stable),
                "stability": round(float(self.sim.stability), 4),
                "blocks": [b.to_dict() for b in self.structure.blocks]}

    def write(self, out_dir: str | Path, replay: bool = False) -> list[Path]:
        """structure.json and sketch.json into ``out_dir`` (``replay`` is accepted and ignored)."""
        from stackitup_drake.io import write_json_atomic

        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        write_json_atomic(out_dir / "sketch.json", self.sketch.to_dict())
        write_json_atomic(out_dir / "structure.json", self.to_json())
        return [out_dir / "sketch.json", out_dir / "structure.json"]


def build_e2e(path: str | Path, library: BlockLibrary, seed: int = 0, model: E2EModel | None = None,
              settle_mode: str = "drop") -> E2EBuild:
    """Read the sketch at ``path``, predict the baseline's structure (``settle_mode``: see :func:`settle`) and
    judge it in the Drake simulation."""
    from stackitup_drake.sketch.reader import read_sketch
    from stackitup_drake.stability.sim import simulate

    started = time.perf_counter()
    sketch = read_sketch(path, library)
    structure = predict_structure(sketch, library, seed=seed, model=model, settle_mode=settle_mode)
    sim = simulate(structure, library)
    return E2EBuild(Path(path), sketch, library, structure, sim, seed, time.perf_counter() - started)
