"""The warm path (api.Session): builds through one session equal separate api.build calls, and the replay
drawn from the poses the strict check sampled."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from stackitup_drake import api
from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.stability.sim import STRICT_SETTINGS, rest_positions, strict_check
from stackitup_drake.viz.replay import replay_html

DATA = Path(__file__).resolve().parent / "data"
STACK2 = DATA / "dev" / "stack2--marker.jpg"  # stands as drawn
LINTEL = DATA / "dev" / "loose_lintel--marker.jpg"  # falls as drawn: one hidden pillar


def _same(a, b) -> None:
    """Two builds gave the same result: structure.json, the verdict, and every iteration but its time."""
    assert a.to_json() == b.to_json()
    assert a.sim.falling == b.sim.falling
    np.testing.assert_array_equal(a.sim.displacement, b.sim.displacement)
    np.testing.assert_array_equal(a.sim.rotation, b.sim.rotation)
    strip = lambda it: {k: v for k, v in it.to_dict().items() if k != "seconds"}  # noqa: E731
    assert [strip(it) for it in a.run.iterations] == [strip(it) for it in b.run.iterations]


def test_session_builds_equal_separate_builds():
    library = BlockLibrary.default()
    session = api.Session(library)
    warm = [session.build(sketch, seed=3) for sketch in (STACK2, LINTEL)]
    loaded = {name: session.models[name] for name in session.models._models}
    assert loaded, "the session keeps the models the first builds loaded"
    again = session.build(STACK2, seed=3)  # warm: the same model objects, nothing loaded again
    assert all(session.models[name] is model for name, model in loaded.items())
    _same(again, warm[0])
    for sketch, result in zip((STACK2, LINTEL), warm):
        _same(result, api.build(sketch, library, seed=3))
    assert warm[1].hidden_count >= 1 and warm[1].sim.stable


def test_session_preload_loads_every_model():
    session = api.Session().preload()
    assert set(session.models._models) == set(session.models.available())


def test_strict_trace_is_what_the_verdict_judged(tmp_path):
    library = BlockLibrary.default()
    size = library["cube_l"].size
    # a cube on a cube, the top one 20 % off centre
    structure = Structure([Block(0, "cube_l", size, (0.0, 0.0, size[2] / 2)),
                           Block(1, "cube_l", size, (0.2 * size[0], 0.0, 1.5 * size[2]))])
    sim = strict_check(structure, library)
    assert sim.strict and sim.stable
    # sampled every check_interval until the run ended: here early, since it certainly stands (certain_stop)
    assert STRICT_SETTINGS.certain_after <= sim.simulated_seconds < STRICT_SETTINGS.duration
    steps = round(sim.simulated_seconds / STRICT_SETTINGS.check_interval)
    assert [round(t / STRICT_SETTINGS.check_interval) for t, _, _ in sim.trace] == list(range(steps + 1))
    np.testing.assert_array_equal(sim.trace[0][1], rest_positions(structure))
    farthest = np.max([np.linalg.norm(p - sim.trace[0][1], axis=1) for _, p, _ in sim.trace], axis=0)
    np.testing.assert_allclose(farthest, sim.displacement, rtol=0, atol=1e-12)
    path = tmp_path / "view3d.html"
    replay_html(structure, library, sim, path)
    assert path.stat().st_size > 100_000 and "<html" in path.read_text()[:2000].lower()


@pytest.mark.parametrize("bad", ["missing.png"])
def test_session_refuses_like_build(bad, tmp_path):
    from stackitup_drake.errors import StackitupError

    with pytest.raises(StackitupError):
        api.Session().build(tmp_path / bad)
