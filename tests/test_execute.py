"""End to end: `stackitup execute DIR` plans and simulates the FR3 building a one-block structure."""

from __future__ import annotations

import json

import pytest

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.cli import main

LIB = BlockLibrary.default()


def write_structure(folder, blocks):
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "structure.json").write_text(json.dumps(Structure(blocks).to_dict()))


def test_execute_one_block(tmp_path, capsys):
    size = LIB["cube_l"].size
    write_structure(tmp_path, [Block(0, "cube_l", size, [0.05, -0.05, size[2] / 2])])
    assert main(["execute", str(tmp_path)]) == 0
    assert "built 1 blocks" in capsys.readouterr().out
    result = json.loads((tmp_path / "execution.json").read_text())
    assert result["success"] is True and result["final_stability"] == 1.0
    assert set(result) >= {"success", "final_stability", "blocks", "sim_time_s", "wall_time_s"}
    (b,) = result["blocks"]
    assert b["id"] == 0 and b["position_error_m"] < 0.005 and b["angle_error_deg"] < 3.0
    assert result["sim_time_s"] > 5.0 and result["n_collisions"] == 0

    plan = json.loads((tmp_path / "plan.json").read_text())
    (entry,) = plan["blocks"]
    goal = entry["goal_pose"]
    assert [row[:3] for row in goal[:3]] == [[1, 0, 0], [0, 1, 0], [0, 0, 1]]
    assert goal[0][3] == pytest.approx(0.05) and goal[2][3] == pytest.approx(0.025)
    assert set(entry["tcp_poses"]) == set(entry["joint_positions"])
    rows = (tmp_path / "plan_trajectory.csv").read_text().splitlines()
    assert rows[0].split(",")[:2] == ["t", "q1"] and len(rows) > 100
    html = (tmp_path / "replay.html").read_text()
    assert "<html" in html.lower() and len(html) > 10_000


def test_unbuildable_structure_is_a_clear_error(tmp_path, capsys):
    size = LIB["cube_l"].size
    write_structure(tmp_path, [Block(0, "cube_l", size, [0.0, -0.9, size[2] / 2])])
    assert main(["execute", str(tmp_path), "--no-html"]) == 2
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]  # after the progress bar
    assert last.startswith("stackitup execute: error:") and "out of reach" in last and "blocks 0" in last
    assert not (tmp_path / "execution.json").exists()


def test_missing_structure_is_a_clear_error(tmp_path, capsys):
    assert main(["execute", str(tmp_path / "nothing")]) == 2
    assert "structure.json" in capsys.readouterr().err
