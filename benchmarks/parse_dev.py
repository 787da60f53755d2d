"""Benchmark the sketch reader on the development sketches (and, optionally, on synthetic ones).

    python benchmarks/parse_dev.py [DEV_DIR] [--library LIB.json] [--synthetic N] [--seed S]

DEV_DIR defaults to ../shared/sketches/dev relative to the repository root; the library to the
``library.json`` next to it (else the package default). For every sketch in the manifest: detection recall
and precision (a detection matches a manifest box at IoU >= 0.5, one-to-one), type accuracy split into
colour-labelled and ink-only sketches, and the parse time. ``--synthetic N`` adds N sketches per style and
paper drawn by ``stackitup_drake.synth.sketches`` from *other* block libraries (other colours and sizes),
on plain and lined paper and as photos, scored the same way against the boxes as drawn.

Acceptance targets: recall and precision >= 98 %, type accuracy >= 98 % labelled and >= 90 % ink-only,
>= 95 % of the front-view relations among the manifest boxes also hold among the detected boxes,
<= 0.5 s per sketch.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stackitup_drake.blocks import BlockLibrary  # noqa: E402 (after the sys.path entry)
from stackitup_drake.errors import SketchError  # noqa: E402
from stackitup_drake.sketch.model import match_boxes  # noqa: E402
from stackitup_drake.sketch.reader import read_sketch_detailed  # noqa: E402

IOU_MATCH = 0.5
TARGETS = {"recall": 0.98, "precision": 0.98, "type_labelled": 0.98, "type_ink": 0.90, "relations": 0.95, "time_s": 0.5}


def match(truth: np.ndarray, found: np.ndarray) -> list[tuple[int, int]]:
    """One-to-one matching maximising total IoU, keeping pairs with IoU >= IOU_MATCH."""
    return [(t, f) for t, f, _ in match_boxes(truth, found, IOU_MATCH)]


@dataclass
class FileResult:
    file: str
    group: str
    labelled: bool
    n_true: int
    n_found: int = 0
    n_matched: int = 0
    n_typed: int = 0
    seconds: float = 0.0
    mode: str = ""
    n_rel: int = 0  # front-view relations among the true boxes
    n_rel_kept: int = 0  # ... that also hold among the detected boxes
    problems: list[str] = field(default_factory=list)


def _front_view(boxes_px: np.ndarray) -> np.ndarray:
    """Pixel boxes [x0, y0, x1, y1] (y down) as front-view boxes [x0, z0, x1, z1] (z up from the lowest
    bottom, x from the centre of the whole drawing), the frame the table relations are read in."""
    b = np.asarray(boxes_px, float).reshape(-1, 4)
    out = np.stack([b[:, 0], -b[:, 3], b[:, 2], -b[:, 1]], axis=1)
    out[:, [0, 2]] -= (out[:, 0].min() + out[:, 2].max()) / 2
    out[:, [1, 3]] -= out[:, 1].min()
    return out


def relation_agreement(truth_px: np.ndarray, found_px: np.ndarray, pairs: list[tuple[int, int]]) -> tuple[int, int]:
    """(kept, total): of the front-view relations among the manifest boxes whose blocks were all found, how
    many also hold among the matching detected boxes."""
    from stackitup_drake.relations import front_view_relations

    if len(truth_px) == 0:
        return 0, 0
    to_found = dict(pairs)
    truth = front_view_relations(_front_view(truth_px))
    found = front_view_relations(_front_view(found_px)) if len(found_px) else set()
    wanted = [(name, args) for name, args in truth if all(a == "table" or a in to_found for a in args)]
    kept = sum((name, tuple(a if a == "table" else to_found[a] for a in args)) in found for name, args in wanted)
    return kept, len(wanted)


def score_file(path: Path, truth: list[list], labelled: bool, group: str, library: BlockLibrary) -> FileResult:
    """Read one sketch and score it against its true boxes [type, x0, y0, x1, y1]."""
    res = FileResult(path.name, group, labelled, len(truth))
    t0 = time.perf_counter()
    try:
        reading = read_sketch_detailed(path, library)
    except SketchError as exc:
        res.seconds = time.perf_counter() - t0
        res.problems.append(f"error: {exc}")
        return res
    res.seconds = time.perf_counter() - t0
    sketch = reading.sketch
    res.mode = reading.mode
    res.n_found = len(sketch.boxes)
    true_boxes = np.array([t[1:] for t in truth], float)
    pairs = match(true_boxes, sketch.boxes_px())
    res.n_matched = len(pairs)
    res.n_rel_kept, res.n_rel = relation_agreement(true_boxes, sketch.boxes_px(), pairs)
    matched_true = {r for r, _ in pairs}
    matched_found = {c for _, c in pairs}
    for r, c in pairs:
        if sketch.boxes[c].type == truth[r][0]:
            res.n_typed += 1
        else:
            res.problems.append(f"box {c} typed {sketch.boxes[c].type} ({sketch.boxes[c].confidence:.2f}), "
                                f"true {truth[r][0]}")
    for r in sorted(set(range(len(truth))) - matched_true):
        res.problems.append(f"missed {truth[r][0]} at {np.round(true_boxes[r]).astype(int).tolist()}")
    for c in sorted(set(range(res.n_found)) - matched_found):
        res.problems.append(f"extra box {c} at {np.round(sketch.boxes[c].box_px).astype(int).tolist()}")
    return res


def dev_results(dev: Path, library: BlockLibrary) -> list[FileResult]:
    manifest = json.loads((dev / "manifest.json").read_text())
    return [score_file(dev / e["file"], e["boxes_px"], bool(e["labelled"]), e["style"], library) for e in manifest]


# ----------------------------------------------------------------------------------------------- synthetic

OTHER_LIBRARIES = {
    "crates": {"name": "big-crates", "units": "m", "types": {
        "crate": {"size": [0.4, 0.4, 0.4], "color": "#2a9d8f", "mass": 5.0},
        "plank": {"size": [1.6, 0.3, 0.1], "color": "#e9c46a", "mass": 4.0},
        "post": {"size": [0.2, 0.2, 0.9], "color": "#6a040f", "mass": 3.0}}},
    "bricks": {"name": "bricks", "units": "m", "types": {
        "brick": {"size": [0.08, 0.04, 0.04], "color": "#d62828", "mass": 0.2},
        "half": {"size": [0.04, 0.04, 0.04], "color": "#003049", "mass": 0.1},
        "slab": {"size": [0.16, 0.08, 0.02], "color": "#f77f00", "mass": 0.3},
        "pillar": {"size": [0.04, 0.04, 0.16], "color": "#1b998b", "mass": 0.3},
        "beam": {"size": [0.32, 0.04, 0.04], "color": "#6a4c93", "mass": 0.6},
        "dark": {"size": [0.06, 0.06, 0.06], "color": "#111111", "mass": 0.3}}},
}


def synthetic_structure(library: BlockLibrary, rng: np.random.Generator) -> list[list]:
    """A front-view structure [type, x0, z0, x1, z1] (m): a tower, bridge, colonnade, pyramid or wall."""
    size = {t.name: (t.size[0], t.size[2]) for t in library}
    tall = [n for n, (w, h) in size.items() if h >= 1.8 * w] or list(size)
    flat = [n for n, (w, h) in size.items() if w >= 2 * h] or list(size)
    other = [n for n in size if n not in tall and n not in flat] or list(size)
    out: list[list] = []

    def pick(names: list[str]) -> str:
        return names[rng.integers(len(names))]

    def put(name: str, x0: float, z0: float) -> list:
        out.append([name, x0, z0, x0 + size[name][0], z0 + size[name][1]])
        return out[-1]

    def on(name: str, below: list, shift: float = 0.0) -> list:
        x0 = (below[1] + below[3]) / 2 - size[name][0] / 2 + shift
        z0 = max([b[4] for b in out if min(x0 + size[name][0], b[3]) - max(x0, b[1]) > 1e-9] + [0.0])
        return put(name, x0, z0)

    kind = int(rng.integers(5))
    if kind == 0:  # tower
        b = put(pick(other + flat), 0.0, 0.0)
        for _ in range(int(rng.integers(1, 4))):
            b = on(pick(list(size)), b, rng.uniform(-0.15, 0.15) * size[b[0]][0])
    elif kind in (1, 2):  # bridge, colonnade
        n = 2 if kind == 1 else int(rng.integers(3, 5))
        post, lintel = pick(tall), max(flat, key=lambda t: size[t][0])
        pw, span = size[post][0], size[lintel][0]
        gap = max(1.5 * pw, (0.9 * span - n * pw) / (n - 1))
        xs = [i * (pw + gap) for i in range(n)]
        for x in xs:
            put(post, x, 0.0)
        top = put(lintel, (xs[0] + xs[-1] + pw) / 2 - span / 2, size[post][1])
        if rng.random() < 0.7:
            on(pick(other + tall), top, rng.uniform(-0.2, 0.2) * span)
    elif kind == 3:  # pyramid
        name, rows = pick(other + flat), int(rng.integers(2, 4))
        for row in range(rows):
            for i in range(rows - row):
                put(name, (i + row / 2) * size[name][0], row * size[name][1])
    else:  # wall with a lintel
        name, n = pick(other), int(rng.integers(2, 4))
        for i in range(n):
            put(name, i * size[name][0], 0.0)
        lintel = pick(flat)
        put(lintel, n * size[name][0] / 2 - size[lintel][0] / 2, size[name][1])
    return out


def synthetic_results(n: int, seed: int, keep: Path | None = None) -> list[FileResult]:
    from stackitup_drake.synth.sketches import PAPERS, STYLES, render_sketch, save_sketch

    results = []
    libraries = {k: BlockLibrary.from_dict(v, source=k) for k, v in OTHER_LIBRARIES.items()}
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = keep or tmp_dir
        Path(tmp).mkdir(parents=True, exist_ok=True)
        k = 0
        for lib_name, library in libraries.items():
            for style in STYLES:
                for paper in PAPERS:
                    for _ in range(n):
                        k += 1
                        rng = np.random.default_rng(seed + k)
                        boxes = synthetic_structure(library, rng)
                        sk = render_sketch(boxes, library, style=style, seed=seed + k, paper=paper,
                                           rotation_deg=float(rng.uniform(-8, 8)))
                        path = Path(tmp) / f"{lib_name}-{style}-{paper}-{seed + k}.jpg"
                        save_sketch(sk, path)
                        res = score_file(path, sk.drawn_px, sk.labelled, f"syn:{style}/{paper}", library)
                        results.append(res)
    return results


# ----------------------------------------------------------------------------------------------- report


def summarise(results: list[FileResult], title: str) -> dict[str, float]:
    groups = sorted({r.group for r in results})
    print(f"\n{title}")
    head = f"{'group':<24}{'files':>6}{'boxes':>7}{'recall':>9}{'precision':>11}{'types':>8}{'mean s':>9}{'max s':>8}"
    print(head)
    print("-" * len(head))

    def row(name: str, rs: list[FileResult]) -> None:
        nt, nf, nm, ny = (sum(getattr(r, a) for r in rs) for a in ("n_true", "n_found", "n_matched", "n_typed"))
        ts = [r.seconds for r in rs]
        print(f"{name:<24}{len(rs):>6}{nt:>7}{nm / max(nt, 1):>9.1%}{nm / max(nf, 1):>11.1%}"
              f"{ny / max(nm, 1):>8.1%}{np.mean(ts):>9.3f}{np.max(ts):>8.3f}")

    for g in groups:
        row(g, [r for r in results if r.group == g])
    print("-" * len(head))
    row("all", results)
    nt, nf, nm = (sum(getattr(r, a) for r in results) for a in ("n_true", "n_found", "n_matched"))
    lab = [r for r in results if r.labelled]
    ink = [r for r in results if not r.labelled]
    summary = {
        "recall": nm / max(nt, 1),
        "precision": nm / max(nf, 1),
        "type_labelled": sum(r.n_typed for r in lab) / max(1, sum(r.n_matched for r in lab)),
        "type_ink": sum(r.n_typed for r in ink) / max(1, sum(r.n_matched for r in ink)),
        "time_s": float(np.mean([r.seconds for r in results])),
        "time_max_s": float(np.max([r.seconds for r in results])),
        "relations": sum(r.n_rel_kept for r in results) / max(1, sum(r.n_rel for r in results)),
    }
    print(f"type accuracy: labelled {summary['type_labelled']:.1%}, ink-only {summary['type_ink']:.1%}")
    print(f"front-view relations among the true boxes that also hold among the detected ones: "
          f"{summary['relations']:.1%} ({sum(r.n_rel_kept for r in results)} of {sum(r.n_rel for r in results)})")
    print(f"parse time: mean {summary['time_s']:.3f} s, max {summary['time_max_s']:.3f} s per sketch")
    failures = [r for r in results if r.problems]
    if failures:
        print("per-file failures:")
        for r in failures:
            print(f"  {r.file} [{r.mode or '-'}]: " + "; ".join(r.problems))
    return summary


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("dev", nargs="?", type=Path, default=REPO.parent / "shared" / "sketches" / "dev")
    ap.add_argument("--library", type=Path, help="block library of the dev sketches (default: ../library.json)")
    ap.add_argument("--synthetic", type=int, default=0, metavar="N",
                    help="also N rendered sketches per style and paper from two other libraries")
    ap.add_argument("--seed", type=int, default=1000)
    ap.add_argument("--keep", type=Path, help="keep the synthetic sketches in this folder")
    args = ap.parse_args(argv)
    lib_path = args.library or (args.dev.parent / "library.json")
    library = BlockLibrary.load(lib_path) if lib_path.is_file() else BlockLibrary.default()
    summary = summarise(dev_results(args.dev, library), f"development sketches: {args.dev} ({library.name})")
    ok = all(summary[k] >= v for k, v in TARGETS.items() if k != "time_s") and summary["time_s"] <= TARGETS["time_s"]
    print("targets:", "met" if ok else "NOT met",
          "(recall, precision >= 98 %, types >= 98 % labelled / 90 % ink-only, <= 0.5 s)")
    if args.synthetic:
        summarise(synthetic_results(args.synthetic, args.seed, args.keep),
                  f"synthetic sketches, other libraries ({', '.join(OTHER_LIBRARIES)}), rotation +-8 deg")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
