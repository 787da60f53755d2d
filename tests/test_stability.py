"""Both stability judges on hand-made structures with known answers, and the validation of structures.

The simulation cases are small (2-5 blocks, about 0.3 s of CPU per block)."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.errors import StructureError
from stackitup_drake.stability import build_scene, lp_stability, simulate, validate_structure
from stackitup_drake.stability.check import check_structure
import stackitup_drake.stability.lp as lp_module
from stackitup_drake.contacts import TABLE, support_contacts
from stackitup_drake.stability.geometry import (
    HYDROELASTIC_MODULUS,
    block_masses,
    carried_loads,
    rest_heights,
    upward_closure,
)
from stackitup_drake.metrics import stability_score
from stackitup_drake.stability.sim import DEFAULT_SETTINGS, STRICT_SETTINGS, SimSettings, strict_check
from stackitup_drake.synth.generator import StructureGenerator

LIB = BlockLibrary.default()


def stack(*specs: tuple[str, float, float]) -> Structure:
    """Blocks of the default library, each (type, x, y) dropped onto whatever is highest beneath it."""
    blocks: list[Block] = []
    for type_name, x, y in specs:
        size = np.array(LIB[type_name].size)
        lo, hi = np.array([x, y]) - size[:2] / 2, np.array([x, y]) + size[:2] / 2
        under = [b.hi[2] for b in blocks if (np.minimum(hi, b.hi[:2]) - np.maximum(lo, b.lo[:2]) > 0).all()]
        blocks.append(Block(len(blocks), type_name, size, [x, y, max(under, default=0.0) + size[2] / 2]))
    return Structure(blocks)


# name -> (structure, ids of the blocks that fall). The bar is 12 cm long, the cube_l 5 cm wide.
CASES = {
    "single block": (stack(("cube_l", 0, 0)), []),
    "straight column": (stack(*[("cube_l", 0, 0)] * 5), []),
    "overhang, centre of mass beyond the edge": (stack(("cube_l", 0, 0), ("bar", 0.03, 0)), [1]),
    "overhang, centre of mass inside": (stack(("cube_l", 0, 0), ("bar", 0.018, 0)), []),
    "overhang, 0.5 mm inside: the knife edge": (stack(("cube_l", 0, 0), ("bar", 0.0245, 0)), [1]),
    "bridge on two pillars": (stack(("tall", -0.08, 0), ("tall", 0.08, 0), ("long", 0, 0)), []),
    # the right pillar is 5 cm shorter: the beam rests on the left one only, its centre 9 cm away
    "beam on one of two pillars": (stack(("tall", -0.09, 0), ("column", 0.09, 0), ("long", 0, 0)), [2]),
    # board centre 4 cm beyond the 2 cm pillar edge; the cube at -2.5 cm brings the pair's back inside
    # far beyond the default 2 m table: the simulated table grows to hold every block
    "two towers 1.6 m apart": (stack(("cube_l", -0.2, 0), ("cube_l", -0.2, 0), ("cube_l", 1.4, 0), ("cube_s", 1.4, 0)), []),
    "cantilever with counterweight": (stack(("tall", 0, 0), ("board", 0.04, 0), ("cube_l", -0.025, 0)), []),
    "cantilever without counterweight": (stack(("tall", 0, 0), ("board", 0.04, 0)), [1]),
    "block floating in the air": (
        Structure(
            [Block(0, "cube_l", LIB["cube_l"].size, [0, 0, 0.025]), Block(1, "cube_s", [0.03] * 3, [0.2, 0, 0.1])]
        ),
        [1],
    ),
    # the board tips off its cube and carries the small cube on its far end with it
    "knocked off by a falling neighbour": (stack(("cube_l", 0, 0), ("board", 0.07, 0), ("cube_s", 0.12, 0)), [1, 2]),
    # a bar crossing a cube: neither block has a corner inside the contact rectangle
    "bar crossing a cube": (stack(("cube_l", 0, 0), ("bar", 0.01, 0)), []),
    # the cube's centre is 0.6 mm inside its column's edge; its side is flush with a second column's, whose
    # top it meets in a float-rounding sliver that is no support
    "knife edge beside a flush neighbour": (
        stack(("column", 0, 0), ("column", -0.03 + 1e-9, 0.03), ("cube_s", 0, 0.0144)), [2]
    ),
    # a cube on a cube, shifted 2 cm along y: its load presses 5 mm off the centre of the 3 cm long x edge,
    # and the knife edge there is 1.84 mm in the simulator (1.28 mm unshifted; --off-centre benchmark)
    "load off-centre along the edge, 1.5 mm inside": (stack(("cube_l", 0, 0), ("cube_l", 0.0235, 0.02)), [1]),
    "load off-centre along the edge, 2.3 mm inside": (stack(("cube_l", 0, 0), ("cube_l", 0.0227, 0.02)), []),
    # two columns on the ends of a board, their centres of mass 1 cm beyond its ends, under one beam: each
    # would tip outward alone, but then the beam would have to stretch; friction under it holds their tops
    "friction frame": (stack(("cube_l", -0.045, 0), ("cube_l", 0.045, 0), ("board", 0, 0), ("column", -0.1, 0),
                             ("column", 0.1, 0), ("long", 0, 0)), []),
    "friction frame without its beam": (stack(("cube_l", -0.045, 0), ("cube_l", 0.045, 0), ("board", 0, 0),
                                              ("column", -0.1, 0), ("column", 0.1, 0)), [3, 4]),
    # a generated structure: a 24 cm board on two pillars carries its load 1.9 mm inside the right pillar's
    # outer edge; tipping over it puts the whole load on that pillar, not the half it rests with
    "lintel tipping over its outer pillar": (
        Structure([Block(k, t, LIB[t].size, p) for k, (t, *p) in enumerate([
            ("tall", -0.22236, 0.00566, 0.075), ("tall", -0.17001, 0.00566, 0.075),
            ("long", -0.16605, 0.00985, 0.16), ("cube_l", -0.19058, 0.00985, 0.195),
            ("cube_l", -0.14058, 0.00985, 0.195), ("cube_l", -0.09058, 0.00985, 0.195),
            ("bar", -0.14058, 0.00985, 0.235), ("block", -0.17834, 0.00865, 0.265)])]),
        [2, 3, 4, 5, 6, 7],
    ),
}
SIM_CASES = [
    "single block",
    "straight column",
    "overhang, centre of mass beyond the edge",
    "overhang, centre of mass inside",
    "overhang, 0.5 mm inside: the knife edge",
    "bridge on two pillars",
    "beam on one of two pillars",
    "cantilever with counterweight",
    "block floating in the air",
    "knocked off by a falling neighbour",
    "bar crossing a cube",
    "knife edge beside a flush neighbour",
    "load off-centre along the edge, 1.5 mm inside",
    "load off-centre along the edge, 2.3 mm inside",
    "friction frame",
    "friction frame without its beam",
]


@pytest.mark.parametrize("name", list(CASES))
def test_lp_hand_made(name: str) -> None:
    structure, falling = CASES[name]
    result = lp_stability(structure, LIB)
    assert result.falling == falling
    assert result.stable == (not falling)
    assert result.stability == pytest.approx(1 - len(falling) / len(structure))


@pytest.mark.parametrize("name", SIM_CASES)
def test_sim_hand_made(name: str) -> None:
    structure, falling = CASES[name]
    result = simulate(structure, LIB)
    assert result.falling == falling
    assert result.stable == (not falling)
    still = [i for i, b in enumerate(structure.blocks) if b.id not in falling]
    assert (result.displacement[still] < 0.002).all() and (result.rotation[still] < 0.02).all()
    assert result.cpu_seconds < 2.0 * len(structure)


@pytest.mark.parametrize("name", ["straight column", "overhang, 0.5 mm inside: the knife edge",
                                  "knocked off by a falling neighbour"])
def test_sim_early_stop_keeps_the_verdict(name: str) -> None:
    # Once every block has been at rest for settle_window, the simulation stops: same verdict, same poses.
    structure, falling = CASES[name]
    full = simulate(structure, LIB, SimSettings(early_stop=False))
    early = simulate(structure, LIB)
    assert full.simulated_seconds == pytest.approx(DEFAULT_SETTINGS.duration)
    assert early.simulated_seconds < full.simulated_seconds
    assert early.falling == full.falling == falling
    assert np.abs(early.displacement - full.displacement).max() < 2 * DEFAULT_SETTINGS.settle_move


def test_sim_lintel_tips_over_its_outer_pillar() -> None:
    # The simulation's verdict on the LP case above (it also knocks the pillar over).
    structure, falling = CASES["lintel tipping over its outer pillar"]
    assert set(falling) <= set(simulate(structure, LIB).falling)


def tilted_board(degrees: float = 5.37) -> Structure:
    """A board on a cube_s, its centre beyond the cube's edge: it tips onto a board on the table, 1 cm
    lower, and comes to rest on its far end, tilted by ``degrees`` (its centre moves about 2 mm)."""
    centre = 0.01 / math.tan(math.radians(degrees)) - 0.075  # far end 0.075 m beyond the cube's edge
    return stack(("cube_s", 0, 0), ("board", 0.19, 0), ("board", centre, 0))


def test_strict_settings_are_stricter_in_every_respect() -> None:
    strict, normal = STRICT_SETTINGS, DEFAULT_SETTINGS
    assert strict.time_step <= normal.time_step / 2 and strict.duration >= 3.0
    assert strict.move_tol <= 0.01 and strict.turn_tol <= math.radians(5.0) + 1e-12
    assert not strict.early_stop and strict.worst_excursion  # the whole run, every block throughout
    # the contact model is the same one
    assert (strict.hydroelastic_modulus, strict.friction, strict.dissipation, strict.side_clearance) == (
        normal.hydroelastic_modulus, normal.friction, normal.dissipation, normal.side_clearance)


def test_strict_check_fails_a_tilt_the_normal_simulation_lets_stand() -> None:
    """The board settles 5.4 degrees tilted: within the normal judge's 0.1 rad (5.7 degrees), not within the
    strict check's 5 degrees (issue 24: an independent judge's 1 cm / 5 degrees)."""
    structure = tilted_board()
    normal = simulate(structure, LIB)
    assert normal.stable and not normal.strict
    assert math.radians(5.0) < normal.rotation[2] < 0.1 and normal.displacement[2] < 0.005
    strict = strict_check(structure, LIB)
    assert strict.strict and strict.settings == STRICT_SETTINGS
    assert not strict.stable and strict.falling == [2] and strict.stability == pytest.approx(2 / 3)
    assert strict.simulated_seconds == pytest.approx(STRICT_SETTINGS.duration)  # it moves: no early stop


def test_strict_check_stops_early_only_where_it_certainly_stands() -> None:
    """A bar centred on a cube stands far inside its edges: the strict check stops once it is at rest. The
    same bar 1 mm inside its knife edge also stands, but the LP finds it within certain_margin of tipping,
    so the check runs the whole 3 s (a block near its knife edge may leave its rest late)."""
    centred = strict_check(stack(("cube_l", 0, 0), ("bar", 0.0, 0)), LIB)
    assert centred.stable and centred.strict
    assert STRICT_SETTINGS.certain_after <= centred.simulated_seconds < 1.0
    assert centred.displacement.max() < STRICT_SETTINGS.certain_move
    near_edge = strict_check(stack(("cube_l", 0, 0), ("bar", 0.0229, 0)), LIB)
    assert near_edge.stable and near_edge.simulated_seconds == pytest.approx(STRICT_SETTINGS.duration)


def brick_wall() -> Structure:
    """Four courses of five 6 cm bricks in running bond; odd courses sit 3 cm to the right."""
    return stack(*[("block", -0.12 + 0.06 * k + 0.03 * (row % 2), 0) for row in range(4) for k in range(5)])


def test_lp_wall_end_brick() -> None:
    # Only the top course's right end brick is half off its support with nothing holding it down;
    # the same brick lower down is pinned by the course above it.
    assert lp_stability(brick_wall(), LIB).falling == [19]


def test_lp_blocks_riding_on_a_falling_block_fall() -> None:
    # A tower of three on a board that tips off its pillar: the tower rests only on the board.
    structure = stack(("cube_l", 0, 0), ("board", 0.075, 0), *[("cube_s", 0.03, 0)] * 3)
    assert lp_stability(structure, LIB).falling == [1, 2, 3, 4]


def test_lp_block_losing_its_counterweight_falls() -> None:
    # The counterweight cube is itself far off the back end of the board and falls; the board, held
    # only by it, then tips.
    structure = stack(("tall", 0, 0), ("board", 0.04, 0), ("cube_l", -0.07, 0))
    assert lp_stability(structure, LIB).falling == [1, 2]


def test_lp_masses_matter() -> None:
    # Same geometry, the counterweight is a light cube_s instead of a cube_l.
    structure = stack(("tall", 0, 0), ("board", 0.04, 0), ("cube_s", -0.03, 0))
    assert lp_stability(structure, LIB).falling == [1, 2]


def test_lp_slender_tower_sways_over() -> None:
    # A 39 cm tower of random blocks leaning a few mm at several joints: each joint alone is inside its
    # knife edge, together they lean over (in the simulator blocks 3-8 fall: 4-8 sway, 3 is knocked off).
    spec = [
        ("bar", 0.0, 0.0),
        ("board", 0.0041, 0.0054),
        ("column", 0.0059, 0.0047),
        ("board", 0.012, 0.0056),
        ("cube_s", 0.0078, -0.0024),
        ("board", 0.0057, -0.0027),
        ("board", 0.0173, 0.0013),
        ("column", 0.0336, 0.0006),
        ("cube_l", 0.0345, -0.0018),
    ]
    structure = stack(*spec)
    assert lp_stability(structure, LIB).falling == [4, 5, 6, 7, 8]


def _plain_lp_falling(structure: Structure) -> list[int]:
    """The LP judge without its shortcuts (closed-form equilibria, towers judged in closed form and taken
    out of the LP, tipping towers dropped without an LP, groups shown to stand not judged again): one
    mechanism LP over every standing block per round. The caller decides whether the LPs start warm
    (lp_module._WARM_BLOCKS)."""
    lo, hi = structure.lo_hi()
    mass, n = block_masses(structure, LIB), len(structure)
    contacts, standing = support_contacts(lo, hi), np.ones(n, dtype=bool)
    own = np.stack([mass / mass.mean(), np.zeros(n), np.zeros(n)], axis=1)
    while True:
        live = lp_module.between(contacts, standing)
        carried, load_centre = carried_loads(live, lo, hi, mass)
        margins = lp_module.knife_edge_margins(live, lo, hi, carried, load_centre, HYDROELASTIC_MODULUS)
        moving = lp_module.mechanism(lp_module.shrink(live, margins), (lo + hi) / 2, own, standing, lo[:, 2])
        if not moving.any():
            reach = upward_closure(live, n)
            tower = lp_module.towers(live, reach, n)
            moving = lp_module.sway(live, lo, hi, carried, load_centre, HYDROELASTIC_MODULUS, reach, tower)
        if not moving.any():
            return [b.id for b, s in zip(structure.blocks, standing) if not s]
        standing &= ~moving


def test_edge_lines_taper_with_the_load_off_centre() -> None:
    # One 4 cm x 2 cm rectangle under single-support loads at increasing offsets along x: the y edges
    # (which run along x) shorten from 4 cm, through 16/27 of it at a quarter of the length off centre
    # (both branches of the formula meet there), towards 0 at the corner; a load beyond the rectangle
    # and a block on two supports keep the whole edge.
    offsets = np.array([0.0, 0.005, 0.01 - 1e-9, 0.01 + 1e-9, 0.019, 0.021])
    k = len(offsets)
    contacts = lp_module.Contacts(np.arange(k), np.full(k, -1), np.tile([-0.02, -0.01], (k, 1)),
                                  np.tile([0.02, 0.01], (k, 1)))
    load_centre = np.stack([offsets, np.zeros(k), np.full(k, 0.05)], axis=1)
    lines = lp_module.edge_lines(contacts, load_centre, k)
    assert lines[:, 0] == pytest.approx([0.02] * k)  # x edges (along y): the load is centred along them
    y_edges = lines[:, 1]
    assert y_edges[0] == pytest.approx(0.04) and np.all(np.diff(y_edges[:5]) < 0)
    assert y_edges[2] == pytest.approx(16 / 27 * 0.04, rel=1e-6) and y_edges[3] == pytest.approx(y_edges[2], rel=1e-6)
    assert y_edges[4] == pytest.approx(64 / 27 * 0.001) and y_edges[5] == pytest.approx(0.04)
    two_supports = lp_module.Contacts(np.zeros(2, dtype=int), np.full(2, -1), contacts.lo[:2], contacts.hi[:2])
    assert lp_module.edge_lines(two_supports, load_centre[[1]], 1) == pytest.approx(np.tile([0.02, 0.04], (2, 1)))


def test_lp_shortcuts_change_no_verdict(monkeypatch: pytest.MonkeyPatch) -> None:
    """Generated structures, and copies with a few blocks shifted 2 mm to 2 cm (many then fall), against
    the plain loop with every LP solved from HiGHS's slack basis (no warm start)."""
    generator = StructureGenerator(LIB)
    rng = np.random.default_rng(0)
    unstable = 0
    for seed in range(40):
        structure = generator.generate(seed)
        blocks = [Block(b.id, b.type, b.size, b.position.copy()) for b in structure.blocks]
        for b in rng.choice(blocks, size=min(3, len(blocks)), replace=False):
            b.position[0] += rng.choice([-1, 1]) * rng.uniform(0.002, 0.02)
        for candidate in (structure, Structure(blocks)):
            falling = lp_stability(candidate, LIB, validate=False).falling
            with monkeypatch.context() as cold:
                cold.setattr(lp_module, "_WARM_BLOCKS", 10**9)
                assert falling == _plain_lp_falling(candidate)
            unstable += bool(falling)
    assert unstable >= 10  # the shifted copies exercise the rounds after a collapse


def test_closed_form_equilibrium_is_sound_and_finds_most_standing_structures() -> None:
    """``balanced`` may only say a structure stands where the mechanism LP finds nothing moving; on the
    generator's standing structures it should spare the LP most of the time."""
    generator = StructureGenerator(LIB)
    rng = np.random.default_rng(1)
    certified = standing = 0
    for seed in range(60):
        structure = generator.generate(1000 + seed)
        if seed % 2:  # shifted copies put some contacts near or past their edges
            for b in rng.choice(structure.blocks, size=min(3, len(structure)), replace=False):
                b.position[rng.integers(2)] += rng.choice([-1, 1]) * rng.uniform(0.002, 0.02)
        lo, hi = structure.lo_hi()
        mass, n = block_masses(structure, LIB), len(structure)
        live = lp_module.between(support_contacts(lo, hi), np.ones(n, dtype=bool))
        carried, load_centre = carried_loads(live, lo, hi, mass)
        shrunk = lp_module.shrink(live, lp_module.knife_edge_margins(live, lo, hi, carried, load_centre,
                                                                     HYDROELASTIC_MODULUS))
        own = np.stack([mass / mass.mean(), np.zeros(n), np.zeros(n)], axis=1)
        stands = not lp_module.mechanism(shrunk, (lo + hi) / 2, own, np.ones(n, dtype=bool)).any()
        claimed = lp_module.balanced(shrunk, lo, hi, mass)
        assert stands or not claimed, f"seed {seed}: a closed-form equilibrium for a structure that moves"
        certified += claimed
        standing += stands
    assert standing >= 30 and certified >= 0.75 * standing


def test_friction_holds_the_frame_and_lets_blocks_tip(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without friction the frame's columns tip outward and the beam falls with them; with the simulator's
    friction (0.6) it stands. Friction cannot hold a block tipping over its support's edge."""
    assert lp_module.FRICTION == DEFAULT_SETTINGS.friction
    frame, _ = CASES["friction frame"]
    assert lp_stability(frame, LIB).stable
    assert lp_stability(frame, LIB, friction=0.0).falling == [3, 4, 5]
    with monkeypatch.context() as frictionless:  # the module default is what the judge uses
        frictionless.setattr(lp_module, "FRICTION", 0.0)
        assert lp_stability(frame, LIB).falling == [3, 4, 5]
    assert lp_stability(CASES["overhang, centre of mass beyond the edge"][0], LIB).falling == [1]


def test_friction_rows_let_a_block_slide_only_while_lifting() -> None:
    # One 4 cm cube on the table, its centre 2 cm above the contact: the rows are u . (n + mu d) >= 0
    # for the four pyramid generators at each corner.
    contacts = (np.array([0]), np.array([TABLE]), np.array([[-0.02, -0.02]]), np.array([[0.02, 0.02]]))
    start, index, value = lp_module._friction_rows(*contacts, np.array([[0.0, 0.0, 0.02]]), np.array([0.0]), 0.6)
    rows = np.zeros((len(start) - 1, 6))
    for r in range(len(rows)):
        rows[r, index[start[r]:start[r + 1]]] = value[start[r]:start[r + 1]]
    assert rows.shape == (16, 6)

    def admissible(vz=0.0, wx=0.0, wy=0.0, vx=0.0, vy=0.0, wz=0.0) -> bool:
        return bool((rows @ np.array([vz, wx, wy, vx, vy, wz]) >= -1e-12).all())

    assert not admissible(vx=1.0)  # sliding on the table
    assert admissible(vz=0.6, vx=1.0) and not admissible(vz=0.59, vx=1.0)  # sliding while lifting by mu
    assert not admissible(wz=1.0) and admissible(vz=0.12 * 0.2 + 1e-9, wz=0.2)  # twisting: corners slide
    # Tipping about the +x edge (rate about y, scaled by 0.1 m): the contact's corners move vertically
    # only once the centre moves with it (vx = -wy dz, vz = wy * 2 cm), so no friction is needed.
    assert admissible(vz=0.2, wy=-1.0, vx=-0.2) and not admissible(vz=0.2, wy=-1.0)


def test_closed_form_equilibrium_on_line_contacts() -> None:
    """Supports shrunk to lines carry their share too: a lintel centred between two line supports is held,
    one whose centre of mass lies beyond them is not (and the mechanism LP finds it moving)."""
    pillars_lo, pillars_hi = [[-0.06, -0.01, 0.0], [0.04, -0.01, 0.0]], [[-0.04, 0.01, 0.1], [0.06, 0.01, 0.1]]
    lines = lp_module.Contacts(np.array([2, 2, 0, 1]), np.array([0, 1, -1, -1]),
                               np.array([[-0.05, -0.01], [0.05, -0.01], [-0.06, -0.01], [0.04, -0.01]]),
                               np.array([[-0.05, 0.01], [0.05, 0.01], [-0.04, 0.01], [0.06, 0.01]]))
    mass = np.array([0.05, 0.05, 0.1])
    for lintel_end, held in ((0.06, True), (0.2, False)):  # the lintel from x = -0.06 to its end
        lo = np.array(pillars_lo + [[-0.06, -0.01, 0.1]])
        hi = np.array(pillars_hi + [[lintel_end, 0.01, 0.12]])
        assert lp_module.balanced(lines, lo, hi, mass) == held
        own = np.stack([mass / mass.mean(), np.zeros(3), np.zeros(3)], axis=1)
        assert lp_module.mechanism(lines, (lo + hi) / 2, own, np.ones(3, dtype=bool)).any() != held


def test_lp_empty_structure() -> None:
    result = lp_stability(Structure([]))
    assert result.stable and result.stability == 1.0 and result.falling == []


@pytest.mark.parametrize("seed", range(4))
def test_judges_agree_on_random_towers(seed: int) -> None:
    """Towers of 3 blocks with offsets at least 3 mm from the LP's knife edge."""
    rng = np.random.default_rng(seed)
    while True:
        structure = stack(
            *[
                (t, x, 0.0)
                for t, x in zip(rng.choice(["cube_l", "block", "cube_s"], 3), np.cumsum(rng.uniform(-0.025, 0.025, 3)))
            ]
        )
        lp = lp_stability(structure, LIB)
        nudged = [lp_stability(_shifted(structure, dx), LIB).falling for dx in (-0.003, 0.003)]
        if all(f == lp.falling for f in nudged):
            break
    assert simulate(structure, LIB).falling == lp.falling


def _shifted(structure: Structure, dx: float) -> Structure:
    """The structure with its top block moved ``dx`` along x."""
    blocks = [Block(b.id, b.type, b.size, b.position.copy()) for b in structure.blocks]
    blocks[-1].position[0] += dx
    return Structure(blocks)


# ---------------------------------------------------------------- validation


def test_interpenetration_names_both_blocks() -> None:
    structure = Structure(
        [Block(4, "cube_l", [0.05] * 3, [0, 0, 0.025]), Block(7, "cube_l", [0.05] * 3, [0.04, 0, 0.03])]
    )
    with pytest.raises(StructureError, match="interpenetrate.*4-7"):
        validate_structure(structure)
    for judge in (lp_stability, simulate):
        with pytest.raises(StructureError):
            judge(structure)


def test_small_overlaps_are_tolerated() -> None:
    # Side by side overlapping 0.5 mm, and stacked 0.5 mm into each other: rounding, not interpenetration.
    structure = Structure(
        [
            Block(0, "cube_l", [0.05] * 3, [0, 0, 0.025]),
            Block(1, "cube_l", [0.05] * 3, [0.0495, 0, 0.025]),
            Block(2, "cube_l", [0.05] * 3, [0, 0, 0.0745]),
        ]
    )
    validate_structure(structure)
    assert lp_stability(structure).stable
    contacts = support_contacts(*structure.lo_hi())
    assert sorted(zip(contacts.upper.tolist(), contacts.lower.tolist())) == [
        (0, -1),
        (1, -1),
        (2, 0),
        (2, 1),
    ]  # (2, 1): a 0.5 mm strip
    np.testing.assert_allclose(rest_heights(*structure.lo_hi(), contacts), [0, 0, 0.05])


def test_block_below_the_table() -> None:
    structure = Structure([Block(3, "cube_l", [0.05] * 3, [0, 0, 0.02])])
    with pytest.raises(StructureError, match=r"blocks 3: bottom below the table top \(by 5.0 mm\)"):
        validate_structure(structure)


def test_nan_position() -> None:
    structure = Structure(
        [Block(0, "cube_l", [0.05] * 3, [0, 0, 0.025]), Block(9, "cube_l", [0.05] * 3, [math.nan, 0, 0.1])]
    )
    with pytest.raises(StructureError, match="blocks 9: position or size is not a finite number"):
        check_structure(structure)


def test_floating_block_is_valid() -> None:
    validate_structure(Structure([Block(0, "cube_l", [0.05] * 3, [0, 0, 0.5])]))


def test_malformed_json(tmp_path) -> None:
    path = tmp_path / "bad.json"
    path.write_text('{"blocks": [', encoding="utf-8")
    with pytest.raises(StructureError, match="not valid JSON"):
        check_structure(path)


# ---------------------------------------------------------------- API


def test_check_structure_from_file(tmp_path) -> None:
    structure, _ = CASES["overhang, centre of mass beyond the edge"]
    path = tmp_path / "s.json"
    path.write_text(json.dumps(structure.to_dict()), encoding="utf-8")
    result = check_structure(path, LIB)
    assert set(result) == {"stable", "stability", "falling", "method", "seconds"}
    assert result["stable"] is False and result["falling"] == [1] and result["stability"] == 0.5
    assert result["method"] == "lp" and result["seconds"] > 0
    json.dumps(result)
    with pytest.raises(ValueError, match="unknown stability method"):
        check_structure(structure, method="pybullet")


def test_check_structure_sim_and_score() -> None:
    structure, _ = CASES["single block"]
    result = check_structure(structure, LIB, method="sim")
    assert result["method"] == "sim" and result["stable"] is True and result["falling"] == []
    assert stability_score(structure, LIB) == 1.0


def test_check_structure_strict(monkeypatch: pytest.MonkeyPatch) -> None:
    """`stackitup check --sim --strict` runs the strict check (STRICT_SETTINGS)."""
    import stackitup_drake.stability.sim as sim_module

    seen = []
    real = sim_module.simulate
    monkeypatch.setattr(sim_module, "simulate", lambda *a, **k: seen.append(a[2]) or real(*a, **k))
    structure, _ = CASES["single block"]
    result = check_structure(structure, LIB, method="strict")
    assert result["method"] == "strict" and result["stable"] is True and seen == [STRICT_SETTINGS]
    from stackitup_drake.cli import build_parser

    assert build_parser().parse_args(["check", "s.json", "--sim", "--strict"]).strict


def test_masses_from_library_else_density() -> None:
    structure = Structure(
        [Block(0, "cube_l", [0.05] * 3, [0, 0, 0.025]), Block(1, "unknown", [0.1, 0.1, 0.1], [0, 0, 0.1])]
    )
    np.testing.assert_allclose(block_masses(structure, LIB), [0.09, 0.6])
    np.testing.assert_allclose(block_masses(structure, None, density=1000), [0.125, 1.0])


def test_build_scene_for_reuse() -> None:
    structure, _ = CASES["bridge on two pillars"]
    scene = build_scene(structure, LIB)
    assert [b.name() for b in scene.bodies] == ["block0", "block1", "block2"]
    assert scene.plant.num_bodies() == 4  # the world (with the table) and three blocks
    assert scene.bodies[2].default_mass() == pytest.approx(LIB["long"].mass)


def test_unvalidated_interpenetrating_blocks_get_a_verdict_not_a_crash() -> None:
    """simulate(validate=False) inside search loops may meet a column sunk into a board: Drake must not
    abort on a collision box of negative width."""
    column, board = LIB["column"].size, LIB["board"].size
    structure = Structure([Block(0, "column", column, [-0.039, -0.009, 0.05]), Block(1, "board", board, [0.0, 0.0, 0.01])])
    result = simulate(structure, LIB, validate=False)
    assert len(result.displacement) == 2


def test_a_scene_of_thirty_blocks_simulates() -> None:
    """A half-space table on any body but the world's crashed Drake's broad phase (a segfault) once the
    scene held about 15 geometries: the judges' table is on the world body."""
    size = LIB["cube_s"].size
    row = Structure([Block(i, "cube_s", size, [0.05 * i - 0.75, 0.0, size[2] / 2]) for i in range(30)])
    scene = build_scene(row, LIB)
    assert scene.plant.num_bodies() == 31
    result = simulate(row, LIB, replace(DEFAULT_SETTINGS, duration=0.05))
    assert result.stable
