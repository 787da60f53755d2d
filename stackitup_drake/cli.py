"""The ``stackitup`` command line: thin wrappers over :mod:`stackitup_drake.api`.

A user mistake (a bad file, an unreadable sketch) prints one line and exits with status 2; an
interrupted run exits with 130 and leaves no half-written output.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from stackitup_drake import __version__, defaults
from stackitup_drake.errors import StackitupError

EXIT_USER_ERROR = 2
EXIT_INTERRUPTED = 130
CALIBRATION_EXAMPLES = 500  # validation examples per relation for the sampling temperature


def _warn(command: str, warnings: list[str]) -> None:
    """One stderr line per warning: what the sketch reader was unsure of, and each optional output that
    could not be written (the result itself was)."""
    for warning in warnings:
        print(f"stackitup {command}: warning: {warning}", file=sys.stderr, flush=True)


def _cmd_parse(args: argparse.Namespace) -> int:
    from stackitup_drake import api

    result = api.parse(args.sketch, args.library)
    written = result.write(args.out)
    _warn(args.command, result.sketch.warnings + result.warnings)
    counts = result.graph.counts()
    n_patterns = sum(1 for r in result.graph.relations if r.is_pattern)
    print(f"{result.source}: {len(result.sketch.boxes)} blocks, scale {result.sketch.scale_m_per_px * 1000:.3f} mm/px")
    for b in result.sketch.boxes:
        x0, z0, x1, z1 = b.box_m
        print(f"  {b.id:3d} {b.type:<16s} confidence {b.confidence:.2f}  x {x0:+.3f}..{x1:+.3f} m  z {z0:.3f}..{z1:.3f} m")
    print(f"graph: {len(result.graph.relations)} relations ({n_patterns} stability pattern"
          f"{'' if n_patterns == 1 else 's'}): "
          + ", ".join(f"{k} {v}" for k, v in sorted(counts.items())))
    if result.graph.unsupported or result.graph.unmatched_units:
        print(f"needs hidden support: unsupported blocks {result.graph.unsupported}, "
              f"units matching no stability pattern {result.graph.unmatched_units}")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _cmd_check(args: argparse.Namespace) -> int:
    import json

    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.stability.check import check_structure

    library = BlockLibrary.resolve(args.library)
    method = "strict" if args.strict else "sim" if args.sim else "lp"
    print(json.dumps(check_structure(args.structure, library, method)))
    return 0


def _cmd_generate(args: argparse.Namespace) -> int:
    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.synth.datasets import build_datasets

    library = BlockLibrary.resolve(args.library)
    report = build_datasets(
        library, args.out, min_per_relation=args.min_per_relation, seed=args.seed, workers=args.workers,
        ray_address=args.ray_address, max_structures=args.max_structures,
    )
    rarest = sorted(report.counts.items(), key=lambda kv: kv[1])[:3]
    state = "interrupted; kept" if report.interrupted else "generated"
    print(f"{state} {report.structures} verified-stable structures in {report.seconds:.0f} s "
          f"({report.structures / max(report.seconds, 1e-9):.1f}/s); rarest relations: "
          + ", ".join(f"{n} {c}" for n, c in rarest))
    print(f"wrote {len(report.files)} relation datasets, structures.jsonl and manifest.json to {args.out}")
    return EXIT_INTERRUPTED if report.interrupted else 0


def _dataset_relations(datasets: Path, relations: list[str] | None) -> list[str]:
    """The relations asked for (default: every one with a dataset), each checked to have a dataset."""
    from stackitup_drake.relations import ALL_RELATIONS

    relations = relations or [r for r in ALL_RELATIONS if (datasets / f"{r}.npz").exists()]
    unknown = sorted(set(relations) - set(ALL_RELATIONS))
    if unknown:
        raise StackitupError(f"unknown relations: {', '.join(unknown)}")
    missing = [r for r in relations if not (datasets / f"{r}.npz").exists()]
    if not relations or missing:
        raise StackitupError(f"{datasets}: no dataset for {', '.join(missing) or 'any relation'}; "
                             f"run `stackitup generate --out {datasets}` first")
    return relations


def _calibrate(relations: list[str], datasets: Path, weights: Path, n: int, seed: int) -> None:
    """Pick and record each model's single-relation sampling temperature (diffusion/evaluate.py)."""
    from tqdm import tqdm

    from stackitup_drake.diffusion.evaluate import calibrate_temperature, record_temperatures
    from stackitup_drake.diffusion.sampler import RelationModels
    from stackitup_drake.synth.datasets import RelationDataset

    models = RelationModels(weights)
    absent = [r for r in relations if r not in models]
    if absent:
        raise StackitupError(f"{weights}: no trained model for {', '.join(absent)}")
    calibrated = {}
    for rel in tqdm(relations, desc="calibrating", unit="model"):
        calibrated[rel] = calibrate_temperature(models[rel], RelationDataset.load(datasets / f"{rel}.npz"), n, seed)
    path = record_temperatures(weights, calibrated)
    for rel, (temperature, rates) in calibrated.items():
        print(f"{rel}: temperature {temperature} (validation: "
              + ", ".join(f"{t} -> {r:.1%}" for t, r in rates.items()) + ")")
    print(f"recorded {len(calibrated)} temperatures in {path}")


def _cmd_calibrate(args: argparse.Namespace) -> int:
    from stackitup_drake.diffusion.sampler import default_weights_dir

    if args.n < 1:
        raise StackitupError("--n must be at least 1")
    relations = _dataset_relations(args.datasets, args.relations)
    _calibrate(relations, args.datasets, args.weights or default_weights_dir(), args.n, args.seed)
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    import time

    from stackitup_drake.diffusion.sampler import default_weights_dir
    from stackitup_drake.diffusion.train import TrainConfig, train_relations

    datasets = args.datasets
    relations = _dataset_relations(datasets, args.relations)
    if args.jobs < 1 or (args.steps is not None and args.steps < 1):
        raise StackitupError("--jobs and --steps must be at least 1")
    weights = args.out or default_weights_dir()
    cfg = TrainConfig(steps=args.steps, seed=args.seed, device=args.device, batch_size=args.batch_size)
    start = time.perf_counter()
    for k, summary in enumerate(train_relations(relations, datasets, weights, args.work_dir, cfg, args.jobs), 1):
        loss = "n/a" if summary["final_loss"] is None else f"{summary['final_loss']:.4f}"
        print(f"[{k}/{len(relations)}] {summary['relation']}: loss {loss} after {summary['steps']} steps "
              f"({summary['train_examples']} examples, {summary['seconds_this_run']:.0f} s)", flush=True)
    print(f"trained {len(relations)} models in {time.perf_counter() - start:.0f} s; weights in {weights}")
    if not args.no_calibrate:
        _calibrate(relations, datasets, weights, CALIBRATION_EXAMPLES, args.seed)
    return 0


def _cmd_ground(args: argparse.Namespace) -> int:
    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.diffusion.sampler import RelationModels
    from stackitup_drake.errors import StackitupError
    from stackitup_drake.grounding.ground import ground_graph
    from stackitup_drake.io import staged_output, write_json_atomic
    from stackitup_drake.relations import RelationGraph

    library = BlockLibrary.resolve(args.library)
    try:
        graph = RelationGraph.load(args.graph)
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise StackitupError(f"{args.graph}: not a relation graph file ({exc})") from None
    result = ground_graph(graph, library, RelationModels(args.weights), candidates=args.candidates, seed=args.seed)
    with staged_output(args.out) as stage:
        write_json_atomic(stage / "structure.json", result.structure.to_dict())
    stable = "stable" if result.stable else "NOT stable"
    print(f"{len(result.structure)} blocks: {result.satisfaction:.1%} of {len(graph.relations)} relations hold, "
          f"{stable} by the fast judge (best of {len(result.candidates)} candidates); wrote {args.out / 'structure.json'}")
    return 0


def _cmd_build(args: argparse.Namespace) -> int:
    from stackitup_drake import api

    result = api.Session(args.library, weights=args.weights).build(
        args.sketch, seed=args.seed, hidden_supports=not args.no_hidden_supports, candidates=args.candidates,
        max_iterations=args.max_iterations, progress=lambda msg: print(msg, file=sys.stderr, flush=True),
    )
    written = result.write(args.out, replay=not args.no_replay)
    _warn(args.command, result.sketch.warnings + result.design_warnings + result.warnings)
    state = "stable" if result.sim.stable else "NOT stable"
    print(f"{len(result.structure)} blocks ({result.hidden_count} hidden): {state}, stability "
          f"{result.sim.stability:.0%} (Drake simulation); {result.run.stop_reason}; {result.seconds:.1f} s")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0


def _cmd_evaluate(args: argparse.Namespace) -> int:
    import dataclasses

    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.design.evaluate import evaluate, table
    from stackitup_drake.errors import StackitupError
    from stackitup_drake.io import write_json_atomic

    if not (args.sketch_dir / "manifest.json").exists():
        raise StackitupError(f"{args.sketch_dir}: no manifest.json (see `stackitup evaluate --help`)")
    library_path = args.library or (args.sketch_dir.parent / "library.json"
                                    if (args.sketch_dir.parent / "library.json").exists() else None)
    library = BlockLibrary.resolve(library_path)
    results = evaluate(args.sketch_dir, library, seed=args.seed, out=args.out)
    report = table(results)
    print(report)
    if args.out is not None:
        write_json_atomic(args.out / "evaluation.json", {"table": report.splitlines(),
                                                         "cases": [dataclasses.asdict(r) for r in results]})
        print(f"wrote {args.out / 'evaluation.json'} and every build under {args.out}")
    return 0


def _cmd_execute(args: argparse.Namespace) -> int:
    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.robot.execute import execute_dir

    library = BlockLibrary.load(args.library) if args.library else None  # else the one structure.json names
    result = execute_dir(args.dir, library, args.scenario, html=not args.no_html, seed=args.seed,
                         closed_loop=not args.open_loop)
    _warn(args.command, result.warnings)
    worst = max(b["position_error_m"] for b in result.blocks)
    worst_angle = max(b["angle_error_deg"] for b in result.blocks)
    print(f"{'built' if result.success else 'FAILED to build'} {len(result.blocks)} blocks in order {result.plan.order}: "
          f"worst error {worst * 1000:.1f} mm, {worst_angle:.2f} deg; standing {result.final_stability:.0%}; "
          f"{len(result.collisions)} collisions (arm or carried block); "
          f"{len(result.replans)} re-plans; "
          f"{result.sim_time_s:.1f} sim s in {result.wall_time_s:.1f} s "
          f"({result.sim_time_s / max(result.wall_time_s, 1e-9):.2f}x real time); planning "
          f"{result.planning_time_s:.1f} s")
    replay = [] if args.no_html or any(w.startswith("replay.html") for w in result.warnings) else ["replay.html"]
    outputs = ["execution.json", "plan.json", "plan_trajectory.csv"] + replay
    print("wrote " + ", ".join(str(args.dir / name) for name in outputs))
    return 0 if result.success else 1


def _cmd_simulate(args: argparse.Namespace) -> int:
    from pydrake.geometry import Meshcat

    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.diffusion.sampler import RelationModels
    from stackitup_drake.systems import PipelineOptions, build_pipeline

    library = BlockLibrary.resolve(args.library)
    options = PipelineOptions(
        seed=args.seed, candidates=args.candidates, max_iterations=args.max_iterations,
        hidden_supports=not args.no_hidden_supports, robot=not args.no_robot, scenario=args.scenario,
        robot_seed=args.robot_seed, weights=args.weights,
    )
    say = lambda msg: print(msg, file=sys.stderr, flush=True)  # noqa: E731
    meshcat = Meshcat() if options.robot and not args.no_replay else None
    pipeline = build_pipeline(args.sketch, library, options, models=RelationModels(args.weights), meshcat=meshcat,
                              progress=say)
    result = pipeline.run()
    written = result.write(args.out, replay=not args.no_replay)
    _warn(args.command, result.build.sketch.warnings + result.build.design_warnings + result.warnings)
    build = result.build
    state = "stable" if build.sim.stable else "NOT stable"
    print(f"{len(build.structure)} blocks ({build.hidden_count} hidden): {state}, stability "
          f"{build.sim.stability:.0%} (Drake simulation); {build.run.stop_reason}")
    ok = True
    if result.execution is not None:
        ex = result.execution
        ok = ex.success
        worst = max(b["position_error_m"] for b in ex.blocks)
        print(f"{'built' if ex.success else 'FAILED to build'} {len(ex.blocks)} blocks in order {result.plan.order}: "
              f"worst error {worst * 1000:.1f} mm; standing {ex.final_stability:.0%}; {len(ex.collisions)} "
              f"collisions (arm or carried block); {ex.sim_time_s:.1f} robot sim s")
    print(f"diagram {pipeline.diagram.get_name()}: {result.pipeline_time:.0f} s of pipeline time in "
          f"{result.seconds:.1f} s")
    print("wrote " + ", ".join(str(p) for p in written))
    return 0 if ok else 1


def _cmd_serve(args: argparse.Namespace) -> int:
    from stackitup_drake.app import serve
    from stackitup_drake.blocks import BlockLibrary

    if args.port < 0 or args.port > 65535:
        raise StackitupError(f"--port must be 0-65535, not {args.port}")
    serve(BlockLibrary.resolve(args.library), host=args.host, port=args.port, work_dir=args.work_dir,
          threads=args.threads)
    return 0


def _cmd_diagrams(args: argparse.Namespace) -> int:
    from stackitup_drake.systems.render import main as render_main

    return render_main(["--out", str(args.out)] + (["--check"] if args.check else []))


def _common_options() -> dict[str, argparse.ArgumentParser]:
    """Options several commands share, each declared once (argparse parent parsers)."""

    def parent() -> argparse.ArgumentParser:
        return argparse.ArgumentParser(add_help=False)

    common = {name: parent() for name in ("library", "seed", "weights", "threads", "grounding", "datasets",
                                          "relations", "scenario")}
    common["library"].add_argument("--library", type=Path, help="block library JSON (default: the shipped toy blocks)")
    common["seed"].add_argument("--seed", type=int, default=defaults.SEED,
                                help=f"random seed (default {defaults.SEED}; the same seed gives the same output)")
    common["weights"].add_argument("--weights", type=Path, help="trained models folder (default: the package's)")
    common["threads"].add_argument(
        "--threads", type=int,
        help=f"torch threads for the diffusion sampling (default {defaults.SAMPLING_THREADS}, or OMP_NUM_THREADS "
             "where set; the same seed and thread count give the same output)")
    g = common["grounding"]
    g.add_argument("--candidates", type=int, default=defaults.CANDIDATES,
                   help=f"candidate structures sampled at once (K, default {defaults.CANDIDATES})")
    common["datasets"].add_argument("--datasets", type=Path, default=Path("out/datasets"),
                                    help="from `stackitup generate`")
    common["relations"].add_argument("--relations", nargs="+", metavar="RELATION",
                                     help="only these relations (default: all)")
    common["scenario"].add_argument("--scenario", type=Path,
                                    help="station scenario YAML (default: models/fr3/build_station.scenario.yaml)")
    return common


def _design_options() -> argparse.ArgumentParser:
    """The forward-backward loop's options (`build`, `simulate`)."""
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument("--max-iterations", type=int, default=defaults.MAX_ITERATIONS,
                   help=f"forward-backward iterations at most (default {defaults.MAX_ITERATIONS})")
    p.add_argument("--no-hidden-supports", action="store_true",
                   help="the ablation: re-ground only, never add hidden blocks")
    return p


def _add_out(p: argparse.ArgumentParser, command: str) -> None:
    p.add_argument("--out", type=Path, default=Path("out") / command, help=f"output folder (default: out/{command})")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="stackitup",
        description="From a rough front-view sketch to a stable 3D block structure built by a simulated FR3.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    c = _common_options()
    design = _design_options()

    p = sub.add_parser(
        "parse", parents=[c["library"]],
        help="read a sketch: typed blocks (sketch.json, detections.png) and its relation graph (graph.json, graph.svg)",
        description="Read a raster sketch (PNG/JPEG scan or photo) or a vector sketch (JSON list of boxes), find "
        "every drawn block, read its type, and extract the abstract relation graph G0.",
    )
    p.add_argument("sketch", nargs="?", type=Path, help="the sketch (default: the shipped example)")
    _add_out(p, "parse")
    p.set_defaults(func=_cmd_parse)

    p = sub.add_parser(
        "check", parents=[c["library"]],
        help="judge whether a structure stands: the static-equilibrium LP, or --sim for the Drake simulation",
        description="Print {stable, stability, falling, method, seconds} as JSON for a structure file whose "
        "'blocks' are {id, type, size [w,l,h], position [x,y,z]} (centroids in metres, table top z = 0); the "
        "library gives the masses.",
    )
    p.add_argument("structure", type=Path, help="structure JSON file")
    p.add_argument("--sim", action="store_true", help="simulate 2 s in Drake instead of the LP (slower)")
    p.add_argument("--strict", action="store_true",
                   help="with --sim (implied): the strict check that `build` reports, 3 s at a 0.25 ms step, every "
                   "block within 1 cm and 5 degrees throughout, stopped early only where it certainly stands "
                   "(slower than --sim)")
    p.set_defaults(func=_cmd_check)

    p = sub.add_parser(
        "generate", parents=[c["library"], c["seed"]],
        help="generate stable structures from stability patterns and the per-relation training sets",
        description="Compose random stable structures from the 10 stability patterns and collect the positive "
        "examples of every relation. Ctrl-C keeps the finished batches.",
    )
    _add_out(p, "datasets")
    p.add_argument("--min-per-relation", type=int, default=5000, help="examples wanted per relation (default 5000)")
    p.add_argument("--max-structures", type=int, default=200_000, help="stop after this many structures")
    p.add_argument("--workers", type=int, default=2, help="local worker processes (default 2)")
    p.add_argument("--ray-address", help="run on this Ray cluster instead (e.g. 'auto' or 'ray://host:10001')")
    p.set_defaults(func=_cmd_generate)

    p = sub.add_parser(
        "train", parents=[c["relations"], c["datasets"], c["seed"]],
        help="train the per-relation diffusion models on the generated datasets (seeded, resumable)",
        description="Train one denoiser per relation type. Interrupted runs resume from the checkpoints in "
        "--work-dir; finished weights go to --out (default: the package's weights folder).",
    )
    p.add_argument("--steps", type=int,
                   help="optimiser steps per model (default, as shipped: 12000 for MLPs, 9000 for transformers, "
                        "24000 for supported-by-partially)")
    p.add_argument("--jobs", type=int, default=1, help="models trained at once, one process and thread each")
    p.add_argument("--batch-size", type=int, default=256)
    p.add_argument("--device", choices=["cpu", "cuda"], default="cpu")
    p.add_argument("--out", type=Path, help="weights folder (default: the package's)")
    p.add_argument("--work-dir", type=Path, default=Path("out/training"), help="checkpoints and loss logs")
    p.add_argument("--no-calibrate", action="store_true", help="skip calibrating the sampling temperatures")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser(
        "calibrate", parents=[c["relations"], c["datasets"], c["weights"], c["seed"]],
        help="pick each model's single-relation sampling temperature on held-out validation examples",
        description="For each relation, sample its model at each temperature of "
        "diffusion/evaluate.py's TEMPERATURES on the validation half of the held-out structures and record "
        "the one whose raw samples satisfy the relation most often in the weights folder's sampling.json "
        "(`stackitup train` does this after training).",
    )
    p.add_argument("--n", type=int, default=CALIBRATION_EXAMPLES, help="validation examples per relation")
    p.set_defaults(func=_cmd_calibrate)

    p = sub.add_parser(
        "ground", parents=[c["library"], c["grounding"], c["seed"], c["weights"], c["threads"]],
        help="ground a relation graph (graph.json from `parse`) to 3D poses with the diffusion models",
        description="Sample K candidate pose sets with the composed relation models (annealed ULA), refine "
        "each exactly, and write the best (stable first, then most relations kept) as DIR/structure.json.",
    )
    p.add_argument("graph", type=Path, help="relation graph JSON")
    _add_out(p, "ground")
    p.set_defaults(func=_cmd_ground)

    p = sub.add_parser(
        "build", parents=[c["library"], c["seed"], c["grounding"], design, c["weights"], c["threads"]],
        help="sketch -> stable 3D structure with hidden supports (structure.json, pictures, 3D replay)",
        description="Read the sketch, extract its relation graph, ground it with the diffusion models, add "
        "hidden supports where it would fall (iterating until it stands), check it in a Drake simulation and "
        "write DIR/structure.json with the front view beside the sketch, a 3D view (PNG and Meshcat HTML), "
        "the final graph and the iteration log.",
    )
    p.add_argument("sketch", nargs="?", type=Path, help="raster or vector sketch (default: the shipped example)")
    _add_out(p, "build")
    p.add_argument("--no-replay", action="store_true", help="skip the Meshcat HTML replay (faster)")
    p.set_defaults(func=_cmd_build)

    p = sub.add_parser(
        "evaluate", parents=[c["seed"]],
        help="the paper's table over a folder of sketches with a manifest: resemblance and stability",
        description="Build every sketch listed in SKETCH_DIR/manifest.json with StackItUp, with the ablation "
        "without hidden supports and with the end-to-end diffusion baseline; print resemblance (to the manifest's intended boxes) and stability (the strict Drake "
        "simulation, as `check --sim --strict`), mean +- std, split by whether hidden supports are needed (the manifest's note).",
    )
    p.add_argument("sketch_dir", type=Path, help="folder with manifest.json and the sketches")
    # --library with another default than the shared option's: the library beside the sketches
    p.add_argument("--library", type=Path,
                   help="block library (default: SKETCH_DIR/../library.json if present, else the shipped one)")
    p.add_argument("--out", type=Path, help="also write every build and evaluation.json here")
    p.set_defaults(func=_cmd_evaluate)

    p = sub.add_parser(
        "execute", parents=[c["scenario"], c["seed"]],
        help="simulate the FR3 building DIR/structure.json in Drake: execution.json, the plan, a Meshcat replay",
        description="Plan the build (assembly order, grasps, IK key poses, collision-free joint trajectories) and "
        "simulate the FR3 picking each block from the supply area and placing it. Writes DIR/execution.json "
        "{success, final_stability, blocks, sim_time_s, wall_time_s}, the plan for a real robot (DIR/plan.json, "
        "DIR/plan_trajectory.csv) and DIR/replay.html. A structure that cannot be built is an error naming the "
        "reason and the blocks. Exit status 1 when the simulated build fails. --seed seeds the IK random "
        "restarts.",
    )
    p.add_argument("dir", type=Path, help="folder with structure.json (from `stackitup build`)")
    # --library with another default than the shared option's: the library the structure was built with
    p.add_argument("--library", type=Path,
                   help="block library (default: the one in structure.json, else the shipped toy blocks)")
    p.add_argument("--no-html", action="store_true", help="skip the Meshcat replay (faster)")
    p.add_argument("--open-loop", action="store_true",
                   help="play the plan without looking (the PlanFollower) instead of the closed-loop PickAndPlace, "
                   "which checks each grasp and placement and re-plans from the measured state")
    p.set_defaults(func=_cmd_execute)

    p = sub.add_parser(
        "simulate", parents=[c["library"], c["seed"], c["grounding"], design, c["scenario"], c["weights"],
                             c["threads"]],
        help="the whole pipeline as Drake Diagrams run by Simulators: sketch -> structure -> FR3 building it",
        description="Build the design Diagram of LeafSystems (sketch to graph, diffusion grounding, stability "
        "judge, hidden-support update, assembly planner, IK and trajectory optimisation; see diagrams/"
        "pipeline.svg) and run it with a Simulator from the sketch to the planned build; then build the "
        "execution Diagram from the plan (the FR3 station driven through its ports; diagrams/fr3_execution.svg) "
        "and run it with another. Writes what `build` and `execute` write. Exit status 1 when the simulated "
        "robot build fails. --seed seeds the grounding, --robot-seed the IK random restarts.",
    )
    p.add_argument("sketch", nargs="?", type=Path, help="raster or vector sketch (default: the shipped example)")
    _add_out(p, "simulate")
    p.add_argument("--no-robot", action="store_true", help="stop at the structure (what `build` writes)")
    p.add_argument("--no-replay", action="store_true", help="skip the Meshcat HTML replays (faster)")
    p.add_argument("--robot-seed", type=int, default=defaults.SEED, help="seed of the IK random restarts")
    p.set_defaults(func=_cmd_simulate)

    p = sub.add_parser(
        "serve", parents=[c["library"], c["threads"]],
        help="the sketch pad: draw boxes in the browser, build, see the stable 3D answer (needs the app extra)",
        description="Start the sketch pad, a local web app (pip install 'stackitup-drake[app]'): draw boxes of "
        "the library's types or freehand strokes, or upload a photo or scan, correct what was read, press Build "
        "and see the front view beside the sketch, the Meshcat replay with hidden blocks see-through, the "
        "verdict and the relation graph; Execute runs the simulated FR3. Listens on 127.0.0.1 only unless "
        "--host names another address.",
    )
    p.add_argument("--port", type=int, default=8765, help="port (default 8765; 0: any free port)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1, this machine only; e.g. 0.0.0.0 for every "
                   "network: anyone who reaches it can use the pad)")
    p.add_argument("--work-dir", type=Path, help="where uploads and builds are kept (default: a new temporary folder)")
    p.set_defaults(func=_cmd_serve)

    p = sub.add_parser(
        "diagrams",
        help="render every Drake diagram to SVG (DIR/*.svg), or --check that they are current",
        description="Render the pipeline, design, stability-scene, FR3-station and execution Diagrams with "
        "GetGraphvizString and pydot into DIR/NAME.dot and NAME.svg (DIR: --out, default diagrams/ of the "
        "current directory; in a checkout, run it from the repository root).",
    )
    p.add_argument("--out", type=Path, default=Path("diagrams"),
                   help="folder (default: diagrams/ of the current directory)")
    p.add_argument("--check", action="store_true", help="exit 1 if a picture in --out is out of date")
    p.set_defaults(func=_cmd_diagrams)
    return parser


def _unwritable(folder: Path) -> str | None:
    """Why the output folder ``folder`` cannot be made or written into, or None where it can."""
    existing = folder
    while not os.path.lexists(existing) and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        return "is a file, not a folder" if existing == folder else f"{existing} is a file, not a folder"
    if not os.access(existing, os.W_OK | os.X_OK):
        return f"no permission to write in {existing}"
    return None


def _output_folder(args: argparse.Namespace) -> tuple[str, Path] | None:
    """The folder this command will write into and the argument that names it, or None."""
    if args.command == "execute":
        return "DIR", args.dir
    if args.command == "serve":
        return None if args.work_dir is None else ("--work-dir", args.work_dir)
    if getattr(args, "out", None) is None or getattr(args, "check", False):  # `diagrams --check` writes nothing
        return None
    return "--out", args.out


_ONE_TORCH_THREAD = {"evaluate"}  # timed against the paper: one torch thread (see defaults.SAMPLING_THREADS)


def _torch_threads(args: argparse.Namespace) -> int | None:
    """The torch thread count this command asks for, or None to leave torch's (training, OMP_NUM_THREADS)."""
    if getattr(args, "threads", None) is not None:
        return args.threads
    if "OMP_NUM_THREADS" in os.environ:
        return None
    if hasattr(args, "threads"):
        return defaults.SAMPLING_THREADS
    return 1 if args.command in _ONE_TORCH_THREAD else None


# Commands whose process ends without the interpreter's teardown (see main): their outputs are written and
# closed when they return, and nothing they leave needs a finaliser.
_QUICK_EXIT = {"parse", "check", "ground", "build", "simulate", "execute"}


def main(argv: list[str] | None = None) -> int:
    """Run one command. As the ``stackitup`` process (``argv`` None), a pipeline command then ends the process
    at once: the interpreter's teardown of torch and Drake adds 0.5-0.8 s to every command and does nothing
    the outputs need (docs/benchmarks.md, "Build speed")."""
    args = build_parser().parse_args(argv)
    code = _run(args)
    if argv is None and args.command in _QUICK_EXIT:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)
    return code


def _run(args: argparse.Namespace) -> int:
    output = _output_folder(args)
    problem = output and _unwritable(output[1])
    if problem:  # refused before any work, so no result is lost at the end
        print(f"stackitup {args.command}: error: {output[0]} {output[1]}: {problem}", file=sys.stderr)
        return EXIT_USER_ERROR
    threads = _torch_threads(args)
    if threads is not None:
        if threads < 1:
            print(f"stackitup {args.command}: error: --threads must be at least 1, not {threads}", file=sys.stderr)
            return EXIT_USER_ERROR
    if threads is not None and args.command != "serve":  # the sketch pad's worker process sets its own
        import torch

        torch.set_num_threads(min(threads, os.cpu_count() or 1))
    try:
        return args.func(args)
    except StackitupError as exc:
        print(f"stackitup {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(f"stackitup {args.command}: interrupted; no partial output was kept", file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
