"""Generalisation: the whole pipeline on fresh material it was never shown (not the development sketches).

    python benchmarks/generalisation.py --n 60 --seed 1 --out out/gen1 [--workers 2] [--styles ...]
        [--sources ...] [--parse-only] [--candidates K] [--no-strict] [--libraries L] [--reuse]

Material (stackitup_drake/synth/fresh.py, seeded by --seed): L random block libraries (default: one per 5
sketches, at least 3; 3-10 types, sides 1-30 cm, aspect ratios up to 15:1, near hues); per sketch one
library, one structure (half the project's stable-structure generator drawn as its visible blocks, half
landmark designs laid out in the library's block sizes, some needing hidden supports) and one drawing style
(a shuffled cycle over --styles, see STYLES: the renderer's style and surface), on a page of 300-4000 px a
side turned by up to 10 degrees, with distractors (ground line, labels, arrows, dimension lines, stray marks)
drawn at random. Written to OUT: the images, OUT/manifest.json (entries like ../shared/sketches/dev's, plus
the library, the benchmark style and the structure's source) and the libraries under OUT/libraries/.

Then each sketch goes through the real pipeline in-process, in --workers processes (one torch thread each):
``api.parse`` and, unless --parse-only, ``api.build``. A StackitupError (a refusal, one clear line) and any
other exception (a traceback: a bug) are caught and counted apart. Scores:

- detection: detected boxes matched one-to-one to the drawn boxes (the manifest's drawn_px) at IoU >= 0.5:
  recall, precision, type accuracy of the matched, split colour-labelled / ink-only; and the share of the
  front-view relations among the drawn boxes that also hold among the matched detections ("read rel.");
- resemblance, the paper's metric: the share of the sketch's front-view relations as drawn (among the
  detected boxes' box_m, ``metrics.resemblance``) that hold in the result's front view ("res. drawn"), and
  the share of the intended structure's (``design.evaluate.sketch_resemblance`` on the manifest boxes,
  "res. intended");
- stability: ``result.sim.stability`` ("stab") and the strict check's ("strict"): the build's own verdict
  where it is already the strict one (``result.sim.strict``), else, where stability/sim.py has
  ``strict_check`` (and without --no-strict), a strict re-check of the result.

- the robot: whether the build has an assembly order the FR3 can follow (``result.order``: robot/order.py),
  and why not; every build's structure.json is kept under OUT/builds/ for
  ``benchmarks/execute_synthetic.py --builds OUT/builds``.

A refused or crashed sketch scores 0 for resemblance and stability (as in `stackitup evaluate`). The report
is split per style, library, structure source, paper and hidden supports needed or not; it is printed and
written to OUT/report.json (every sketch's record, with its problems) and OUT/report.md (the tables, and the
robot orders of the builds that stand).
"""

from __future__ import annotations

import argparse
import json
import math
import multiprocessing
import re
import sys
import time
import traceback
from collections import Counter, defaultdict
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from stackitup_drake.blocks import BlockLibrary  # noqa: E402 (after the sys.path entry)
from stackitup_drake.synth.fresh import DESIGNS, fresh_structure, random_library  # noqa: E402

IOU_MATCH = 0.5
# benchmark style -> (renderer style, surfaces it is drawn on: drawn at random where several)
STYLES: dict[str, tuple[str, tuple[str, ...]]] = {
    "marker": ("marker", ("plain", "photo", "lined")),
    "marker-fill": ("marker-fill", ("plain", "photo")),
    "ink": ("ink", ("plain", "photo", "lined")),
    "pencil-lined": ("pencil", ("lined",)),
    "pencil-grid": ("pencil", ("grid",)),
    "ballpoint": ("ballpoint", ("plain", "photo", "lined")),
    "whiteboard": ("whiteboard", ("whiteboard",)),
    "whiteboard-ink": ("whiteboard-ink", ("whiteboard",)),
    "tablet": ("tablet", ("screen",)),
    "tablet-ink": ("tablet-ink", ("screen",)),
    "sloppy": ("sloppy", ("plain", "photo")),
    "sloppy-ink": ("sloppy-ink", ("plain", "lined")),
}
SOURCES = ["generator", *DESIGNS]
PAGE_PX = (300, 4000)
MAX_ROTATION_DEG = 10.0


# ----------------------------------------------------------------------------------------------- material


def plan(n: int, seed: int, styles: list[str], sources: list[str], n_libraries: int) -> list[dict[str, Any]]:
    """What each sketch will be: library, structure source, style, paper, page and distractors (seeded)."""
    rng = np.random.default_rng([seed, 0])
    style_cycle = [s for _ in range(math.ceil(n / len(styles))) for s in rng.permutation(styles).tolist()]
    # half generator, half designs (cycled), unless the caller picked the sources
    designs = [s for s in sources if s != "generator"]
    if "generator" in sources and designs:
        order = [d for _ in range(math.ceil(n / len(designs))) for d in rng.permutation(designs).tolist()]
        source_cycle = [("generator" if k % 2 == 0 else order[k // 2]) for k in range(n)]
        rng.shuffle(source_cycle)
    else:
        source_cycle = [sources[k % len(sources)] for k in range(n)]
    jobs = []
    for i in range(n):
        style = style_cycle[i]
        papers = STYLES[style][1]
        jobs.append({
            "index": i,
            "library": int(rng.integers(n_libraries)),
            "source": source_cycle[i],
            "style": style,
            "paper": str(papers[int(rng.integers(len(papers)))]),
            "seed": int(rng.integers(1 << 31)),
            "rotation_deg": round(float(rng.uniform(-MAX_ROTATION_DEG, MAX_ROTATION_DEG)), 3),
            "page_px": int(round(math.exp(rng.uniform(math.log(PAGE_PX[0]), math.log(PAGE_PX[1]))))),
            "label": bool(rng.random() < 0.4),
            "arrows": bool(rng.random() < 0.35),
            "dimensions": bool(rng.random() < 0.35),
            "n_blocks": int(rng.integers(3, 11)),
        })
    return jobs


def libraries_for(seed: int, n: int) -> list[BlockLibrary]:
    return [random_library(np.random.default_rng([seed, 1, j]), name=f"fresh-s{seed}-L{j:02d}") for j in range(n)]


def make_sketch(job: dict, library: BlockLibrary, out: Path) -> dict:
    """Draw one planned sketch into ``out``; its manifest entry."""
    from stackitup_drake.synth.sketches import render_sketch, save_sketch

    fresh = fresh_structure(library, job["seed"], job["source"], n_blocks=job["n_blocks"])
    render_style = STYLES[job["style"]][0]
    r = render_sketch(
        fresh.boxes_m, library, style=render_style, seed=job["seed"], paper=job["paper"],
        rotation_deg=job["rotation_deg"], label=job["label"], arrows=job["arrows"],
        dimensions=job["dimensions"], page_px=job["page_px"],
    )
    ext = "png" if r.paper == "screen" else "jpg"
    name = f"{job['index']:03d}-{fresh.source}-{job['style']}.{ext}"
    save_sketch(r, out / name)
    entry = r.manifest_entry(name, case=fresh.source, note=fresh.note)
    entry["drawn_px"] = r.drawn_px
    entry.update({"library": library.name, "library_file": f"libraries/{library.name}.json",
                  "bench_style": job["style"], "source": fresh.source, "planned_source": job["source"]})
    return entry


# ----------------------------------------------------------------------------------------------- scoring


def _match(truth: np.ndarray, found: np.ndarray) -> list[tuple[int, int]]:
    from stackitup_drake.sketch.model import match_boxes

    return [(t, f) for t, f, _ in match_boxes(truth, found, IOU_MATCH)]


def _front_view(boxes_px: np.ndarray) -> np.ndarray:
    b = np.asarray(boxes_px, float).reshape(-1, 4)
    return np.stack([b[:, 0], -b[:, 3], b[:, 2], -b[:, 1]], axis=1)


def _read_relations(truth_px: np.ndarray, found_px: np.ndarray, pairs) -> tuple[int, int]:
    """(kept, total): front-view relations among the drawn boxes whose blocks were all found that also hold
    among the matching detections (the reader's share of the drawing's relations)."""
    from stackitup_drake.metrics import centred_front_view
    from stackitup_drake.relations import front_view_relations

    if len(truth_px) == 0:
        return 0, 0
    to_found = dict(pairs)
    truth = front_view_relations(centred_front_view(_front_view(truth_px)))
    found = front_view_relations(centred_front_view(_front_view(found_px))) if len(found_px) else set()
    total = len(truth)
    kept = sum(
        all(a == "table" or a in to_found for a in args)
        and (name, tuple(a if a == "table" else to_found[a] for a in args)) in found
        for name, args in truth
    )
    return kept, total


def _ideal_typed(entry: dict, library: BlockLibrary) -> int:
    """How many of an ink-only sketch's boxes the reader's shape fit types right from the exact intended
    sizes (all of them for a labelled sketch): below n_true where the library cannot be told apart by shape."""
    from stackitup_drake.sketch.block_types import fit_types

    if entry["labelled"]:
        return len(entry["boxes_m"])
    sizes = np.array([[b[3] - b[1], b[4] - b[2]] for b in entry["boxes_m"]], float)
    fit = fit_types(sizes, library)
    return sum(t == b[0] for t, b in zip(fit.types, entry["boxes_m"]))


def _short_traceback(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if "stackitup_drake" in f.filename] or frames
    where = f"{Path(ours[-1].filename).name}:{ours[-1].lineno} {ours[-1].name}" if ours else "?"
    return f"{type(exc).__name__}: {str(exc)[:300]} (at {where})"


def score_sketch(entry: dict, folder: str, library_dict: dict, parse_only: bool, candidates: int | None,
                 seed: int, strict: bool) -> dict:
    """Run the pipeline on one manifest entry; its record (scores, outcome, problems)."""
    from stackitup_drake import api
    from stackitup_drake.errors import StackitupError

    library = BlockLibrary.from_dict(library_dict, source=entry["library_file"])
    path = Path(folder) / entry["file"]
    truth = np.array([b[1:] for b in entry["drawn_px"]], float)
    rec: dict[str, Any] = {
        "file": entry["file"], "style": entry["bench_style"], "paper": entry["paper"], "library": entry["library"],
        "source": entry["source"], "hidden_needed": entry["note"] == "hidden", "labelled": entry["labelled"],
        "n_true": len(truth), "n_found": 0, "n_matched": 0, "n_typed": 0, "rel_kept": 0, "rel_total": 0,
        "n_ideal_typed": _ideal_typed(entry, library), "outcome": "ok", "stage": "", "message": "", "problems": [],
        "resemblance_drawn": 0.0, "resemblance_intended": 0.0, "stability": 0.0, "strict_stability": None,
        "hidden_blocks": 0, "seconds_parse": 0.0, "seconds_build": 0.0, "seconds_strict": 0.0,
        "page": entry.get("extras", {}).get("page_px"), "extras": entry.get("extras", {}),
    }
    t0 = time.perf_counter()
    try:
        parsed = api.parse(path, library)
    except StackitupError as exc:
        rec.update(outcome="refused", stage="parse", message=str(exc).replace(str(path), "<sketch>"))
        return rec
    except Exception as exc:  # noqa: BLE001 (a traceback is what this benchmark counts)
        rec.update(outcome="traceback", stage="parse", message=_short_traceback(exc))
        return rec
    finally:
        rec["seconds_parse"] = round(time.perf_counter() - t0, 3)
    sketch = parsed.sketch
    found = sketch.boxes_px()
    pairs = _match(truth, found)
    rec.update(n_found=len(found), n_matched=len(pairs))
    rec["rel_kept"], rec["rel_total"] = _read_relations(truth, found, pairs)
    for r, c in pairs:
        if sketch.boxes[c].type == entry["drawn_px"][r][0]:
            rec["n_typed"] += 1
        else:
            rec["problems"].append(f"typed {sketch.boxes[c].type} ({sketch.boxes[c].confidence:.2f}), "
                                   f"drawn {entry['drawn_px'][r][0]}")
    matched_t, matched_f = {r for r, _ in pairs}, {c for _, c in pairs}
    for r in sorted(set(range(len(truth))) - matched_t):
        w, h = truth[r, 2] - truth[r, 0], truth[r, 3] - truth[r, 1]
        rec["problems"].append(f"missed {entry['drawn_px'][r][0]} ({w:.0f} x {h:.0f} px)")
    for c in sorted(set(range(len(found))) - matched_f):
        b = found[c]
        rec["problems"].append(f"extra box ({b[2] - b[0]:.0f} x {b[3] - b[1]:.0f} px)")
    if parse_only:
        return rec

    from stackitup_drake.design.evaluate import sketch_resemblance
    from stackitup_drake.metrics import resemblance
    from stackitup_drake.stability import sim as sim_module

    t1 = time.perf_counter()
    try:
        kwargs = {"seed": seed} | ({"candidates": candidates} if candidates else {})
        result = api.build(path, library, **kwargs)
    except StackitupError as exc:
        rec.update(outcome="refused", stage="build", message=str(exc).replace(str(path), "<sketch>"))
        return rec
    except Exception as exc:  # noqa: BLE001
        rec.update(outcome="traceback", stage="build", message=_short_traceback(exc))
        return rec
    finally:
        rec["seconds_build"] = round(time.perf_counter() - t1, 3)
    try:
        rec["resemblance_drawn"] = float(resemblance(result.sketch.boxes_m(), [b.id for b in result.sketch.boxes],
                                                     result.structure))
        rec["resemblance_intended"] = float(sketch_resemblance(entry, result))
        rec["stability"] = float(result.sim.stability)
        rec["hidden_blocks"] = int(result.hidden_count)
        rec["n_blocks"] = len(result.structure)
        rec["iterations"] = len(result.run.iterations)
        rec["robot_order"] = result.order is not None
        rec["order_problem"] = result.order_problem
        build = Path(folder) / "builds" / Path(entry["file"]).stem  # for benchmarks/execute_synthetic.py --builds
        build.mkdir(parents=True, exist_ok=True)
        (build / "structure.json").write_text(json.dumps(result.to_json()))
        check = getattr(sim_module, "strict_check", None)
        if getattr(result.sim, "strict", False):  # the build's final verdict is already the strict check's
            rec["strict_stability"] = float(result.sim.stability)
        elif strict and check is not None:
            t2 = time.perf_counter()
            rec["strict_stability"] = float(check(result.structure, library).stability)
            rec["seconds_strict"] = round(time.perf_counter() - t2, 3)
    except Exception as exc:  # noqa: BLE001 (scoring a result is part of the pipeline's contract too)
        rec.update(outcome="traceback", stage="score", message=_short_traceback(exc))
    return rec


def _init_worker() -> None:
    import torch

    torch.set_num_threads(1)


def _run(fn, jobs: list[tuple], workers: int, label: str) -> list:
    """fn(*job) for every job, in ``workers`` processes (in this one when workers <= 1), in job order."""
    out: list = [None] * len(jobs)
    started = time.perf_counter()
    if workers <= 1:
        _init_worker()
        for k, job in enumerate(jobs):
            out[k] = fn(*job)
            print(f"\r{label}: {k + 1}/{len(jobs)} ({time.perf_counter() - started:.0f} s)", end="", flush=True)
    else:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker) as pool:
            futures = {pool.submit(fn, *job): k for k, job in enumerate(jobs)}
            for done, fut in enumerate(as_completed(futures), 1):
                k = futures[fut]
                try:
                    out[k] = fut.result()
                except Exception as exc:  # noqa: BLE001 (a worker that died: its job is a crash)
                    out[k] = exc
                print(f"\r{label}: {done}/{len(jobs)} ({time.perf_counter() - started:.0f} s)", end="", flush=True)
    print()
    return out


# ----------------------------------------------------------------------------------------------- report


def _pct(a: float, b: float) -> str:
    return f"{100 * a / b:5.1f}" if b else "    -"


def _mean(values: list[float]) -> str:
    return f"{100 * float(np.mean(values)):5.1f}" if values else "    -"


COLUMNS = ("group", "n", "tb", "ref", "recall", "prec", "type lab", "type ink", "ink ideal", "read rel", "res drawn",
           "res int", "stab", "strict", "stood", "build s")


def summary_row(name: str, recs: list[dict], parse_only: bool) -> list[str]:
    nt, nf, nm = (sum(r[k] for r in recs) for k in ("n_true", "n_found", "n_matched"))
    lab, ink = [r for r in recs if r["labelled"]], [r for r in recs if not r["labelled"]]
    row = [name, str(len(recs)), str(sum(r["outcome"] == "traceback" for r in recs)),
           str(sum(r["outcome"] == "refused" for r in recs)), _pct(nm, nt), _pct(nm, nf),
           _pct(sum(r["n_typed"] for r in lab), sum(r["n_matched"] for r in lab)),
           _pct(sum(r["n_typed"] for r in ink), sum(r["n_matched"] for r in ink)),
           _pct(sum(r["n_ideal_typed"] for r in ink), sum(r["n_true"] for r in ink)),
           _pct(sum(r["rel_kept"] for r in recs), sum(r["rel_total"] for r in recs))]
    if parse_only:
        return row + ["    -"] * 6
    strict = [r["strict_stability"] if r["strict_stability"] is not None else 0.0 for r in recs]
    has_strict = any(r["strict_stability"] is not None for r in recs)
    stood = [float((r["strict_stability"] if has_strict else r["stability"]) or 0.0) >= 1.0 for r in recs]
    built = [r["seconds_build"] for r in recs if r["seconds_build"]]
    return row + [_mean([r["resemblance_drawn"] for r in recs]), _mean([r["resemblance_intended"] for r in recs]),
                  _mean([r["stability"] for r in recs]), _mean(strict) if has_strict else "    -",
                  _mean(stood), f"{np.median(built):5.1f}" if built else "    -"]


def groupings(recs: list[dict]) -> dict[str, dict[str, list[dict]]]:
    by: dict[str, dict[str, list[dict]]] = {}
    for key, title in (("style", "style"), ("source", "structure"), ("paper", "paper"), ("library", "library")):
        groups: dict[str, list[dict]] = defaultdict(list)
        for r in recs:
            groups[r[key]].append(r)
        by[title] = dict(sorted(groups.items()))
    by["hidden supports"] = {"not needed": [r for r in recs if not r["hidden_needed"]],
                             "needed": [r for r in recs if r["hidden_needed"]]}
    by["page"] = {f"{lo}-{hi} px": [r for r in recs if r["page"] and lo <= r["page"] < hi]
                  for lo, hi in ((300, 600), (600, 1200), (1200, 2400), (2400, 4001))}
    return by


def tables(recs: list[dict], parse_only: bool) -> tuple[str, str]:
    """The report as fixed-width text and as Markdown."""
    text, md = [], []
    widths = [14, 3, 3, 3, 6, 6, 8, 8, 9, 8, 9, 7, 6, 6, 5, 7]
    for title, groups in groupings(recs).items():
        rows = [summary_row(name, g, parse_only) for name, g in groups.items() if g]
        rows.append(summary_row("all", recs, parse_only))
        head = [title if c == "group" else c for c in COLUMNS]
        text.append("  ".join(h.rjust(w) if i else h.ljust(w) for i, (h, w) in enumerate(zip(head, widths))))
        text += ["  ".join(v.rjust(w) if i else v.ljust(w) for i, (v, w) in enumerate(zip(row, widths))) for row in rows]
        text.append("")
        md.append("| " + " | ".join(head) + " |")
        md.append("|" + "---|" * len(head))
        md += ["| " + " | ".join(v.strip() for v in row) + " |" for row in rows]
        md.append("")
    return "\n".join(text), "\n".join(md)


def failure_classes(recs: list[dict]) -> list[tuple[str, int, list[str]]]:
    """Refusals and tracebacks by message (numbers and names masked), and detection problems by kind."""
    def mask(msg: str) -> str:
        msg = re.sub(r"#[0-9a-f]{6}", "#colour", msg)
        msg = re.sub(r"\b(box|block|blocks|boxes) [\d, ]+", r"\1 N", msg)
        return re.sub(r"\d+(\.\d+)?", "N", msg)[:200]

    classes: dict[str, list[str]] = defaultdict(list)
    for r in recs:
        if r["outcome"] != "ok":
            classes[f"{r['outcome']} ({r['stage']}): {mask(r['message'])}"].append(r["file"])
        kinds = Counter(p.split(" ")[0] for p in r["problems"])
        for kind, count in kinds.items():
            classes[{"missed": "missed boxes", "extra": "extra boxes", "typed": "wrong types"}.get(kind, kind)
                    + f" [{r['style']}]"].append(f"{r['file']} x{count}")
    return sorted(((k, len(v), v) for k, v in classes.items()), key=lambda c: -c[1])


def robot_orders(recs: list[dict]) -> str:
    """How many stable builds have an assembly order for the robot (robot/order.py: every prefix stands,
    every block graspable), by whether the sketch needs hidden supports; why the others have none: a block
    the Franka Hand cannot grasp (the random libraries' sides reach 30 cm; the hand opens 8 cm), or another
    reason, listed."""
    from stackitup_drake.robot.order import NO_GRASP

    lines = ["robot assembly order (builds that stand by the strict check; structure.json under OUT/builds):"]
    for name, group in (("hidden supports needed", True), ("not needed", False)):
        stood = [r for r in recs if r["hidden_needed"] == group and (r["strict_stability"] or 0.0) >= 1.0]
        without = [r for r in stood if not r.get("robot_order")]
        ungraspable = [r for r in without if NO_GRASP in (r.get("order_problem") or "")]
        lines.append(f"  {name}: {len(stood) - len(without)} of {len(stood)} have one; of the "
                     f"{len(without)} without, {len(ungraspable)} have a block no top-down grasp fits")
        lines += [f"    {r['file']}: {r.get('order_problem')}" for r in without if r not in ungraspable]
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------------- main


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=60, help="number of sketches")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--styles", nargs="+", default=list(STYLES), choices=list(STYLES), metavar="STYLE",
                    help=f"benchmark styles (default: all): {', '.join(STYLES)}")
    ap.add_argument("--sources", nargs="+", default=SOURCES, choices=SOURCES, metavar="SOURCE",
                    help=f"structure sources (default: all): {', '.join(SOURCES)}")
    ap.add_argument("--libraries", type=int, help="number of random libraries (default: n / 5, at least 3)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--parse-only", action="store_true", help="read the sketches only: detection scores")
    ap.add_argument("--candidates", type=int, help="K candidates per grounding (default: the pipeline's)")
    ap.add_argument("--no-strict", action="store_true", help="skip the strict stability re-check")
    ap.add_argument("--reuse", action="store_true",
                    help="score the sketches OUT already holds (its manifest.json and libraries) instead of drawing "
                         "them again: two versions of the code on the same images")
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error("--n must be at least 1")

    out: Path = args.out
    started = time.perf_counter()
    if args.reuse:
        if not (out / "manifest.json").is_file():
            ap.error(f"--reuse: {out / 'manifest.json'} does not exist")
        manifest: list[dict] = json.loads((out / "manifest.json").read_text())
        by_name = {p.stem: json.loads(p.read_text()) for p in (out / "libraries").glob("*.json")}
        n_libraries = len(by_name)
        args.n = len(manifest)
    else:
        (out / "libraries").mkdir(parents=True, exist_ok=True)
        n_libraries = args.libraries or max(3, math.ceil(args.n / 5))
        libraries = libraries_for(args.seed, n_libraries)
        for lib in libraries:
            (out / "libraries" / f"{lib.name}.json").write_text(json.dumps(lib.to_dict(), indent=1))
        jobs = plan(args.n, args.seed, args.styles, args.sources, n_libraries)
        made = _run(make_sketch, [(job, libraries[job["library"]], out) for job in jobs], args.workers, "drawing")
        broken = [(job, m) for job, m in zip(jobs, made) if isinstance(m, BaseException)]
        if broken:
            raise RuntimeError(f"{len(broken)} sketches could not be drawn, e.g. {broken[0][0]}: {broken[0][1]!r}")
        manifest = made
        (out / "manifest.json").write_text(json.dumps(manifest, indent=1))
        by_name = {lib.name: lib.to_dict() for lib in libraries}
    strict = not args.no_strict
    score_jobs = [(e, str(out), by_name[e["library"]], args.parse_only, args.candidates, args.seed, strict)
                  for e in manifest]
    recs = _run(score_sketch, score_jobs, args.workers, "parsing" if args.parse_only else "building")
    for k, rec in enumerate(recs):
        if isinstance(rec, BaseException):  # the worker process died
            e = manifest[k]
            recs[k] = {"file": e["file"], "style": e["bench_style"], "paper": e["paper"], "library": e["library"],
                       "source": e["source"], "hidden_needed": e["note"] == "hidden", "labelled": e["labelled"],
                       "n_true": len(e["drawn_px"]), "n_found": 0, "n_matched": 0, "n_typed": 0, "rel_kept": 0,
                       "n_ideal_typed": len(e["drawn_px"]),
                       "rel_total": 0, "outcome": "traceback", "stage": "worker", "message": repr(rec),
                       "problems": [], "resemblance_drawn": 0.0, "resemblance_intended": 0.0, "stability": 0.0,
                       "strict_stability": None, "hidden_blocks": 0, "seconds_parse": 0.0, "seconds_build": 0.0,
                       "seconds_strict": 0.0, "page": e.get("extras", {}).get("page_px"), "extras": {}}
    wall = time.perf_counter() - started

    text, md = tables(recs, args.parse_only)
    classes = failure_classes(recs)
    has_strict = any(r["strict_stability"] is not None for r in recs)
    print(f"\n{args.n} fresh sketches, seed {args.seed}, {n_libraries} libraries, "
          f"{'parse only' if args.parse_only else 'build'}; {wall:.0f} s with {args.workers} workers")
    print("tb: tracebacks, ref: refusals; recall / precision / types: detections at IoU >= 0.5 against the drawn"
          " boxes; ink ideal: the reader's shape fit on the exact boxes (what ink-only can reach); read rel: the drawing's relations kept by the reader; res drawn / res int: resemblance to the"
          " relations as drawn / intended; stab: simulation stability; strict: the strict re-check"
          f"{'' if has_strict else ' (not run)'}; stood: share of sketches whose result stands entirely; all %,"
          " refusals and tracebacks scored 0.\n")
    print(text)
    print("failure classes (count, examples):")
    for name, count, files in classes[:40]:
        print(f"  {count:3d}  {name}: {', '.join(files[:4])}")
    if not args.parse_only:
        print("\n" + robot_orders(recs))
    report = {
        "command": " ".join(["python", "benchmarks/generalisation.py", *(argv if argv is not None else sys.argv[1:])]),
        "n": args.n, "seed": args.seed, "libraries": n_libraries, "parse_only": args.parse_only,
        "candidates": args.candidates, "strict": has_strict, "seconds": round(wall, 1),
        "tracebacks": sum(r["outcome"] == "traceback" for r in recs),
        "refusals": sum(r["outcome"] == "refused" for r in recs),
        "groups": {title: {name: dict(zip(COLUMNS, summary_row(name, g, args.parse_only))) for name, g in
                           groups.items() if g} for title, groups in groupings(recs).items()},
        "all": dict(zip(COLUMNS, summary_row("all", recs, args.parse_only))),
        "failure_classes": [{"class": n, "count": c, "examples": f[:10]} for n, c, f in classes],
        "sketches": recs,
    }
    (out / "report.json").write_text(json.dumps(report, indent=1))
    (out / "report.md").write_text(md if args.parse_only else f"{md}\n```\n{robot_orders(recs)}\n```\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
