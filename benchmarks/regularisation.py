"""Regularisation faithfulness: does the regularised sketch keep what the drawing means, and only that?

    python benchmarks/regularisation.py --n 120 --seed 3 --out out/reg3 [--workers 2] [--styles ...]

Fresh material as in benchmarks/generalisation.py (random libraries, generator structures and landmark
designs, all drawing styles; nothing from the development sketches). Each sketch is read (``api.parse``) and
its boxes regularised (``sketch.regularise.regularised_sketch_boxes``); the detected blocks are matched to the
intended ones (IoU >= 0.5 against the drawn boxes), and two kinds of pairs of the intended structure are
scored where both blocks were found:

- a block on its main support (the one under most of it): the intended pair is *aligned* (centres, left or
  right edges exactly in line) or *offset* (none of them). "aligned kept": an aligned pair comes out exactly
  aligned the same way; "offset kept": an offset pair comes out with no exact alignment, and "offset error"
  is how far its centre offset is from the intended one (median, % of the top block's width);
- neighbours side by side on one level: *touching* or *apart*. "touch kept": a touching pair touches;
  "gap kept": an apart pair stays apart.

Prints the four shares per style and overall, and writes OUT/report.json.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent
sys.path.insert(0, str(REPO))
sys.path.insert(0, str(REPO.parent))

from generalisation import IOU_MATCH, SOURCES, STYLES, libraries_for, make_sketch, plan  # noqa: E402

from stackitup_drake.blocks import BlockLibrary  # noqa: E402

EXACT = 1e-6  # m: "exactly" in line or touching, after regularisation (the intended boxes are exact)


def _pairs(boxes: np.ndarray) -> tuple[list[tuple[int, int]], list[tuple[int, int]]]:
    """(block, main support) pairs and (left, right) same-level neighbour pairs of exact [x0, z0, x1, z1] boxes."""
    stacked, beside = [], []
    for i, b in enumerate(boxes):
        under = [(min(b[2], c[2]) - max(b[0], c[0]), j) for j, c in enumerate(boxes)
                 if j != i and abs(b[1] - c[3]) < EXACT and min(b[2], c[2]) - max(b[0], c[0]) > EXACT]
        if under:
            stacked.append((i, max(under)[1]))
        right = [(c[0] - b[2], j) for j, c in enumerate(boxes)
                 if j != i and abs(b[1] - c[1]) < EXACT and c[0] >= b[2] - EXACT]
        if right:
            beside.append((i, min(right)[1]))
    return stacked, beside


def _alignment(a: np.ndarray, b: np.ndarray) -> set[str]:
    return {name for name, d in (("centre", (a[0] + a[2] - b[0] - b[2]) / 2), ("left", a[0] - b[0]),
                                 ("right", a[2] - b[2])) if abs(d) < EXACT}


def score(entry: dict, folder: str, library_dict: dict) -> dict:
    from stackitup_drake import api
    from stackitup_drake.errors import StackitupError
    from stackitup_drake.sketch.model import match_boxes
    from stackitup_drake.sketch.regularise import regularised_sketch_boxes

    library = BlockLibrary.from_dict(library_dict, source=entry["library_file"])
    rec = {"file": entry["file"], "style": entry["bench_style"], "aligned": [0, 0], "offset": [0, 0],
           "offset_error": [], "touch": [0, 0], "gap": [0, 0], "outcome": "ok",
           "problems": []}
    try:
        sketch = api.parse(Path(folder) / entry["file"], library).sketch
    except StackitupError:
        rec["outcome"] = "refused"
        return rec
    truth_px = np.array([b[1:] for b in entry["drawn_px"]], float)
    intended = np.array([b[1:] for b in entry["boxes_m"]], float)
    found = regularised_sketch_boxes(sketch, library)
    to_found = {t: f for t, f, _ in match_boxes(truth_px, sketch.boxes_px(), IOU_MATCH)}
    stacked, beside = _pairs(intended)
    for i, j in stacked:
        if i not in to_found or j not in to_found:
            continue
        want = _alignment(intended[i], intended[j])
        got = _alignment(found[to_found[i]], found[to_found[j]])
        if want:
            rec["aligned"][1] += 1
            rec["aligned"][0] += int(bool(want & got))
        else:
            rec["offset"][1] += 1
            rec["offset"][0] += int(not got)
            a, b = intended[i], intended[j]
            fa, fb = found[to_found[i]], found[to_found[j]]
            d_want = (a[0] + a[2] - b[0] - b[2]) / 2
            d_got = (fa[0] + fa[2] - fb[0] - fb[2]) / 2
            rec["offset_error"].append(float(abs(d_got - d_want) / (a[2] - a[0])))
    for i, j in beside:
        if i not in to_found or j not in to_found:
            continue
        touching = intended[j, 0] - intended[i, 2] < EXACT
        fi, fj = found[to_found[i]], found[to_found[j]]
        touches = abs(fj[0] - fi[2]) < EXACT
        key = "touch" if touching else "gap"
        rec[key][1] += 1
        rec[key][0] += int(touches if touching else not touches)
        if touching and not touches:
            drawn = sketch.boxes_m()
            rec["problems"].append(
                f"neighbours {i}, {j} drawn {1000 * (drawn[to_found[j], 0] - drawn[to_found[i], 2]):.1f} mm apart "
                f"(stroke {1000 * sketch.stroke_m:.1f} mm), {1000 * (fj[0] - fi[2]):.1f} mm after; levels "
                f"{fi[1]:.3f} / {fj[1]:.3f}")
    return rec


def _share(recs: list[dict], key: str) -> str:
    k, n = sum(r[key][0] for r in recs), sum(r[key][1] for r in recs)
    return f"{100 * k / n:.1f} ({n})" if n else "-"


def _row(name: str, recs: list[dict]) -> str:
    errs = [e for r in recs for e in r["offset_error"]]
    err = f"{100 * float(np.median(errs)):.1f}" if errs else "-"
    return (f"| {name} | {len(recs)} | {_share(recs, 'aligned')} | {_share(recs, 'offset')} | {err} | "
            f"{_share(recs, 'touch')} | {_share(recs, 'gap')} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=120)
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--styles", nargs="+", default=list(STYLES), choices=list(STYLES))
    ap.add_argument("--workers", type=int, default=1)
    args = ap.parse_args(argv)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    (out / "libraries").mkdir(exist_ok=True)
    libraries = libraries_for(args.seed, max(3, args.n // 5))
    for lib in libraries:
        (out / "libraries" / f"{lib.name}.json").write_text(json.dumps(lib.to_dict(), indent=1))
    jobs = plan(args.n, args.seed, args.styles, SOURCES, len(libraries))
    entries = [make_sketch(job, libraries[job["library"]], out) for job in jobs]
    with ProcessPoolExecutor(args.workers) as pool:
        recs = list(pool.map(score, entries, [str(out)] * len(entries),
                             [libraries[j["library"]].to_dict() for j in jobs]))
    by_style = defaultdict(list)
    for r in recs:
        by_style[r["style"]].append(r)
    print("| style | n | aligned kept | offset kept | offset error (% width) | touch kept | gap kept |")
    print("|---|---|---|---|---|---|---|")
    for name in sorted(by_style):
        print(_row(name, by_style[name]))
    print(_row(f"**all {len(recs)}**", recs))
    (out / "manifest.json").write_text(json.dumps(entries, indent=1))
    (out / "report.json").write_text(json.dumps(recs, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
