"""diagrams/*.svg are current: re-render every Drake diagram and compare with the committed pictures."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from stackitup_drake.systems import render

DIAGRAMS = Path(__file__).resolve().parents[1] / "diagrams"  # the repository's, passed explicitly


def test_committed_diagrams_are_current():
    problems = render.stale(DIAGRAMS)
    assert not problems, "run `python diagrams/render.py` and commit diagrams/:\n" + "\n".join(problems)


def test_sources_are_deterministic():
    first = render.sources()
    assert first == render.sources()  # fresh systems get fresh ids: the normalisation hides them
    assert set(first) == {"pipeline", "design", "stability_scene", "fr3_station", "fr3_execution"}
    for name in ("sketch_to_graph", "diffusion_grounding", "stability_evaluator", "hidden_support_update",
                 "assembly_planner", "motion_planner"):
        assert f"name={name}" in first["pipeline"], name
    assert "name=motion_planner" not in first["design"]
    assert "MultibodyPlant" not in first["pipeline"]  # the station is the execution Diagram's, not a stage
    assert "MultibodyPlant" in first["fr3_station"] and "inverse_dynamics_feedforward" in first["fr3_station"]
    for port in ("fr3.desired_state", "fr3.desired_acceleration", "hand.desired_state", "fr3.state_estimated",
                 "hand.state_measured", "body_poses", "contact_results"):
        assert port in first["fr3_station"] and port in first["fr3_execution"], port
    for name in ("pick_and_place", "fr3_build_station", "build_supervisor"):
        assert f"name={name}" in first["fr3_execution"], name
    assert "applied_spatial_force" in first["fr3_station"]  # the disturbances' input (robot/faults.py)


@pytest.mark.skipif(shutil.which("dot") is None, reason="Graphviz is not installed")
def test_render_writes_svg_drawn_from_the_source(tmp_path):
    written = render.render(tmp_path)
    assert sorted(p.name for p in written if p.suffix == ".svg") == sorted(f"{n}.svg" for n in render.DIAGRAMS)
    assert render.stale(tmp_path) == []
    (tmp_path / "pipeline.dot").write_text("digraph { }\n")
    assert render.stale(tmp_path) == [f"{tmp_path / 'pipeline.dot'}: differs from the diagram the code builds"]
    svg = (tmp_path / "design.svg").read_text()
    assert svg.lstrip().startswith("<?xml") and "<svg" in svg
