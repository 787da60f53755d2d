"""`stackitup evaluate`: the paper's table (resemblance and stability, mean +- std) over a folder of sketches
with a manifest, split by whether hidden supports are needed, for StackItUp, its ablation without hidden
supports, and the end-to-end diffusion baseline (stackitup_drake/baselines).

The manifest is a JSON list of {"file", "case", "boxes_px": [[type, x0, y0, x1, y1], ...], "boxes_m":
[[type, x0, z0, x1, z1], ...], "note": "hidden" or ""} (see ../shared/sketches/README.md). Resemblance is
measured against the manifest's boxes_m (the structure the person meant), matched to the detected blocks
by overlap in pixels; a block that was not detected fails every relation it is in. Stability is the
fraction of blocks that stay in the strict Drake simulation (stability.sim.strict_check: 0.25 ms step, 3 s,
every block within 1 cm and 5 degrees throughout, stopped early only where it certainly stands), for every
method: a build's final verdict is already the strict check's; a method whose verdict is not (the end-to-end
baseline) is checked again here.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from stackitup_drake.blocks import BlockLibrary, Structure

E2E = "end-to-end diffusion baseline"
from stackitup_drake.design.pipeline import BuildResult, build_from_sketch
from stackitup_drake.errors import SketchError, StackitupError
from stackitup_drake.io import read_json
from stackitup_drake.metrics import centred_front_view
from stackitup_drake.relations import front_view_boxes, front_view_relations
from stackitup_drake.sketch.model import match_boxes
from stackitup_drake.stability.sim import STRICT_SETTINGS, strict_check

METHODS = {"stackitup": True, "ablation (no hidden supports)": False, E2E: None}
MATCH_IOU = 0.5


@dataclass
class CaseResult:
    file: str
    case: str
    hidden_needed: bool
    method: str
    resemblance: float
    stability: float
    hidden_blocks: int
    seconds: float
    error: str | None = None


def load_manifest(folder: Path) -> list[dict]:
    manifest = read_json(folder / "manifest.json", StackitupError)
    if not isinstance(manifest, list) or not all(isinstance(m, dict) for m in manifest):
        raise StackitupError(f"{folder / 'manifest.json'}: expected a list of sketch entries")
    for k, m in enumerate(manifest):
        missing = [f for f in ("file", "boxes_px", "boxes_m") if f not in m]
        if missing:
            raise StackitupError(f"{folder / 'manifest.json'}: entry {k} lacks {', '.join(missing)}")
    return manifest


def sketch_resemblance(entry: dict, result: BuildResult) -> float:
    """Fraction of the intended front-view relations (manifest boxes_m) that hold in the result."""
    truth_m = np.array([b[1:] for b in entry["boxes_m"]], dtype=float).reshape(-1, 4)
    truth_px = np.array([b[1:] for b in entry["boxes_px"]], dtype=float).reshape(-1, 4)
    want = front_view_relations(centred_front_view(truth_m))
    if not want:
        return 1.0
    detected = result.sketch.boxes_px()
    matched = {t: result.sketch.boxes[d].id for t, d, _ in match_boxes(truth_px, detected, MATCH_IOU)}
    by_id = {b.id: b for b in result.structure.blocks}
    rows = [t for t in range(len(truth_m)) if t in matched and matched[t] in by_id]
    if not rows:
        return 0.0
    lo, hi = Structure([by_id[matched[t]] for t in rows]).lo_hi()
    got = front_view_relations(centred_front_view(front_view_boxes(lo, hi)), rows)
    return len(want & got) / len(want)


def evaluate(folder: str | Path, library: BlockLibrary, *, seed: int = 0, out: Path | None = None,
             methods: dict[str, bool | None] | None = None) -> list[CaseResult]:
    """Build every manifest sketch with each method: True (StackItUp), False (the ablation) or None (the
    end-to-end baseline)."""
    from stackitup_drake.diffusion.sampler import RelationModels

    folder = Path(folder)
    manifest = load_manifest(folder)
    methods = methods or METHODS
    results = []
    jobs = [(m, name, hidden) for m in manifest for name, hidden in methods.items()]
    models = RelationModels()  # loaded once for every build, each model when a graph first needs it
    for entry, name, hidden in tqdm(jobs, desc="evaluate", unit="build"):
        started = time.perf_counter()
        needed = str(entry.get("note", "")).strip().lower() == "hidden"
        try:
            if hidden is None:  # the baseline: one image-conditioned diffusion model, no relation graph
                from stackitup_drake.baselines import build_e2e

                result = build_e2e(folder / entry["file"], library, seed=seed)
            else:
                result = build_from_sketch(folder / entry["file"], library, seed=seed, hidden_supports=hidden,
                                           models=models)
        except (SketchError, StackitupError) as exc:
            results.append(CaseResult(entry["file"], entry.get("case", ""), needed, name, 0.0, 0.0, 0,
                                      time.perf_counter() - started, str(exc)))
            continue
        seconds = result.seconds
        if not getattr(result.sim, "strict", False):  # the end-to-end baseline's is the normal simulation's
            rechecked = time.perf_counter()
            result.sim = strict_check(result.structure, library, validate=False)
            seconds += time.perf_counter() - rechecked
        results.append(CaseResult(
            entry["file"], entry.get("case", ""), needed, name, sketch_resemblance(entry, result),
            float(result.sim.stability), result.hidden_count, seconds,
        ))
        if out is not None:
            tag = {True: "stackitup", False: "ablation", None: "e2e"}[hidden]
            result.write(Path(out) / tag / Path(entry["file"]).stem, replay=False)
    return results


def table(results: list[CaseResult]) -> str:
    """The paper's table: per method, resemblance / stability (%) mean +- std for sketches without and
    with hidden supports needed."""
    lines = [f"{'method':34s} {'no hidden supports needed':>28s} {'hidden supports needed':>28s}",
             f"{'':34s} {'resemblance':>14s}{'stability':>14s} {'resemblance':>14s}{'stability':>14s}"]
    for method in dict.fromkeys(r.method for r in results):
        cells = []
        for needed in (False, True):
            rows = [r for r in results if r.method == method and r.hidden_needed == needed]
            for field in ("resemblance", "stability"):
                v = np.array([getattr(r, field) for r in rows]) * 100
                cells.append(f"{v.mean():6.1f} +- {v.std():4.1f}" if len(v) else f"{'-':>14s}")
        lines.append(f"{method:34s} {cells[0]:>14s}{cells[1]:>14s} {cells[2]:>14s}{cells[3]:>14s}")
    counts = {n: sum(1 for r in results if r.hidden_needed == n) // max(1, len({r.method for r in results}))
              for n in (False, True)}
    lines.append(f"({counts[False]} sketches without, {counts[True]} with hidden supports needed; stability: "
                 f"fraction of blocks that stay in the strict Drake simulation, {STRICT_SETTINGS.time_step * 1e3:g} ms "
                 f"step, {STRICT_SETTINGS.duration:g} s, within {STRICT_SETTINGS.move_tol * 100:g} cm and "
                 f"{np.degrees(STRICT_SETTINGS.turn_tol):.0f} degrees)")
    return "\n".join(lines)
