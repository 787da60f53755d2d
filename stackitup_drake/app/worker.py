"""The sketch pad's worker process: builds and robot runs on the warm relation models (see jobs.py).

It answers the server's ("run", job id, kind, folder, payload) with ("started", id), ("say", id, line) for
each progress line, and ("done", id, result), ("failed", id, one line) or ("cancelled", id). A ("cancel",
id) is seen at the job's next progress line.
"""

from __future__ import annotations

import gc
import os
import shutil
import sys
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stackitup_drake.errors import StackitupError

PAD_SKETCH = "pad_sketch.json"  # the pad's boxes as a vector sketch, kept in the build's folder
INPUT_SUFFIX = "-input"  # the folder beside a build's that holds the sketch it was built from
# What the page shows or offers to download from a build's folder.
RESULT_FILES = ("front_view.png", "detections.png", "view3d.html", "view3d.png", "graph.svg", "graph.dot",
                "structure.json", "iterations.json", "sketch.json", PAD_SKETCH, "execution.json", "plan.json",
                "plan_trajectory.csv", "replay.html")


class Cancelled(Exception):
    """The server asked to cancel the running job."""


def build_job(payload: dict[str, Any], folder: Path, say: Callable[[str], None], models) -> dict[str, Any]:
    """Build the pad's boxes (a vector sketch) as `stackitup build pad_sketch.json --seed S` would."""
    from stackitup_drake import api
    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.io import write_json_atomic

    library = BlockLibrary.from_dict(payload["library"], source=payload["library_source"])
    inputs = folder.with_name(folder.name + INPUT_SUFFIX)
    inputs.mkdir(parents=True, exist_ok=True)
    source = inputs / PAD_SKETCH
    write_json_atomic(source, payload["sketch"])
    seed = payload["seed"]
    say(f"building {len(payload['sketch']['boxes'])} boxes with seed {seed}")
    result = api.Session(library, models=models).build(
        source, seed=seed, hidden_supports=payload["hidden_supports"],
        progress=lambda line: say(line.replace(str(source), "the pad's sketch")))
    say("writing the pictures and the 3D replay")
    result.write(folder)
    shutil.copy(source, folder / PAD_SKETCH)
    return {"stable": bool(result.sim.stable), "stability": round(float(result.sim.stability), 4),
            "blocks": len(result.structure), "hidden": result.hidden_count,
            "types": [b.type for b in result.structure.blocks], "relations": len(result.graph0.relations),
            "order": result.order, "order_problem": result.order_problem, "stop_reason": result.run.stop_reason,
            "warnings": result.sketch.warnings + result.design_warnings + result.warnings,
            "build_seconds": round(result.seconds, 2), "files": _present(folder)}


def execute_job(payload: dict[str, Any], folder: Path, say: Callable[[str], None], models) -> dict[str, Any]:
    """Plan and simulate the FR3 building the structure in ``folder`` (`stackitup execute FOLDER`)."""
    from stackitup_drake.robot.execute import execute_dir

    say("planning the pick-and-place")
    ex = execute_dir(folder, progress=False, say=say)
    return {"success": bool(ex.success), "blocks": len(ex.blocks), "order": list(ex.plan.order),
            "worst_error_mm": round(max(b["position_error_m"] for b in ex.blocks) * 1000, 2),
            "standing": float(ex.final_stability), "collisions": len(ex.collisions),
            "sim_seconds": round(ex.sim_time_s, 1), "wall_seconds": round(ex.wall_time_s, 1),
            "warnings": list(ex.warnings), "files": _present(folder)}


WORK = {"build": build_job, "execute": execute_job}


def _present(folder: Path) -> list[str]:
    return [name for name in RESULT_FILES if (folder / name).is_file()]


def worker_main(conn, options: dict[str, Any]) -> None:
    """The worker process's loop on the connection ``conn`` to the server."""
    os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as the CLI: sleeping OpenMP threads (defaults.py)
    import torch

    from stackitup_drake import api, defaults

    threads = options.get("threads") or defaults.SAMPLING_THREADS
    torch.set_num_threads(min(threads, os.cpu_count() or 1))
    session = api.Session()
    if options.get("preload", True):
        session.preload()
    pending_cancel: set[str] = set()
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError, KeyboardInterrupt):
            return
        if message[0] == "stop":
            return
        if message[0] == "cancel":
            pending_cancel.add(message[1])
            continue
        _, job_id, kind, folder, payload = message
        folder = Path(folder)

        def say(line: str, job_id=job_id) -> None:
            while conn.poll():
                incoming = conn.recv()
                if incoming[0] == "cancel":
                    pending_cancel.add(incoming[1])
                elif incoming[0] == "stop":
                    sys.exit(0)
            if job_id in pending_cancel:
                raise Cancelled
            conn.send(("say", job_id, line))

        conn.send(("started", job_id))
        try:
            conn.send(("done", job_id, WORK[kind](payload, folder, say, session.models)))
        except Cancelled:
            _discard(kind, folder)
            conn.send(("cancelled", job_id))
        except StackitupError as exc:  # bad input or an unbuildable structure: one line for the page
            _discard(kind, folder)
            conn.send(("failed", job_id, str(exc)))
        except Exception as exc:  # a bug: one line for the page, the traceback on the server's console
            traceback.print_exc(file=sys.stderr)
            _discard(kind, folder)
            problem = f"internal error ({type(exc).__name__}: {exc}); the server's console has the details"
            conn.send(("failed", job_id, problem))
        finally:
            pending_cancel.discard(job_id)
            gc.collect()  # Drake's Meshcat objects are freed here, on the thread that made them


def _discard(kind: str, folder: Path) -> None:
    """A build that did not finish leaves nothing to download (an execute leaves its build as it was)."""
    if kind == "build":
        shutil.rmtree(folder, ignore_errors=True)
        shutil.rmtree(folder.with_name(folder.name + INPUT_SUFFIX), ignore_errors=True)


if __name__ == "__main__":  # python -m stackitup_drake.app.worker FD OPTIONS_JSON (started by jobs.JobRunner)
    import json
    from multiprocessing.connection import Connection

    worker_main(Connection(int(sys.argv[1])), json.loads(sys.argv[2]))
