"""The command line end to end: real sketches in, files out; user mistakes give one line and exit 2."""

import json
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np

DEV = Path(__file__).resolve().parent / "data" / "dev"  # the suite's own sketches, the same on every machine


def run(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "stackitup_drake.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=cwd, timeout=300)


def test_parse_with_no_arguments_reads_the_shipped_example(tmp_path):
    out = tmp_path / "out"
    proc = run("parse", "--out", out)
    assert proc.returncode == 0, proc.stderr
    sketch = json.loads((out / "sketch.json").read_text())
    assert sketch["image"].endswith("example_sketch.png") and sketch["scale_m_per_px"] > 0
    example = json.loads(Path(sketch["image"]).with_suffix(".json").read_text())[0]
    assert sorted(b["type"] for b in sketch["boxes"]) == sorted(b[0] for b in example["boxes_m"])
    for b in sketch["boxes"]:
        assert set(b) == {"id", "type", "confidence", "box_px", "box_m"} and 0 <= b["confidence"] <= 1
    graph = json.loads((out / "graph.json").read_text())
    assert any(r["type"] == "two-pillar-single-top-bridge" for r in graph["relations"])
    assert (out / "graph.svg").read_text().lstrip().startswith("<?xml")
    assert cv2.imread(str(out / "detections.png")) is not None
    assert f"{len(example['boxes_m'])} blocks" in proc.stdout


def test_parse_a_dev_sketch(tmp_path):
    proc = run("parse", DEV / "temple--ink.jpg", "--library", DEV.parent / "library.json", "--out", tmp_path)
    assert proc.returncode == 0, proc.stderr
    types = sorted(b["type"] for b in json.loads((tmp_path / "sketch.json").read_text())["boxes"])
    assert types == sorted(["column"] * 4 + ["board", "bar", "cube_l"])


def _bad_inputs(tmp_path):
    (tmp_path / "notes.png").write_text("this is not an image")
    cv2.imwrite(str(tmp_path / "empty.png"), np.full((400, 400, 3), 250, np.uint8))
    scribble = np.full((400, 400, 3), 250, np.uint8)
    cv2.line(scribble, (50, 50), (350, 300), (20, 20, 20), 4)
    cv2.imwrite(str(tmp_path / "scribble.png"), scribble)
    teal = np.full((400, 400, 3), 250, np.uint8)
    cv2.rectangle(teal, (100, 100), (250, 300), (0, 220, 230), 5)  # BGR yellow: no library type has it
    cv2.imwrite(str(tmp_path / "teal.png"), teal)
    (tmp_path / "boxes.json").write_text(json.dumps({"units": "cm", "boxes": [{"box": [0, 0, "x", 3]}]}))
    return ["notes.png", "empty.png", "scribble.png", "teal.png", "boxes.json", "missing.png"]


def test_bad_sketches_give_one_line_and_no_output(tmp_path):
    for name in _bad_inputs(tmp_path):
        out = tmp_path / f"out-{name}"
        proc = run("parse", tmp_path / name, "--out", out)
        assert proc.returncode == 2, (name, proc.stdout, proc.stderr)
        assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr, (name, proc.stderr)
        assert not out.exists() or not any(out.iterdir()), name


def test_check_command(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps({"blocks": [
        {"id": 0, "type": "tall", "size": [0.04, 0.04, 0.15], "position": [0, 0, 0.075]},
        {"id": 1, "type": "long", "size": [0.24, 0.05, 0.02], "position": [0.1, 0, 0.16]}]}))
    proc = run("check", path)
    assert proc.returncode == 0, proc.stderr
    verdict = json.loads(proc.stdout)
    assert verdict["stable"] is False and verdict["falling"] == [1] and verdict["method"] == "lp"
    path.write_text(json.dumps({"blocks": [
        {"id": 0, "type": "a", "size": [0.1, 0.1, 0.1], "position": [0, 0, 0.05]},
        {"id": 1, "type": "a", "size": [0.1, 0.1, 0.1], "position": [0.02, 0, 0.08]}]}))
    proc = run("check", path)
    assert proc.returncode == 2 and "interpenetrat" in proc.stderr and "Traceback" not in proc.stderr


def test_help_for_every_command():
    for cmd in ("parse", "check", "generate", "train", "calibrate", "ground"):
        proc = run(cmd, "--help")
        assert proc.returncode == 0 and "usage: stackitup" in proc.stdout


def test_calibrate_without_datasets_is_a_clear_error(tmp_path):
    proc = run("calibrate", "--datasets", str(tmp_path / "none"), "--relations", "left-of")
    assert proc.returncode == 2 and "stackitup generate" in proc.stderr and "Traceback" not in proc.stderr


def test_threads_must_be_positive(tmp_path):
    proc = run("ground", tmp_path / "graph.json", "--threads", "0", "--out", tmp_path / "o")
    assert proc.returncode == 2
    assert "--threads must be at least 1" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()
