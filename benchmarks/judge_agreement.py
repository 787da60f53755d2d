"""Agreement of the two stability judges (LP vs Drake simulation) on random block structures.

    python benchmarks/judge_agreement.py --n 500 --seed 0 --workers 2 [--source patterns] [--verdicts FILE]
    python benchmarks/judge_agreement.py --knife-edge     # the measurement behind lp.py's knife-edge model
    python benchmarks/judge_agreement.py --tower-tops     # the knife edge of tall towers' top blocks
    python benchmarks/judge_agreement.py --off-centre     # the knife edge of loads off-centre along the edge
    python benchmarks/judge_agreement.py --lp-timings     # only the LP's timings (also printed after the table)
    ... --sim-time-step 5e-4                              # any of them with another simulation time step

Two sources of structures, from the default library, about half of each perturbed (1-3 blocks shifted
horizontally by 2 mm to 2 cm) so that many sit near a knife edge:

- ``mixed`` (default): walls and rows of bridges of 2-30 blocks, towers of 2-12 random blocks (a third
  with one block placed anywhere up to past its support's edge) and cantilevers of 3-8; the unperturbed
  ones are as built, stable or not, and only LP-stable ones are perturbed.
- ``patterns``: the stability-pattern generator's structures of 2-30 blocks (synth/generator.py), the
  kind the grounding search judges; the unperturbed ones are LP-stable by construction.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.errors import StructureError
from stackitup_drake.io import write_json_atomic
from stackitup_drake.stability.geometry import validate_structure
from stackitup_drake.stability.lp import KNIFE_EDGE_BASE, KNIFE_EDGE_PDELTA, lp_stability
from stackitup_drake.stability.sim import SimSettings, simulate

LIBRARY = BlockLibrary.default()
SIM = SimSettings()  # --sim-time-step replaces it (in every worker: the pools fork after main sets it)
Source = Callable[[np.random.Generator], tuple[str, Structure]]


# ---------------------------------------------------------------- random structures


def drop(blocks: list[Block], type_name: str, x: float, y: float) -> Block:
    """Add a block of ``type_name`` centred at (x, y), resting on whatever is highest beneath it."""
    size = np.array(LIBRARY[type_name].size)
    lo, hi = np.array([x, y]) - size[:2] / 2, np.array([x, y]) + size[:2] / 2
    bottom = max(
        [b.hi[2] for b in blocks if (np.minimum(hi, b.hi[:2]) - np.maximum(lo, b.lo[:2]) > 0).all()], default=0.0
    )
    block = Block(len(blocks), type_name, size, [x, y, bottom + size[2] / 2])
    blocks.append(block)
    return block


def _offset(rng: np.random.Generator, half_width: float, risky: bool) -> float:
    """A horizontal offset of a block on its support: well inside, or (risky) anywhere up to past the edge."""
    return float(rng.uniform(-1.1, 1.1) * half_width if risky else rng.normal(0, 0.2 * half_width))


# Single towers stop at 12 blocks: taller ones of random blocks are nothing like the structures sketches
# describe, and merely topple.
TALLEST = 12


def tower(rng: np.random.Generator, n: int) -> Structure:
    """A stack of random blocks; at most one of them (a third of the time) placed anywhere up to past the edge."""
    n = min(n, TALLEST)
    risky = int(rng.integers(1, n)) if n > 1 and rng.random() < 0.35 else -1
    blocks: list[Block] = []
    x = y = 0.0
    for k in range(n):
        under = blocks[-1].size / 2 if blocks else np.zeros(3)
        x, y = x + _offset(rng, under[0], k == risky), y + _offset(rng, under[1], False)
        drop(blocks, rng.choice(["cube_s", "cube_l", "block", "column", "bar", "board"]), x, y)
    return Structure(blocks)


def wall(rng: np.random.Generator, n: int) -> Structure:
    """Courses of one brick type, in stack bond, running bond or an odd overlap, at most 6 courses."""
    brick = rng.choice(["block", "cube_l", "cube_s", "bar"])
    width = LIBRARY[brick].size[0]
    per_course = max(int(np.ceil(n / 6)), int(rng.integers(2, 7)))
    bond = rng.choice([0.0, 0.5, rng.uniform(0.2, 0.8)])
    blocks: list[Block] = []
    for k in range(n):
        course, slot = divmod(k, per_course)
        drop(blocks, brick, (slot + bond * (course % 2)) * width, 0.0)
    return Structure(blocks)


def bridge(rng: np.random.Generator, n: int) -> Structure:
    """Bridges of two pillars and a beam, up to 3 stacked on each other, the stacks side by side."""
    blocks: list[Block] = []
    base_x = 0.0
    while len(blocks) < n:
        for _ in range(int(rng.integers(1, 4))):
            beam = rng.choice(["long", "board", "bar"])
            span = LIBRARY[beam].size[0] * rng.uniform(0.45, 0.85)
            pillar = rng.choice(["cube_s", "cube_l", "column", "block", "tall"])
            counts = rng.integers(1, 3, size=2) if rng.random() < 0.1 else np.full(2, rng.integers(1, 3))
            for x, count in zip((base_x - span / 2, base_x + span / 2), counts):
                for _ in range(int(count)):
                    drop(blocks, pillar, x + rng.normal(0, 0.003), 0.0)
            drop(blocks, beam, base_x + rng.normal(0, 0.01), 0.0)
        base_x += 0.3
    return Structure(blocks[:n])


def cantilever(rng: np.random.Generator, n: int) -> Structure:
    """A beam overhanging a pillar, balanced by up to 5 loads: each goes on the back end while the beam and
    its loads lean forward over the pillar's centre, else on the overhang."""
    blocks: list[Block] = []
    pillar = rng.choice(["cube_l", "tall", "column", "block"])
    for _ in range(int(rng.integers(1, 3))):
        drop(blocks, pillar, 0.0, 0.0)
    beam = rng.choice(["long", "board", "bar"])
    half = LIBRARY[beam].size[0] / 2
    beam_x = rng.uniform(0.1, 0.5) * half
    loads = [drop(blocks, beam, beam_x, 0.0)]
    for _ in range(min(n - len(blocks), 5)):
        mass = np.array([LIBRARY[b.type].mass for b in loads])
        lean = np.dot(mass, [b.position[0] for b in loads]) / mass.sum()
        side = -1 if lean > 0 else 1
        x = beam_x + side * rng.uniform(0.3, 0.95) * half
        loads.append(drop(blocks, rng.choice(["cube_s", "cube_l", "block"]), x, 0.0))
    return Structure(blocks)


FAMILIES = {"tower": tower, "wall": wall, "bridge": bridge, "cantilever": cantilever}


def perturb(rng: np.random.Generator, structure: Structure, tries: int = 20) -> Structure | None:
    """The structure with a few blocks shifted horizontally by 2 mm to 2 cm (None if every try collides)."""
    for _ in range(tries):
        blocks = [Block(b.id, b.type, b.size.copy(), b.position.copy()) for b in structure.blocks]
        for b in rng.choice(blocks, size=int(rng.integers(1, min(3, len(blocks)) + 1)), replace=False):
            axis = 1 if rng.random() < 0.25 else 0  # mostly in the sketch's plane
            b.position[axis] += rng.choice([-1, 1]) * np.exp(rng.uniform(np.log(0.002), np.log(0.02)))
        candidate = Structure(blocks)
        try:
            validate_structure(candidate)
        except StructureError:
            continue
        return candidate
    return None


def random_structure(rng: np.random.Generator, min_blocks: int = 2, max_blocks: int = 30) -> tuple[str, Structure]:
    """One random structure and its family; about half are perturbed LP-stable structures."""
    while True:
        family = rng.choice(list(FAMILIES))
        n = int(np.exp(rng.uniform(np.log(min_blocks), np.log(max_blocks + 1))))
        structure = FAMILIES[family](rng, n)
        if rng.random() < 0.5:
            return str(family), structure
        if lp_stability(structure, LIBRARY).stable:  # else draw again: perturb only stable structures
            shaken = perturb(rng, structure)
            if shaken is not None:
                return f"{family}+shift", shaken


_PATTERN_GENERATOR = None


def _pattern_generator():
    """The stability-pattern generator (synth/generator.py), one per worker process."""
    global _PATTERN_GENERATOR
    if _PATTERN_GENERATOR is None:
        from stackitup_drake.synth.generator import StructureGenerator

        _PATTERN_GENERATOR = StructureGenerator(LIBRARY)
    return _PATTERN_GENERATOR


def pattern_structure(rng: np.random.Generator) -> tuple[str, Structure]:
    """One stability-pattern structure (the generator's), perturbed half of the time."""
    while True:
        structure = _pattern_generator().generate(rng)
        if rng.random() < 0.5:
            return "patterns", structure
        shaken = perturb(rng, structure)
        if shaken is not None:
            return "patterns+shift", shaken


SOURCES: dict[str, Source] = {"mixed": random_structure, "patterns": pattern_structure}


# ---------------------------------------------------------------- knife edge (tunes lp.py's margin model)

KNIFE_CASES = [  # (base type, top type, blocks stacked on top, axis of the offset)
    ("cube_l", "cube_l", 1, 0),
    ("cube_l", "cube_l", 2, 0),
    ("cube_l", "cube_l", 4, 0),
    ("cube_l", "cube_s", 1, 0),
    ("cube_l", "cube_s", 3, 0),
    ("cube_s", "cube_s", 1, 0),
    ("cube_s", "cube_s", 3, 0),
    ("block", "block", 1, 0),
    ("block", "block", 3, 0),
    ("block", "block", 1, 1),
    ("block", "block", 3, 1),
    ("cube_l", "tall", 1, 0),
    ("tall", "cube_l", 1, 0),
    ("tall", "board", 1, 0),
    ("cube_l", "bar", 1, 0),
    ("cube_l", "bar", 2, 0),
    ("board", "cube_l", 1, 1),
    ("board", "cube_l", 2, 0),
    ("tall", "tall", 1, 0),
    ("column", "column", 1, 0),
    ("column", "column", 3, 0),
    ("cube_l", "board", 1, 1),
    ("cube_l", "long", 1, 1),
]


def offset_stack(base: str, top: str, k: int, axis: int, inside: float, along: float = 0.0) -> Structure:
    """``k`` blocks of type ``top`` stacked on a ``base`` block, their centres ``inside`` m in from its edge
    and ``along`` m off its centre along that edge."""
    base_size, top_size = np.array(LIBRARY[base].size), np.array(LIBRARY[top].size)
    blocks = [Block(0, base, base_size, [0, 0, base_size[2] / 2])]
    x = np.zeros(2)
    x[axis] = base_size[axis] / 2 - inside
    x[1 - axis] = along
    for i in range(k):
        blocks.append(Block(i + 1, top, top_size, [x[0], x[1], base_size[2] + top_size[2] * (i + 0.5)]))
    return Structure(blocks)


def knife_edge(stands: Callable[[float], bool], resolution: float = 1e-4) -> float:
    """The smallest distance inside the edge at which ``stands(distance)`` holds, by bisection."""
    lo, hi = 0.0, 0.004
    while not stands(hi):
        lo, hi = hi, 2 * hi
    while hi - lo > resolution:
        mid = (lo + hi) / 2
        lo, hi = (lo, mid) if stands(mid) else (mid, hi)
    return (lo + hi) / 2


def both_knife_edges(structure_at: Callable[[float], Structure]) -> tuple[float, float]:
    """The knife edge (m) of the simulator and of the LP for the structures ``structure_at(distance)``."""
    sim = knife_edge(lambda d: simulate(structure_at(d), LIBRARY, SIM).stable)
    lp = knife_edge(lambda d: lp_stability(structure_at(d), LIBRARY).stable, resolution=1e-5)
    return sim, lp


def _knife_row(case: tuple[str, str, int, int]) -> tuple[float, float]:
    return both_knife_edges(lambda d: offset_stack(*case, d))


def measure_cases(row: Callable, cases: list, workers: int, desc: str) -> list[tuple[float, float]]:
    """``row`` of every case, in ``workers`` processes, with a progress bar."""
    with multiprocessing.Pool(workers) as pool:
        return list(tqdm(pool.imap(row, cases), total=len(cases), desc=desc))


def run_knife_edge(workers: int) -> None:
    rows = measure_cases(_knife_row, KNIFE_CASES, workers, "knife edges")
    sim, lp = (np.array(v) * 1000 for v in zip(*rows))
    print(f"{'stack':30s} {'sim mm':>7s} {'LP mm':>7s}")
    for case, s, p in zip(KNIFE_CASES, sim, lp):
        name = f"{case[2]} {case[1]} on {case[0]}, {'xy'[case[3]]}"
        print(f"{name:30s} {s:7.2f} {p:7.2f}")
    err = lp - sim
    print(
        f"LP - sim: mean {err.mean():+.2f} mm, RMS {np.sqrt((err**2).mean()):.2f} mm, max |.| {abs(err).max():.2f} mm"
    )
    print(
        f"one constant margin ({sim.mean():.2f} mm): RMS {sim.std():.2f} mm, "
        f"max |.| {abs(sim - sim.mean()).max():.2f} mm"
    )
    # Refit: the margin is linear in the P-delta term, which is the LP margin less its base.
    term = (lp - KNIFE_EDGE_BASE * 1000) / KNIFE_EDGE_PDELTA
    (base, pdelta), *_ = np.linalg.lstsq(np.stack([np.ones_like(term), term], axis=1), sim, rcond=None)
    print(f"least-squares fit: KNIFE_EDGE_BASE = {base / 1000:.3g}, KNIFE_EDGE_PDELTA = {pdelta:.3g}")


# ---------------------------------------------------------------- tower tops

# (blocks from the table up, axis of the top block's offset): a straight tower whose top block is moved
# towards its support's edge. The LP's knife edge there is that of a short stack; the simulator's grows
# with the stack of short blocks below (at 1 ms steps; see the README).
TOWER_TOP_CASES = [
    (["cube_s"] * 2, 0),
    (["cube_s"] * 4, 0),
    (["cube_s"] * 8, 0),
    (["cube_s"] * 12, 0),
    (["cube_s"] * 16, 0),
    (["column"] * 2 + ["cube_s"], 0),
    (["column"] * 4 + ["cube_s"], 0),
    (["column", "cube_s"] * 4 + ["cube_s"], 0),
    (["tall"] * 3 + ["cube_s"], 0),
    (["cube_l"] * 6 + ["cube_s"], 0),
    (["cube_l"] * 9 + ["cube_s"], 0),
    (["bar"] * 8 + ["cube_s"], 1),
    (["cube_s"] * 12 + ["cube_l"], 0),
]


def tower_top(types: list[str], axis: int, inside: float) -> Structure:
    """A straight tower of ``types``, its top block's centre ``inside`` m in from its support's edge."""
    blocks, z = [], 0.0
    for i, t in enumerate(types):
        size = np.array(LIBRARY[t].size)
        position = np.array([0.0, 0.0, z + size[2] / 2])
        if i == len(types) - 1:
            position[axis] = LIBRARY[types[-2]].size[axis] / 2 - inside
        blocks.append(Block(i, t, size, position))
        z += size[2]
    return Structure(blocks)


def _tower_top_row(case: tuple[list[str], int]) -> tuple[float, float]:
    return both_knife_edges(lambda d: tower_top(*case, d))


def run_tower_tops(workers: int) -> None:
    rows = measure_cases(_tower_top_row, TOWER_TOP_CASES, workers, "tower tops")
    print(f"knife edge of a tower's top block, mm inside its support's edge (sim step {SIM.time_step * 1000:g} ms)")
    print(f"{'tower (table up)':34s} {'height cm':>9s} {'sim mm':>7s} {'LP mm':>7s}")
    for (types, axis), (sim, lp) in zip(TOWER_TOP_CASES, rows):
        height = 100 * sum(LIBRARY[t].size[2] for t in types[:-1])
        name = f"{len(types) - 1} x {'/'.join(dict.fromkeys(types[:-1]))} + {types[-1]}, {'xy'[axis]}"
        print(f"{name:34s} {height:9.0f} {1000 * sim:7.2f} {1000 * lp:7.2f}")


# ---------------------------------------------------------------- loads off-centre along the edge

# (base type, top type, blocks stacked on top, shift in mm along y): the top stack moves towards the base's
# x edge while shifted along that edge, so that it overhangs in y too and its load presses off the centre
# of the contact rectangle's edge (the taper of stability/lp.py's edge_lines).
OFF_CENTRE_CASES = [
    ("cube_l", "cube_l", 1, 0),
    ("cube_l", "cube_l", 1, 10),
    ("cube_l", "cube_l", 1, 15),
    ("cube_l", "cube_l", 1, 20),
    ("cube_l", "cube_l", 2, 15),
    ("tall", "cube_l", 1, 0),
    ("tall", "cube_l", 1, 8),
    ("tall", "cube_l", 1, 14),
    ("cube_l", "block", 1, 15),
]


def _off_centre_row(case: tuple[str, str, int, float]) -> tuple[float, float]:
    base, top, k, shift_mm = case
    return both_knife_edges(lambda d: offset_stack(base, top, k, 0, d, along=shift_mm / 1000))


def run_off_centre(workers: int) -> None:
    rows = measure_cases(_off_centre_row, OFF_CENTRE_CASES, workers, "off-centre knife edges")
    print(f"knife edge along x, mm inside the base's edge (sim step {SIM.time_step * 1000:g} ms)")
    print(f"{'stack':34s} {'e / L':>6s} {'sim mm':>7s} {'LP mm':>7s}")
    for (base, top, k, shift), (sim, lp) in zip(OFF_CENTRE_CASES, rows):
        half_base, half_top = LIBRARY[base].size[1] / 2, LIBRARY[top].size[1] / 2
        lo, hi = max(-half_base, shift / 1000 - half_top), min(half_base, shift / 1000 + half_top)
        off = abs(shift / 1000 - (lo + hi) / 2) / (hi - lo)  # the load's offset along the edge / its length
        name = f"{k} {top} on {base}, shifted {shift:g} mm"
        print(f"{name:34s} {off:6.2f} {1000 * sim:7.2f} {1000 * lp:7.2f}")


# ---------------------------------------------------------------- agreement


@dataclass(frozen=True)
class Verdicts:
    index: int
    family: str
    structure: Structure
    lp_falling: frozenset[int]
    sim_falling: frozenset[int]
    sim_cpu: float


def judge(task: tuple[int, int, Source]) -> Verdicts:
    seed, index, source = task
    family, structure = source(np.random.default_rng([seed, index]))
    lp = lp_stability(structure, LIBRARY)
    sim = simulate(structure, LIBRARY, SIM)
    return Verdicts(index, family, structure, frozenset(lp.falling), frozenset(sim.falling), sim.cpu_seconds)


def agreement_table(results: list[Verdicts]) -> str:
    """Per family: structures and blocks on which the judges agree, and how they disagree."""
    head = (
        f"{'family':18s} {'structs':>7s} {'agree':>7s} {'LP-only stable':>14s} {'sim-only stable':>15s}"
        f" {'blocks':>7s} {'agree':>7s} {'LP-only stays':>13s} {'sim-only stays':>14s}"
    )
    lines = [head, "-" * len(head)]
    groups = sorted({r.family for r in results}) + ["all"]
    for family in groups:
        rs = [r for r in results if family in ("all", r.family)]
        lp_ok = np.array([not r.lp_falling for r in rs])
        sim_ok = np.array([not r.sim_falling for r in rs])
        n_blocks = sum(len(r.structure) for r in rs)
        lp_only = sum(len(r.sim_falling - r.lp_falling) for r in rs)  # LP says stays, sim says falls
        sim_only = sum(len(r.lp_falling - r.sim_falling) for r in rs)
        lines.append(
            f"{family:18s} {len(rs):7d} {100 * (lp_ok == sim_ok).mean():6.1f}% {(lp_ok & ~sim_ok).sum():14d}"
            f" {(~lp_ok & sim_ok).sum():15d} {n_blocks:7d} {100 * (1 - (lp_only + sim_only) / n_blocks):6.1f}%"
            f" {lp_only:13d} {sim_only:14d}"
        )
    return "\n".join(lines)


def lp_timings(seed: int, sizes: tuple[int, ...] = (5, 10, 30, 100), count: int = 20, repeats: int = 5) -> str:
    """Median and 90th-percentile LP wall time over ``count`` random structures of exactly each size
    (towers only up to TALLEST blocks, so the larger sizes are walls and bridges), and the medians over
    the structures that stand and those that do not (the latter take two or more LP rounds); the last
    column times the LP as the search loops call it, on structures they built (``validate=False``).
    A last row times the stability-pattern generator's structures of 28-30 blocks, half of them shifted as
    in the agreement benchmark: the kind the grounding search judges."""
    rng = np.random.default_rng(seed)
    lines = [f"{'blocks':>10s} {'median ms':>9s} {'p90 ms':>7s} {'unstable':>8s} {'stable: median':>14s} "
             f"{'unstable: median':>16s} {'unvalidated: median':>19s}"]
    rows = [(str(n), [_random_family(rng, n) for _ in range(count)]) for n in sizes]
    rows.append(("28-30 pat.", _pattern_structures(rng, 28, 30, count)))
    for label, structures in rows:
        times, stands, unvalidated = [], [], []
        for structure in structures:
            stable = lp_stability(structure, LIBRARY).stable
            for _ in range(repeats):
                start = time.perf_counter()
                lp_stability(structure, LIBRARY)
                times.append(time.perf_counter() - start)
                stands.append(stable)
                start = time.perf_counter()
                lp_stability(structure, LIBRARY, validate=False)
                unvalidated.append(time.perf_counter() - start)
        ms, stands = 1000 * np.array(times), np.array(stands)
        by = [f"{np.median(ms[stands == s]):.2f}" if (stands == s).any() else "-" for s in (True, False)]
        lines.append(f"{label:>10s} {np.median(ms):9.2f} {np.percentile(ms, 90):7.2f} "
                     f"{(~stands).sum() // repeats:5d}/{len(structures)} {by[0]:>14s} {by[1]:>16s} "
                     f"{1000 * np.median(unvalidated):19.2f}")
    return "\n".join(lines)


def _random_family(rng: np.random.Generator, n: int) -> Structure:
    families = ["tower", "wall", "bridge"] if n <= TALLEST else ["wall", "bridge"]
    return FAMILIES[rng.choice(families)](rng, n)


def _pattern_structures(rng: np.random.Generator, fewest: int, most: int, count: int) -> list[Structure]:
    """``count`` generator structures of ``fewest`` to ``most`` blocks, every other one shifted (perturb)."""
    structures: list[Structure] = []
    while len(structures) < count:
        try:
            structure = _pattern_generator().generate(int(rng.integers(2**31)), n_blocks=most)
        except RuntimeError:
            continue
        if len(structure) < fewest:  # the size asked for is a target the generator often falls short of
            continue
        shaken = perturb(rng, structure) if len(structures) % 2 else structure
        structures.append(shaken if shaken is not None else structure)
    return structures


def run_agreement(n: int, seed: int, workers: int, source: Source = random_structure, dump: str | None = None,
                  verdicts: str | None = None) -> None:
    """The agreement table and timings; ``verdicts``: also append each structure with both judges' falling
    blocks to this JSON-lines file as it is judged (a cache for trying fast-judge rules without rerunning
    the simulations); structures of this seed already in the file are not simulated again, only judged
    again by the LP (milliseconds), so the table is always that of the current LP."""
    results = []
    if verdicts and Path(verdicts).exists():
        for line in Path(verdicts).read_text().splitlines():
            v = json.loads(line)
            if v["seed"] == seed and v["index"] < n and v.get("time_step", 1e-3) == SIM.time_step:
                structure = Structure.from_dict(v["structure"])
                lp_falling = frozenset(lp_stability(structure, LIBRARY).falling)
                results.append(Verdicts(v["index"], v["family"], structure, lp_falling, frozenset(v["sim_falling"]),
                                        float("nan")))
    done = {r.index for r in results}
    tasks = [(seed, i, source) for i in range(n) if i not in done]
    out = open(verdicts, "a") if verdicts else None
    try:
        with multiprocessing.Pool(workers) as pool:
            for r in tqdm(pool.imap_unordered(judge, tasks), total=n, initial=len(done), desc="structures"):
                results.append(r)
                if out:
                    out.write(json.dumps({"seed": seed, "index": r.index, "family": r.family,
                                          "time_step": SIM.time_step, "lp_falling": sorted(r.lp_falling),
                                          "sim_falling": sorted(r.sim_falling), "sim_cpu": round(r.sim_cpu, 3),
                                          "structure": r.structure.to_dict()}) + "\n")
                    out.flush()
    finally:
        if out:
            out.close()
    results.sort(key=lambda r: r.index)
    sizes = [len(r.structure) for r in results]
    print(f"{n} structures (seed {seed}), {sum(sizes)} blocks, {min(sizes)}-{max(sizes)} per structure")
    print(Counter(r.family for r in results))
    print(agreement_table(results))
    judged = [(r.sim_cpu, len(r.structure)) for r in results if np.isfinite(r.sim_cpu)]
    if judged:
        cpu, blocks = np.array(judged).T
        print(f"sim CPU (the {len(judged)} structures simulated in this run): {cpu.sum() / blocks.sum():.3f} s per "
              f"block (total {cpu.sum():.0f} s; worst structure {(cpu / blocks).max():.2f} s per block)")
    print(lp_timings(seed))
    for r in results:
        if r.lp_falling != r.sim_falling:
            print(
                f"disagree #{r.index} {r.family} ({len(r.structure)} blocks): LP falling {sorted(r.lp_falling)}, "
                f"sim falling {sorted(r.sim_falling)}"
            )
            if dump:
                write_json_atomic(Path(dump) / f"disagree_{seed}_{r.index}.json", r.structure.to_dict())


def main() -> None:
    global SIM
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--n", type=int, default=500, help="number of random structures")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2, help="processes judging in parallel")
    parser.add_argument("--dump", help="write the structures the judges disagree on to this folder")
    parser.add_argument("--verdicts", help="append every structure and both judges' verdicts to this JSON-lines file")
    parser.add_argument("--source", choices=sorted(SOURCES), default="mixed", help="where structures come from")
    parser.add_argument("--knife-edge", action="store_true", help="measure the knife edge of both judges")
    parser.add_argument("--tower-tops", action="store_true", help="measure the knife edge of tall towers' top blocks")
    parser.add_argument("--off-centre", action="store_true",
                        help="measure the knife edge of loads off-centre along the edge")
    parser.add_argument("--lp-timings", action="store_true", help="only the LP timings (no simulation)")
    parser.add_argument("--sim-time-step", type=float, default=SIM.time_step,
                        help=f"the simulation judge's time step in s (default {SIM.time_step:g})")
    args = parser.parse_args()
    SIM = SimSettings(time_step=args.sim_time_step)
    if args.lp_timings:
        print(lp_timings(args.seed))
    elif args.knife_edge:
        run_knife_edge(args.workers)
    elif args.tower_tops:
        run_tower_tops(args.workers)
    elif args.off_centre:
        run_off_centre(args.workers)
    else:
        run_agreement(args.n, args.seed, args.workers, SOURCES[args.source], dump=args.dump, verdicts=args.verdicts)


if __name__ == "__main__":
    main()
