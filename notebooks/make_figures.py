#!/usr/bin/env python3
"""Run the whole pipeline Diagram on the shipped example sketch and write the README's pictures and measured
figures into notebooks/figures/ (a few minutes on 2 CPU cores):

    python notebooks/make_figures.py [--out notebooks/figures] [--candidates 16]

example_sketch.png (the sketch with the blocks the reader found), example_structure.png (front view beside
the sketch, and the 3D result), example_build.png (the FR3 building it: after each block and at the end),
example_run.json (the measured figures); the full outputs of `stackitup simulate` go to out/figures/example
(not committed: the Meshcat replays are ~9 MB).
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from stackitup_drake import defaults
from stackitup_drake.api import example_sketch_path
from stackitup_drake.blocks import BlockLibrary
from stackitup_drake.viz.detections import detections_image
from stackitup_drake.viz.images import write_png
from stackitup_drake.viz.views import beside_sketch, iso_view
from stackitup_drake.systems import PipelineOptions, build_pipeline
from stackitup_drake.viz.snapshots import build_snapshots, strip


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent / "figures")
    parser.add_argument("--candidates", type=int, default=defaults.CANDIDATES)
    parser.add_argument("--outputs", type=Path, default=Path("out/figures/example"),
                        help="where the full `simulate` outputs go (default: out/figures/example)")
    args = parser.parse_args()
    from pydrake.geometry import Meshcat

    library = BlockLibrary.default()
    path = example_sketch_path()
    meshcat = Meshcat()
    started = time.perf_counter()
    pipeline = build_pipeline(path, library, PipelineOptions(candidates=args.candidates), meshcat=meshcat,
                              progress=print)
    result = pipeline.run()
    wall = time.perf_counter() - started
    result.write(args.outputs)
    build, execution = result.build, result.execution

    sketch_img = detections_image(build.sketch, path, library)
    write_png(args.out / "example_sketch.png", sketch_img)
    front = beside_sketch(sketch_img, build.structure, library)
    iso = iso_view(build.structure, library)
    h = max(front.shape[0], iso.shape[0])
    pad = lambda im: np.pad(im, ((0, h - im.shape[0]), (0, 0), (0, 0)), constant_values=255)  # noqa: E731
    write_png(args.out / "example_structure.png", np.concatenate([pad(front), pad(iso)], axis=1))
    snaps = build_snapshots(result.plan, pipeline.scenario, library)
    keep = [snaps[k] for k in sorted(set(np.linspace(0, len(snaps) - 1, 4).round().astype(int)))]
    write_png(args.out / "example_build.png", strip(keep, columns=4))

    doc = execution.to_dict()
    figures = {
        "machine": f"{platform.processor() or platform.machine()}, {__import__('os').cpu_count()} CPU cores, no GPU",
        "sketch": path.name,
        "candidates": args.candidates,
        "blocks": len(build.structure), "hidden_blocks": build.hidden_count,
        "iterations": len(build.run.iterations), "stop_reason": build.run.stop_reason,
        "stable_in_simulation": build.sim.stable, "design_seconds": round(build.seconds, 1),
        "order": result.plan.order, "planning_seconds": round(result.plan.planning_seconds, 1),
        "robot_success": execution.success, "final_stability": execution.final_stability,
        "worst_position_error_mm": round(1000 * max(b["position_error_m"] for b in doc["blocks"]), 2),
        "worst_angle_error_deg": round(max(b["angle_error_deg"] for b in doc["blocks"]), 2),
        "robot_sim_seconds": doc["sim_time_s"], "robot_wall_seconds": doc["wall_time_s"],
        "real_time_factor": doc["real_time_factor"], "n_collisions": doc["n_collisions"],
        "pipeline_time_s": result.pipeline_time, "total_wall_seconds": round(wall, 1),
    }
    (args.out / "example_run.json").write_text(json.dumps(figures, indent=1) + "\n")
    print(json.dumps(figures, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
