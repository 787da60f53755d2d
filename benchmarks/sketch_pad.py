"""The sketch pad in a real browser (headless Chromium, Selenium): boxes drawn by mouse events.

Two measurements (issue 27):

* **Parity**: every development sketch's manifest boxes, drawn on the pad by mouse with its library (snapping
  off: the boxes are given exactly), against the same boxes given as a vector sketch file to ``stackitup
  build`` (one warm ``api.Session`` in this process, the same seed and torch thread count). A mouse lands on
  whole pixels, so the file holds the manifest's boxes rounded to whole pixels: the relation graph, the
  blocks, their positions, the verdict and the robot's order must be identical. Beside it, how much the
  rounding itself (at most half a pixel, under a millimetre) changes: the file of whole pixels against the
  manifest's own tenths.
* **Latency**: the time from pressing Build to the verdict on the page, warm (the worker's models loaded, a
  build done before), for fresh generator structures of 5, 10 and 20 drawn blocks (the shipped library).

    python benchmarks/sketch_pad.py [--dev ../shared/sketches/dev] [--sizes 5 10 20] [--per-size 3] [--seed 0]
                                    [--out out/sketch_pad]

Prints both tables and writes ``OUT/sketch_pad.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import threading
import time
from pathlib import Path

import numpy as np

CANVAS = (960, 640)
MARGIN = 40


def start_server(work: Path):
    from stackitup_drake.app import make_server

    server, sock, pad = make_server(port=0, work_dir=work)
    threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True).start()
    while not server.started:
        time.sleep(0.05)
    return server, pad, f"http://127.0.0.1:{sock.getsockname()[1]}/"


def fetch_json(url: str) -> dict:
    import urllib.request

    with urllib.request.urlopen(url, timeout=60) as response:
        return json.loads(response.read())


def compare(from_pad: dict, from_file: dict) -> dict:
    """How one structure.json matches another."""
    same_graph = (from_pad["graph"]["relations"] == from_file["graph"]["relations"]
                  and [(b["id"], b["type"]) for b in from_pad["graph"]["blocks"]]
                  == [(b["id"], b["type"]) for b in from_file["graph"]["blocks"]])
    same_blocks = [(b["type"], b["hidden"]) for b in from_pad["blocks"]] == [(b["type"], b["hidden"])
                                                                           for b in from_file["blocks"]]
    gap = (max(float(np.abs(np.subtract(a["position"], b["position"])).max())
               for a, b in zip(from_pad["blocks"], from_file["blocks"])) if same_blocks else float("inf"))
    same_verdict, same_order = from_pad["stable"] == from_file["stable"], from_pad["order"] == from_file["order"]
    return {"same_graph": same_graph, "same_blocks": same_blocks, "same_verdict": same_verdict,
            "same_order": same_order, "max_position_gap_mm": round(gap * 1000, 4),
            "identical": same_graph and same_blocks and same_verdict and same_order and gap <= 1e-6}


def parity(driver, url: str, dev: Path, seed: int, out: Path) -> list[dict]:
    from stackitup_drake import api
    from stackitup_drake.app.driver import PadPage
    from stackitup_drake.blocks import BlockLibrary

    library_path = dev.parent / "library.json"
    session = api.Session(BlockLibrary.load(library_path)).preload()
    page = PadPage(driver, url)
    page.upload("upload-library", library_path)
    page.wait_message()
    page.set_snap(False)
    rows = []
    for entry in json.loads((dev / "manifest.json").read_text()):
        page.element("clear").click()
        for type_name, *box in entry["boxes_px"]:
            page.draw_box(box, type_name)
        verdict = page.build(timeout=600, seed=seed)
        row = {"file": entry["file"], "blocks": len(entry["boxes_px"]), "pad_state": verdict["state"]}
        if verdict["build"] is None or verdict["state"] not in ("stable", "unstable"):
            row["error"] = verdict["message"]
            rows.append(row)
            print(f"  {entry['file']}: the pad did not build it: {verdict['message']}", flush=True)
            continue
        from_pad = fetch_json(url.rstrip("/") + verdict["build"]["result"]["files"]["structure.json"])
        built = {}
        for name, digits in (("whole_px", 0), ("tenths", 1)):
            vector = out / name / (Path(entry["file"]).stem + ".json")
            vector.parent.mkdir(parents=True, exist_ok=True)
            boxes = [{"box": [round(v, digits) if digits else round(v) for v in b], "type": t}
                     for t, *b in entry["boxes_px"]]
            vector.write_text(json.dumps({"units": "px", "boxes": boxes}))
            folder = out / name / vector.stem
            session.build(vector, seed=seed).write(folder, replay=False)
            built[name] = json.loads((folder / "structure.json").read_text())
        row["pad"] = compare(from_pad, built["whole_px"])
        row["rounding"] = compare(built["whole_px"], built["tenths"])
        rows.append(row)
        a, b = row["pad"], row["rounding"]
        print(f"  {entry['file']}: the pad against the file of the same boxes: "
              f"{'identical' if a['identical'] else 'DIFFERENT ' + json.dumps(a)}; whole pixels against tenths: "
              f"graph {'=' if b['same_graph'] else 'differs'}, positions within {b['max_position_gap_mm']} mm",
              flush=True)
    return rows


def canvas_boxes(boxes_m: list[list]) -> list[tuple[str, list[float]]]:
    """Front-view boxes in metres -> canvas pixels (y down), the structure fitted into the canvas."""
    x0 = min(b[1] for b in boxes_m)
    x1 = max(b[3] for b in boxes_m)
    top = max(b[4] for b in boxes_m)
    scale = min((CANVAS[0] - 2 * MARGIN) / (x1 - x0), (CANVAS[1] - 2 * MARGIN) / top)
    table = CANVAS[1] - MARGIN
    return [(t, [MARGIN + (a - x0) * scale, table - z1 * scale, MARGIN + (c - x0) * scale, table - z0 * scale])
            for t, a, z0, c, z1 in boxes_m]


def latency(driver, url: str, sizes: list[int], per_size: int, seed: int) -> list[dict]:
    from stackitup_drake.app.driver import PadPage
    from stackitup_drake.blocks import BlockLibrary
    from stackitup_drake.synth.fresh import fresh_structure

    library = BlockLibrary.default()  # the server's own: a fresh page shows the library it was started with
    page = PadPage(driver, url)
    rng = np.random.default_rng([seed, 27])
    rows = []
    warmed = False
    for size in sizes:
        found = 0
        for _attempt in range(400):
            if found == per_size:
                break
            try:
                fresh = fresh_structure(library, int(rng.integers(1 << 31)), "generator", n_blocks=size)
            except RuntimeError:
                continue
            if len(fresh.boxes_m) != size:
                continue
            page.element("clear").click()
            for type_name, box in canvas_boxes(fresh.boxes_m):
                page.draw_box(box, type_name)
            if not warmed:  # the first build after start-up is not the warm path
                page.build(timeout=600, seed=seed)
                warmed = True
            verdict = page.build(timeout=600, seed=seed)
            found += 1
            build = verdict["build"]
            row = {"blocks": size, "state": verdict["state"], "seconds_to_verdict": round(verdict["seconds"], 2),
                   "build_seconds": build["result"]["build_seconds"] if build else None,
                   "hidden": build["result"]["hidden"] if build else None, "hidden_needed": fresh.hidden_needed}
            rows.append(row)
            print(f"  {size} blocks: {row['state']}, {row['seconds_to_verdict']} s from Build to the verdict "
                  f"(the build itself {row['build_seconds']} s; {row['hidden']} hidden)", flush=True)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dev", type=Path, default=Path("../shared/sketches/dev"))
    ap.add_argument("--sizes", type=int, nargs="+", default=[5, 10, 20])
    ap.add_argument("--per-size", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--skip-parity", action="store_true")
    ap.add_argument("--out", type=Path, default=Path("out/sketch_pad"))
    args = ap.parse_args()

    from stackitup_drake import defaults
    from stackitup_drake.app.driver import browser_available, chrome
    from stackitup_drake.blocks import BlockLibrary

    why = browser_available()
    if why:
        print(f"sketch_pad: {why}", file=sys.stderr)
        return 2
    import torch

    torch.set_num_threads(min(defaults.SAMPLING_THREADS, os.cpu_count() or 1))  # as the pad's worker
    args.out.mkdir(parents=True, exist_ok=True)
    server, pad, url = start_server(args.out / "work")
    driver = chrome()
    report: dict = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "seed": args.seed}
    try:
        if not args.skip_parity:
            print(f"parity: {args.dev} drawn on the pad against the same boxes as vector files", flush=True)
            report["parity"] = parity(driver, url, args.dev, args.seed, args.out)
            pad.library = BlockLibrary.default()
        print("latency: Build to the verdict, warm", flush=True)
        report["latency"] = latency(driver, url, args.sizes, args.per_size, args.seed)
    finally:
        driver.quit()
        server.should_exit = True
        pad.jobs.close()
    (args.out / "sketch_pad.json").write_text(json.dumps(report, indent=1) + "\n")

    if "parity" in report:
        rows = [r for r in report["parity"] if "error" not in r]
        n = len(report["parity"])
        print(f"\nparity on {n} development sketches ({n - len(rows)} not built on the pad):")
        print(f"  the pad against the same boxes as a vector file: {sum(r['pad']['identical'] for r in rows)} of {n} "
              "identical (graph, blocks, positions, verdict, order)")
        for key in ("same_graph", "same_blocks", "same_verdict", "same_order"):
            print(f"    {key.replace('_', ' ')}: {sum(r['pad'][key] for r in rows)} of {n}")
        if rows:
            print(f"  rounding the manifest's tenths to whole pixels: the same graph in "
                  f"{sum(r['rounding']['same_graph'] for r in rows)} of {len(rows)}, the same order in "
                  f"{sum(r['rounding']['same_order'] for r in rows)}, positions within "
                  f"{max(r['rounding']['max_position_gap_mm'] for r in rows)} mm")
    print("\n| drawn blocks | builds | Build to verdict, median / max (s) | the build itself, median (s) | stable |")
    print("|---|---|---|---|---|")
    for size in args.sizes:
        rows = [r for r in report["latency"] if r["blocks"] == size]
        if not rows:
            continue
        t = [r["seconds_to_verdict"] for r in rows]
        b = [r["build_seconds"] for r in rows if r["build_seconds"] is not None]
        print(f"| {size} | {len(rows)} | {statistics.median(t):.2f} / {max(t):.2f} | "
              f"{statistics.median(b) if b else float('nan'):.2f} | {sum(r['state'] == 'stable' for r in rows)} of {len(rows)} |")
    print(f"\nwrote {args.out / 'sketch_pad.json'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
