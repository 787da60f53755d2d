"""Build speed: what a user waits for, from a sketch to a checked, stable structure (issue 25).

    python benchmarks/build_speed.py [--n 40] [--large 3] [--seed 0] [--out out/build_speed]
        [--tree /tmp/speed_base ...] [--no-cold] [--no-warm] [--warm-n N] [--repeats 5]
    python benchmarks/build_speed.py --n 8 --large 0 --warm-n 4   # quick mode: 10-15 minutes on 2 busy cores

Sketches: fresh ones, drawn once into OUT/sketches with the project's own material (synth/fresh.py's
``fresh_structure``, half generator structures and half landmark designs, some needing hidden supports;
synth/sketches.py's ``render_sketch`` in its four original styles and three papers) for the shipped block
library: ``--n`` of 2-12 drawn blocks and ``--large`` of 20-40 (generator structures). The shipped example
is built too, first (the warm process's warm-up).

Each checkout (this one, and every ``--tree DIR``, e.g. a ``git worktree`` of the main branch) is measured on
the same sketches, interleaved sketch by sketch so that the machine's load falls on all of them alike:

- imports: ``python -c 'import stackitup_drake.cli'`` and ``stackitup --help``, ``--repeats`` times each;
- cold: the whole ``stackitup build SKETCH --out DIR`` process (the console script, the checkout first on
  PYTHONPATH), wall time from start to exit;
- warm: one process per checkout (this script with ``--worker``, started one after the other and then kept
  side by side, asked for one sketch at a time) that imports the pipeline, loads every relation model
  (``api.Session`` where the checkout has one, else one shared ``RelationModels``), builds the shipped
  example first and then every sketch (the first ``--warm-n``): ``build`` (the time a notebook waits for the result)
  and ``write`` (every output, as the CLI writes them), each split into stages by timers put around the
  pipeline's functions (STAGES; a name a checkout lacks is skipped): parse, grounding (sampling, refinement,
  the candidates' LP judging and relation checks), the hidden-support search, the strict simulation, the
  assembly order, and each output.

Results must not depend on the checkout or on warm versus cold: every build's structure.json is compared
(the report counts the differences). The machine's load is measured from /proc/stat: the CPU time the rest
of the machine used while this ran, in cores. Written: OUT/report.json (every measurement) and OUT/report.md.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

REPO = Path(__file__).resolve().parents[1]
SMALL = (2, 12)  # drawn blocks of the ordinary sketches
LARGE = (20, 40)  # ... of the large ones
# (module, attribute, stage): timers around these while a warm build runs. Names a checkout lacks are skipped.
STAGES = [
    ("stackitup_drake.sketch.reader", "read_sketch", "parse"),
    ("stackitup_drake.design.pipeline", "graph_from_sketch", "relation graph"),
    ("stackitup_drake.grounding.ground", "sample_poses", "sampling"),
    ("stackitup_drake.grounding.ground", "refine", "refinement"),
    ("stackitup_drake.grounding.ground", "lp_stability", "judging candidates (LP)"),
    ("stackitup_drake.grounding.ground", "relation_satisfaction", "relation checks"),
    ("stackitup_drake.design.loop", "lp_stability", "fast judge (LP)"),
    ("stackitup_drake.design.loop", "backward_step", "hidden-support search"),
    ("stackitup_drake.design.loop", "strict_check", "simulation (strict check)"),
    ("stackitup_drake.design.pipeline", "strict_check", "simulation (strict check)"),
    ("stackitup_drake.stability.sim", "strict_check", "simulation (strict check)"),
    ("stackitup_drake.design.pipeline", "robot_order", "assembly order"),
    ("stackitup_drake.design.pipeline", "detections_image", "detections.png"),
    ("stackitup_drake.design.pipeline", "beside_sketch", "front_view.png"),
    ("stackitup_drake.design.pipeline", "iso_view", "view3d.png"),
    ("stackitup_drake.design.pipeline", "simulate", "view3d.html"),
    ("stackitup_drake.design.pipeline", "replay_html", "view3d.html"),
    ("stackitup_drake.design.pipeline", "write_png", "png encoding"),
    ("stackitup_drake.relations.graph", "RelationGraph.write_svg", "graph.svg"),
    ("stackitup_drake.design.pipeline", "BuildResult.snaps", "iterations.json snaps"),
    ("stackitup_drake.design.pipeline", "write_json_atomic", "json files"),
]
BUILD_STAGES = ["parse", "relation graph", "sampling", "refinement", "judging candidates (LP)", "relation checks",
                "fast judge (LP)", "hidden-support search", "simulation (strict check)", "assembly order"]
WRITE_STAGES = ["detections.png", "front_view.png", "view3d.png", "view3d.html", "png encoding", "graph.svg",
                "iterations.json snaps", "json files"]


# ----------------------------------------------------------------------------------------------- sketches


def draw_sketches(n: int, n_large: int, seed: int, out: Path) -> list[dict[str, Any]]:
    """Draw the benchmark's sketches into ``out`` (seeded); their manifest entries."""
    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.synth.fresh import DESIGNS, fresh_structure
    from stackitup_drake.synth.sketches import PAPERS, STYLES, render_sketch, save_sketch

    library = BlockLibrary.default()
    rng = np.random.default_rng([seed, 25])
    designs = list(DESIGNS)
    entries: list[dict[str, Any]] = []
    wanted = [("small", k) for k in range(n)] + [("large", k) for k in range(n_large)]
    for size, k in wanted:
        lo, hi = SMALL if size == "small" else LARGE
        for _attempt in range(200):
            source = "generator" if size == "large" or k % 2 == 0 else designs[int(rng.integers(len(designs)))]
            target = int(rng.integers(lo, hi + 1))
            try:
                fresh = fresh_structure(library, int(rng.integers(1 << 31)), source, n_blocks=target)
            except RuntimeError:
                continue
            if lo <= len(fresh.boxes_m) <= hi:
                break
        else:
            raise RuntimeError(f"no {size} structure of {lo}-{hi} blocks after 200 tries")
        style, paper = STYLES[len(entries) % len(STYLES)], PAPERS[int(rng.integers(len(PAPERS)))]
        sketch_seed = int(rng.integers(1 << 31))
        rendered = render_sketch(fresh.boxes_m, library, style=style, seed=sketch_seed, paper=paper)
        name = f"{len(entries):03d}-{size}-{fresh.source}-{len(fresh.boxes_m)}-{style}.jpg"
        save_sketch(rendered, out / name)
        entries.append({"file": name, "size": size, "blocks": len(fresh.boxes_m), "source": fresh.source,
                        "style": style, "paper": paper, "hidden_needed": fresh.hidden_needed})
    (out / "manifest.json").write_text(json.dumps(entries, indent=1) + "\n")
    return entries


# ----------------------------------------------------------------------------------------------- machine load


class Load:
    """The CPU time the rest of the machine uses while this runs: /proc/stat's busy time less this process's
    and its children's, in cores."""

    def __init__(self) -> None:
        self.start = self._sample()

    @staticmethod
    def _sample() -> tuple[float, float, float]:
        with open("/proc/stat") as f:
            fields = [float(v) for v in f.readline().split()[1:]]
        tick = os.sysconf("SC_CLK_TCK")
        busy = (sum(fields) - fields[3] - fields[4]) / tick  # all but idle and iowait
        own = resource.getrusage(resource.RUSAGE_SELF)
        kids = resource.getrusage(resource.RUSAGE_CHILDREN)
        return time.perf_counter(), busy, own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime

    def others_cores(self) -> float:
        t, busy, ours = self._sample()
        t0, busy0, ours0 = self.start
        return max(0.0, (busy - busy0) - (ours - ours0)) / max(t - t0, 1e-9)


# ----------------------------------------------------------------------------------------------- checkouts


def tree_env(tree: Path) -> dict[str, str]:
    """The environment that makes a process import ``tree``'s stackitup_drake (first on PYTHONPATH)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(tree), *filter(None, [env.get("PYTHONPATH")])])
    env.pop("OMP_NUM_THREADS", None)  # the CLI's default torch threads (defaults.SAMPLING_THREADS)
    return env


def stackitup_cmd() -> list[str]:
    """The ``stackitup`` console script of this interpreter's environment (what a user runs)."""
    script = Path(sys.executable).with_name("stackitup")
    if script.exists():
        return [sys.executable, str(script)]
    return [sys.executable, "-c", "import sys; from stackitup_drake.cli import main; sys.exit(main())"]


def timed_process(cmd: list[str], tree: Path, cwd: Path) -> tuple[float, int, str]:
    start = time.perf_counter()
    proc = subprocess.run(cmd, env=tree_env(tree), cwd=cwd, capture_output=True, text=True)
    return time.perf_counter() - start, proc.returncode, proc.stderr


def structure_digest(path: Path) -> str | None:
    """A digest of structure.json (its "sketch" path as the file's name: the shipped example lies in each
    checkout), or None where there is none."""
    if not path.exists():
        return None
    doc = json.loads(path.read_text())
    doc["sketch"] = Path(doc["sketch"]).name
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:16]


def cold_build(tree: Path, sketch: Path | None, out: Path) -> dict[str, Any]:
    out.parent.mkdir(parents=True, exist_ok=True)
    args = ["build", *([str(sketch)] if sketch is not None else []), "--out", str(out)]
    seconds, rc, stderr = timed_process([*stackitup_cmd(), *args], tree, out.parent)
    last = [ln for ln in (stderr or "").splitlines() if ln.strip()][-1:] if rc else []
    return {"seconds": round(seconds, 3), "rc": rc, "digest": structure_digest(out / "structure.json"),
            "error": last[0] if last else ""}


def import_times(trees: list[Path], repeats: int, work: Path) -> dict[str, dict[str, list[float]]]:
    out: dict[str, dict[str, list[float]]] = {str(t): {"import cli": [], "stackitup --help": []} for t in trees}
    for _ in range(repeats):
        for tree in trees:
            s, _, _ = timed_process([sys.executable, "-c", "import stackitup_drake.cli"], tree, work)
            out[str(tree)]["import cli"].append(round(s, 3))
            s, _, _ = timed_process([*stackitup_cmd(), "--help"], tree, work)
            out[str(tree)]["stackitup --help"].append(round(s, 3))
    return out


# ----------------------------------------------------------------------------------------------- warm worker


class StageTimers:
    """Wall-time accumulators around named functions (STAGES), installed for the life of the process."""

    def __init__(self, specs: list[tuple[str, str, str]]):
        self.seconds: dict[str, float] = {}
        self.installed: list[str] = []
        self._depth: dict[str, int] = {}
        for module_name, attr, stage in specs:
            try:
                owner = importlib.import_module(module_name)
                *path, name = attr.split(".")
                for part in path:
                    owner = getattr(owner, part)
                original = getattr(owner, name)
            except (ImportError, AttributeError):
                continue
            setattr(owner, name, self._timed(original, stage))
            self.installed.append(f"{module_name}.{attr}")

    def _timed(self, fn, stage: str):
        timers = self

        def timed(*args, **kwargs):
            depth = timers._depth.get(stage, 0)
            timers._depth[stage] = depth + 1
            start = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                timers._depth[stage] = depth
                if depth == 0:  # a stage inside itself counts once
                    timers.seconds[stage] = timers.seconds.get(stage, 0.0) + time.perf_counter() - start

        return timed

    def take(self) -> dict[str, float]:
        taken, self.seconds = {k: round(v, 4) for k, v in self.seconds.items()}, {}
        return taken


def worker(tree: Path, manifest: Path, out: Path, warm_n: int | None = None) -> None:
    """The warm process (run with ``tree`` first on PYTHONPATH): import, load every model, then build each
    sketch asked for on stdin (one JSON line per sketch: its index in ``manifest``, -1 for the shipped
    example) and answer one JSON line with its measurements (on the protocol's own copy of stdout; anything
    else the pipeline prints goes to stderr). Sketches from index ``warm_n`` on are skipped."""
    protocol = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    started = time.perf_counter()
    from stackitup_drake import api, defaults  # before torch: the package may set torch's OpenMP options

    import torch

    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.errors import StackitupError

    for module in ("stackitup_drake.design.pipeline", "stackitup_drake.diffusion.sampler",
                   "stackitup_drake.grounding.refine", "stackitup_drake.stability.sim",
                   "stackitup_drake.sketch.reader", "stackitup_drake.robot.order"):
        importlib.import_module(module)  # what a build needs, imported up front where the checkout is lazy
    torch.set_num_threads(defaults.SAMPLING_THREADS)  # as `stackitup build` does
    imported = time.perf_counter()
    located = Path(api.__file__).resolve()
    if tree.resolve() not in located.parents:
        raise SystemExit(f"worker for {tree} imported {located}")
    library = BlockLibrary.default()
    if hasattr(api, "Session"):
        build = api.Session(library).preload().build
    else:  # a checkout without the warm path: one shared set of models
        from stackitup_drake.diffusion.sampler import RelationModels

        models = RelationModels()
        for relation in models.available():
            models[relation]
        build = lambda path: api.build(path, library, models=models)  # noqa: E731
    loaded = time.perf_counter()
    timers = StageTimers(STAGES)
    entries = json.loads(manifest.read_text())

    def answer(doc: dict) -> None:
        protocol.write(json.dumps(doc) + "\n")
        protocol.flush()

    answer({"import_s": round(imported - started, 3), "models_s": round(loaded - imported, 3),
            "timers": timers.installed})
    for line in sys.stdin:
        k = json.loads(line)["k"]
        entry = {"file": None, "size": "example"} if k < 0 else entries[k]
        path = None if entry["file"] is None else manifest.parent / entry["file"]
        rec: dict[str, Any] = {"file": entry["file"], "size": entry["size"], "load": os.getloadavg()[0]}
        if warm_n is not None and k >= warm_n:
            answer({**rec, "outcome": "skipped", "build_s": 0.0})
            continue
        t0 = time.perf_counter()
        try:
            result = build(path)
        except StackitupError as exc:
            rec.update(outcome="refused", error=str(exc)[:200], build_s=round(time.perf_counter() - t0, 3))
            timers.take()
            answer(rec)
            continue
        rec["build_s"] = round(time.perf_counter() - t0, 3)
        rec["build_stages"] = timers.take()
        folder = out / ("example" if k < 0 else f"{k:03d}")
        t1 = time.perf_counter()
        result.write(folder)
        rec["write_s"] = round(time.perf_counter() - t1, 3)
        rec["write_stages"] = timers.take()
        rec.update(outcome="ok", digest=structure_digest(folder / "structure.json"), blocks=len(result.structure),
                   hidden=result.hidden_count, iterations=len(result.run.iterations), stable=bool(result.sim.stable))
        answer(rec)


class WarmProcess:
    """A warm worker process for one checkout, asked for one sketch at a time."""

    def __init__(self, tree: Path, manifest: Path, work: Path, warm_n: int | None = None):
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", str(tree), "--manifest", str(manifest),
               "--out", str(work / "builds"), *(["--warm-n", str(warm_n)] if warm_n is not None else [])]
        self.tree = tree
        self.proc = subprocess.Popen(cmd, env=tree_env(tree), cwd=work, stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)
        self.summary = self._answer()
        self.summary.update(tree=str(tree), records=[])

    def _answer(self) -> dict[str, Any]:
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"the warm worker for {self.tree} failed ({self.proc.wait()})")
        return json.loads(line)

    def build(self, k: int) -> dict[str, Any]:
        self.proc.stdin.write(json.dumps({"k": k}) + "\n")
        self.proc.stdin.flush()
        rec = self._answer()
        self.summary["records"].append(rec)
        return rec

    def close(self) -> dict[str, Any]:
        self.proc.stdin.close()
        self.proc.wait()
        return self.summary


def interleaved(trees: list[Path], n: int, run) -> list[dict[str, Any]]:
    """``run(tree, k)`` for k = -1 (the shipped example), 0 .. n-1 and every tree, the trees' order
    alternating from sketch to sketch; one record per sketch, by tree."""
    records = []
    for k in range(-1, n):
        order = trees if k % 2 else trees[::-1]
        records.append({str(tree): run(tree, k) for tree in order})
    return records


# ----------------------------------------------------------------------------------------------- report


def stats(values: list[float]) -> dict[str, float]:
    if not values:
        return {}
    v = np.asarray(values, float)
    return {"n": len(v), "median": round(float(np.median(v)), 2), "p95": round(float(np.percentile(v, 95)), 2),
            "max": round(float(v.max()), 2)}


def _fmt(s: dict[str, float]) -> str:
    return f"{s['median']:.2f} / {s['p95']:.2f} / {s['max']:.2f} (n {s['n']})" if s else "-"


def report(data: dict[str, Any]) -> str:
    names = data["trees"]
    short = {t: Path(t).name or t for t in names}
    lines = [f"Machine: {data['machine']}; the rest of the machine used {data['others_cores']:.2f} cores on "
             f"average while this ran. Sketches: {data['sketches']}.", ""]
    lines += ["| what (s): median / p95 / max | " + " | ".join(short[t] for t in names) + " |",
              "|---|" + "---|" * len(names)]
    rows: list[tuple[str, Any]] = []
    imports = data.get("imports", {})
    for what in ("import cli", "stackitup --help"):
        if imports:
            rows.append((f"`{what}`", {t: stats(imports[t][what]) for t in names}))
    for size in ("example", "small", "large"):
        label = {"example": "shipped example", "small": f"{SMALL[0]}-{SMALL[1]} blocks",
                 "large": f"{LARGE[0]}-{LARGE[1]} blocks"}[size]
        if data.get("cold"):
            rows.append((f"cold `stackitup build`, {label}", {t: stats(
                [c[t]["seconds"] for c in data["cold"] if c["size"] == size and c[t]["rc"] == 0]) for t in names}))
        if data.get("warm"):
            for key, what in (("build_s", "warm build"), ("write_s", "warm write")):
                rows.append((f"{what}, {label}", {t: stats(
                    [r[key] for r in data["warm"][t]["records"] if r["size"] == size and r["outcome"] == "ok"])
                    for t in names}))
    for label, per_tree in rows:
        if any(per_tree.values()):
            lines.append(f"| {label} | " + " | ".join(_fmt(per_tree[t]) for t in names) + " |")
    if data.get("warm"):
        lines += ["", f"Warm process: import and model loading (s): " + "; ".join(
            f"{short[t]} {data['warm'][t]['import_s']:.2f} + {data['warm'][t]['models_s']:.2f}" for t in names), "",
            f"Stages of the warm builds of {SMALL[0]}-{SMALL[1]} blocks, mean s per sketch (share of the build "
            "or write):", "", "| stage | " + " | ".join(short[t] for t in names) + " |", "|---|" + "---|" * len(names)]
        for key, stages in (("build", BUILD_STAGES), ("write", WRITE_STAGES)):
            for stage in stages:
                cells = []
                for t in names:
                    recs = [r for r in data["warm"][t]["records"] if r["size"] == "small" and r["outcome"] == "ok"]
                    total = np.mean([r[f"{key}_s"] for r in recs]) if recs else 0.0
                    mean = np.mean([r[f"{key}_stages"].get(stage, 0.0) for r in recs]) if recs else 0.0
                    cells.append(f"{mean:.3f} ({100 * mean / max(total, 1e-9):.0f} %)")
                lines.append(f"| {key}: {stage} | " + " | ".join(cells) + " |")
    lines += ["", "Results: " + "; ".join(f"{k}: {v}" for k, v in data["agreement"].items())]
    return "\n".join(lines)


def agreement(data: dict[str, Any]) -> dict[str, str]:
    """How many builds gave the same structure.json: across checkouts (cold), and warm against cold."""
    names = data["trees"]
    out: dict[str, str] = {}
    cold = data.get("cold", [])
    built = [c for c in cold if all(c[t]["rc"] == 0 for t in names)]
    if len(names) > 1 and built:
        same = sum(len({c[t]["digest"] for t in names}) == 1 for c in built)
        out["cold, every checkout the same structure.json"] = f"{same} of {len(built)}"
    if cold and data.get("warm"):
        for t in names:
            warm = {r["file"]: r.get("digest") for r in data["warm"][t]["records"] if r["outcome"] != "skipped"}
            same = sum(warm[c["file"]] == c[t]["digest"] for c in cold if c["file"] in warm)
            out[f"{Path(t).name}: warm = cold"] = f"{same} of {len(warm)}"
    for t in names:
        refused = sum(c[t]["rc"] != 0 for c in cold)
        if refused:
            out[f"{Path(t).name}: cold builds that failed"] = str(refused)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=40, help=f"sketches of {SMALL[0]}-{SMALL[1]} blocks (default 40)")
    ap.add_argument("--large", type=int, default=3, help=f"sketches of {LARGE[0]}-{LARGE[1]} blocks (default 3)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the sketches (the builds use seed 0)")
    ap.add_argument("--out", type=Path, default=Path("out/build_speed"))
    ap.add_argument("--tree", type=Path, action="append", default=[],
                    help="another checkout to measure beside this one (repeatable), e.g. a worktree of main")
    ap.add_argument("--no-cold", action="store_true", help="skip the cold processes")
    ap.add_argument("--no-warm", action="store_true", help="skip the warm process")
    ap.add_argument("--repeats", type=int, default=5, help="runs of each import measurement")
    ap.add_argument("--warm-n", type=int, default=None, metavar="N",
                    help="build only the example and the first N sketches warm (default: all)")
    ap.add_argument("--worker", type=Path, help=argparse.SUPPRESS)
    ap.add_argument("--manifest", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker is not None:
        worker(args.worker, args.manifest, args.out, args.warm_n)
        return 0

    out = args.out.resolve()
    trees = [*(t.resolve() for t in args.tree), REPO]
    sketches_dir = out / "sketches"
    sketches_dir.mkdir(parents=True, exist_ok=True)
    load = Load()
    entries = draw_sketches(args.n, args.large, args.seed, sketches_dir)
    print(f"drew {len(entries)} sketches into {sketches_dir}", file=sys.stderr)
    data: dict[str, Any] = {"trees": [str(t) for t in trees], "argv": sys.argv[1:],
                            "sketches": f"{args.n} of {SMALL[0]}-{SMALL[1]} blocks and {args.large} of "
                                        f"{LARGE[0]}-{LARGE[1]} (seed {args.seed}) and the shipped example",
                            "machine": f"{os.cpu_count()} CPU cores, {os.uname().machine}",
                            "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())}
    data["imports"] = import_times(trees, args.repeats, out)
    jobs = [{"file": None, "size": "example"}] + entries
    if not args.no_cold:
        def cold_one(tree: Path, k: int) -> dict[str, Any]:
            sketch = None if k < 0 else sketches_dir / entries[k]["file"]
            rec = cold_build(tree, sketch, out / "cold" / (tree.name or "tree") / ("example" if k < 0 else f"{k:03d}"))
            print(f"\rcold {k + 2}/{len(jobs)} {tree.name}: {rec['seconds']:.1f} s   ", end="", file=sys.stderr,
                  flush=True)
            return rec

        data["cold"] = [{"file": job["file"], "size": job["size"], **rec}
                        for job, rec in zip(jobs, interleaved(trees, len(entries), cold_one))]
        print(file=sys.stderr)
    if not args.no_warm:
        workers = {}
        for tree in trees:  # started one after the other: their imports and model loading are timed alone
            work = out / "warm" / (tree.name or "tree")
            work.mkdir(parents=True, exist_ok=True)
            workers[tree] = WarmProcess(tree, sketches_dir / "manifest.json", work, args.warm_n)

        def warm_one(tree: Path, k: int) -> dict[str, Any]:
            rec = workers[tree].build(k)
            print(f"\rwarm {k + 2}/{len(jobs)} {tree.name}: {rec['build_s']:.1f} s   ", end="", file=sys.stderr,
                  flush=True)
            return rec

        interleaved(trees, len(entries), warm_one)
        print(file=sys.stderr)
        data["warm"] = {str(tree): w.close() for tree, w in workers.items()}
    data["others_cores"] = round(load.others_cores(), 2)
    data["agreement"] = agreement(data)
    text = report(data)
    (out / "report.json").write_text(json.dumps(data, indent=1) + "\n")
    (out / "report.md").write_text(text + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
