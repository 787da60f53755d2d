"""The fast stability judge: rigid-block static equilibrium as a linear program (Whiting et al. 2009).

Every support rectangle (see geometry.py) carries compression-only vertical forces at its four corners.
With gravity the only load and frictionless side faces, each block needs three equations: vertical force
and the two tipping moments about its centre of mass; the horizontal ones hold trivially.

The structure stands iff A f = w has a solution f >= 0. Rather than solve that and then look for the
reason, we solve its Farkas dual, Livesley's mechanism LP (Livesley 1978):

    min w'y  s.t.  A'y >= 0,  -1 <= y <= 1,

where y holds each block's vertical velocity and two tipping rates and A'y >= 0 says no contact corner
interpenetrates. The optimum is 0 when the structure stands; otherwise y is a collapse mechanism and the
blocks with nonzero y are falling. Blocks that rested only on falling blocks may stay put in that first
mechanism (separation costs nothing), so the falling blocks are taken away and the rest judged again
until nothing more moves: a block that loses its support falls with it.

Where that finds a mechanism in which a block rests on a moving support and on another, the groups
concerned are judged again with the simulator's Coulomb friction at the support contacts (six
velocities per block, a friction pyramid at each corner; see ``mechanism``): two stacks leaning apart
under a lintel stand when friction under the lintel holds their tops.

Two corrections make the rigid model agree with the simulator's compliant blocks: support rectangles
shrink by a knife-edge margin that grows with the load on the edge as the block tips over it (and with
how far off-centre along the edge it presses, ``edge_lines``), and towers that pass the LP are checked for
swaying over as a whole (``sway``).

Shortcuts leave every verdict as the plain loop gives it (tests/test_stability.py compares them):
a structure for which one load distribution can be written down that presses every contact inside its
rectangle stands without an LP (``balanced``, a sufficient certificate: it finds 9 in 10 of the standing
generator structures); towers, blocks on one support carrying only such blocks, are judged in closed form
and enter the LP as point loads (``condense``); a tower whose load tips over one of its joints drops what
stands on that joint without an LP where the rest stands without it (``tipping_towers``); after a
collapse, only the groups of blocks resting on each other that lost a block are judged again
(``_judged``); and larger LPs start the simplex from nothing moving (``_resting_corners``).
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import highspy
import numpy as np

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.contacts import TABLE, Contacts, support_contacts
from stackitup_drake.stability.geometry import (
    DEFAULT_DENSITY,
    GRAVITY,
    HYDROELASTIC_MODULUS,
    block_masses,
    carried_loads,
    upward_closure,
    validate_boxes,
)

# The knife edge. Rigid blocks tip when their centre of mass passes a support edge; the simulator's
# compliant blocks tip earlier, by the distance at which the contact under a load W with its centre of
# mass h above the contact can no longer resist the load's lean (a P-delta instability on an elastic
# foundation of depth D and modulus E, contact line length L, shortened where the load is off-centre along
# the edge, see edge_lines):
#     margin = KNIFE_EDGE_BASE + KNIFE_EDGE_PDELTA * cbrt(W h D / (E L)).
# Every support rectangle is shrunk by that margin on each side. Fitted to the simulator's knife edge,
# bisected to 0.1 mm for 23 stacks of 1-4 blocks of 7 types on 6 base types (benchmarks/judge_agreement.py
# --knife-edge): the simulator's knife edge is 0.7-2.8 mm, this model misses it by 0.08 mm RMS (at most
# 0.18 mm) where one constant margin misses it by 0.55 mm RMS (at most 1.3 mm).
KNIFE_EDGE_BASE = 0.20e-3
KNIFE_EDGE_PDELTA = 1.71
# Moment arms are divided by this length so that tipping rates and vertical velocities share one scale.
_LENGTH_SCALE = 0.1
# Coulomb friction at the support contacts: the simulator's (SimSettings.friction, wood on wood).
FRICTION = 0.6
_STRIP = 1e-6  # m: the width of a line contact in the friction LP
_MOVING_TOL = 1e-7  # |y| above this (y is in [-1, 1]) is a moving block
_WORK_TOL = 1e-9  # an optimum above -_WORK_TOL (weights are normalised to mean 1) means nothing moves
_INSIDE_TOL = 1e-9  # m: a tower's load this close to its support rectangle is on it
_BALANCE_TOL = 1e-12  # m: rounding in balanced()'s pressure points (a line contact's is exactly on it)


@dataclass(frozen=True)
class LPResult:
    """The LP judge's verdict: ``falling`` holds block ids, ``stability`` the fraction that stand."""

    stable: bool
    stability: float
    falling: list[int]


def lp_stability(
    structure: Structure,
    library: BlockLibrary | None = None,
    *,
    density: float = DEFAULT_DENSITY,
    modulus: float = HYDROELASTIC_MODULUS,
    friction: float | None = None,
    margin: float = 0.0,
    validate: bool = True,
) -> LPResult:
    """Judge ``structure`` by static equilibrium; masses from ``library`` types, else ``density``.
    ``modulus`` is the simulator's hydroelastic modulus whose knife edge the LP reproduces, ``friction``
    its Coulomb friction at the support contacts (default FRICTION; 0: vertical forces only). ``margin``
    (m) shrinks every support rectangle by that much more than the knife edge on each side: a structure
    that stands with it stands with every load at least ``margin`` inside its tipping edges."""
    lo, hi = structure.lo_hi()
    ids = np.array(structure.ids)
    if validate:
        validate_boxes(ids, lo, hi)
    n = len(structure)
    if n == 0:
        return LPResult(stable=True, stability=1.0, falling=[])
    mass = block_masses(structure, library, density)
    centre = (lo + hi) / 2
    contacts = support_contacts(lo, hi)
    standing = np.ones(n, dtype=bool)
    collapse = None  # the contacts and the moving blocks of the last round
    weight = mass / mass.mean()
    while True:
        live = supported(contacts, standing)
        carried, load_centre = carried_loads(live, lo, hi, mass)
        line = edge_lines(live, load_centre, n)
        shrunk = shrink(live, knife_edge_margins(live, lo, hi, carried, load_centre, modulus, line) + margin)
        reach = upward_closure(live, n)
        tower = towers(live, reach, n)
        tipping = tipping_towers(shrunk, load_centre, tower)
        if tipping.any():
            moving = reach[tipping].any(axis=0)  # what stands on the tipping joints
            # Where each tower tips at one joint and the rest stands without what is on it, that is the
            # mechanism; otherwise the full LP decides which of them fall.
            if not (_lone_joints(reach, tipping) and balanced(between(shrunk, standing & ~moving), lo, hi, mass)):
                moving = mechanism(shrunk, centre, _own_loads(weight), _judged(standing, collapse, n), lo[:, 2],
                                   friction)
        elif balanced(shrunk, lo, hi, mass):  # an equilibrium in closed form: nothing moves
            moving = np.zeros(n, dtype=bool)
        else:
            rest, load = condense(shrunk, centre, weight, carried / mass.mean(), load_centre, tower)
            moving = mechanism(rest, centre, load, _judged(standing, collapse, n) & ~tower, lo[:, 2], friction)
        if not moving.any():
            moving = sway(live, lo, hi, carried, load_centre, modulus, reach, tower, line, margin)
        if not moving.any():
            break
        collapse = live, moving
        standing &= ~moving
    return LPResult(stable=bool(standing.all()), stability=float(standing.mean()), falling=ids[~standing].tolist())


def supported(contacts: Contacts, standing: np.ndarray) -> Contacts:
    """The contacts between standing blocks, after taking away (from ``standing``, in place) every block
    left resting on nothing, and then those resting only on them, and so on."""
    while True:
        live = between(contacts, standing)
        loose = standing & (np.bincount(live.upper, minlength=len(standing)) == 0)
        if not loose.any():
            return live
        standing &= ~loose


def groups(contacts: Contacts, n: int) -> np.ndarray:
    """(N,) label of each block's group: the connected components of blocks resting on each other."""
    linked = np.eye(n)
    on_block = contacts.lower != TABLE
    linked[contacts.upper[on_block], contacts.lower[on_block]] = 1
    linked[contacts.lower[on_block], contacts.upper[on_block]] = 1
    while True:  # each squaring doubles the length of the paths covered
        wider = np.minimum(linked @ linked, 1.0)
        if np.array_equal(wider, linked):
            return linked.argmax(axis=1)  # the lowest index in the group
        linked = wider


def _judged(standing: np.ndarray, collapse: tuple[Contacts, np.ndarray] | None, n: int) -> np.ndarray:
    """(N,) the blocks a mechanism LP must judge. The LP is separable over groups of blocks resting on each
    other, so after a round in which blocks moved (``collapse``: that round's contacts and moving blocks),
    only the groups that lost a block can have changed: the others were shown to stand in that round (by
    the LP, by an earlier one if it did not judge them, or by balanced()). Blocks left without support
    were in a group that lost a block. In the first round (None), every standing block."""
    if collapse is None:
        return standing
    live, moving = collapse
    return standing & _same_group(groups(live, n), moving)


def _same_group(group: np.ndarray, blocks: np.ndarray) -> np.ndarray:
    """(N,) mask of the blocks in the same group as any of ``blocks`` (a mask)."""
    hit = np.zeros(len(group), dtype=bool)
    hit[group[blocks]] = True
    return hit[group]


def balanced(shrunk: Contacts, lo: np.ndarray, hi: np.ndarray, mass: np.ndarray, rounds: int = 1) -> bool:
    """Does a load distribution that we can write down keep every block in equilibrium with each contact's
    resultant inside its (shrunk) rectangle? Then compression-only corner forces exist (the LP's primal is
    feasible) and nothing moves; False says nothing, the LP must decide.

    Each block passes its load W (own weight plus what presses on it) to its supports in shares, and
    presses on support k at its rectangle's centre moved by one offset per block, the load centre minus
    the share-weighted mean of its rectangle centres, which balances the block's moments. The shares
    start from the contact areas; a round moves them (least squares, clipped at 0) so that the weighted
    mean of the rectangle centres comes to the load centre and the offsets shrink (for two supports, the
    lever rule). Given the shares, W and the load centres c are linear in the loads:
    (I - P) W = m and (I - P) (W c) = m x + the offsets' moments, with P[lower, upper] = share."""
    n, k = len(lo), len(shrunk)
    up, down = shrunk.upper, shrunk.lower
    on_block = np.flatnonzero(down != TABLE)
    of_block = np.zeros((n, k))  # [b, k]: contact k is under block b
    of_block[up, np.arange(k)] = 1.0
    onto_block = np.zeros((n, k))  # [b, k]: contact k presses on block b
    onto_block[down[on_block], on_block] = 1.0
    even = 1.0 / of_block.sum(axis=1)[up]
    area = np.prod(shrunk.hi - shrunk.lo, axis=1)
    total_area = (of_block @ area)[up]
    # Shares by area; even ones where every support of a block has shrunk to a line.
    base = np.where(total_area > 0, area / np.maximum(total_area, 1e-300), even)
    rect = (shrunk.lo + shrunk.hi) / 2
    own = mass[:, None] * (lo[:, :2] + hi[:, :2]) / 2
    # The correction moves shares along the rectangles' spread about their plain mean, so that zero-area
    # (line) contacts can take a share too.
    spread = rect - (of_block @ (even[:, None] * rect))[up]
    sxx, sxy, syy = (of_block @ (even[:, None] * spread[:, [0, 0, 1]] * spread[:, [0, 1, 1]])).T
    ridge = 1e-9 * (sxx + syy) + 1e-18  # supports in a line leave one direction without spread
    sxx, syy = sxx + ridge, syy + ridge
    det = sxx * syy - sxy * sxy
    base_centre = of_block @ (base[:, None] * rect)
    share = base
    for round_ in range(rounds + 1):
        shares_centre = of_block @ (share[:, None] * rect)
        passing = np.linalg.inv(np.eye(n) - (onto_block * share) @ of_block.T)  # (I - P)^-1
        load = passing @ mass
        offset = rect - shares_centre[up]
        moments = own + onto_block @ ((share * load[up])[:, None] * offset)
        load_centre = passing @ moments / np.maximum(load, 1e-300)[:, None]
        pressure = offset + load_centre[up]
        if ((pressure >= shrunk.lo - _BALANCE_TOL) & (pressure <= shrunk.hi + _BALANCE_TOL)).all():
            return True
        if round_ == rounds:
            break
        gap = load_centre - base_centre
        pull = np.stack([syy * gap[:, 0] - sxy * gap[:, 1], sxx * gap[:, 1] - sxy * gap[:, 0]], axis=1) / det[:, None]
        share = np.maximum(base + even * (spread * pull[up]).sum(axis=1), 0.0)
        share /= np.maximum(of_block @ share, 1e-300)[up]
    return False


def towers(contacts: Contacts, reach: np.ndarray, n: int) -> np.ndarray:
    """(N,) mask of the blocks that rest on exactly one support and carry only such blocks. Their
    equilibrium is determined: each joint carries the whole load above it, pressing at its centre of mass."""
    single = np.bincount(contacts.upper, minlength=n) == 1
    return single & ~(reach & ~single[None, :]).any(axis=1)


def tipping_towers(shrunk: Contacts, load_centre: np.ndarray, tower: np.ndarray) -> np.ndarray:
    """(N,) mask of the tower blocks whose load has its centre of mass outside their (shrunk) support
    rectangle: everything from them up falls (on a single support nothing else can hold it)."""
    joint = tower[shrunk.upper]
    at = load_centre[shrunk.upper, :2]
    out = joint & ((at < shrunk.lo - _INSIDE_TOL) | (at > shrunk.hi + _INSIDE_TOL)).any(axis=1)
    tipping = np.zeros(len(load_centre), dtype=bool)
    tipping[shrunk.upper[out]] = True
    return tipping


def _lone_joints(reach: np.ndarray, tipping: np.ndarray) -> bool:
    """Is each tipping block (a mask) the only one in its tower, none resting on another (``reach``)?
    Where one tips above another, the LP chooses which goes first (the lower one takes the upper with it;
    the upper one falling may leave the lower one standing)."""
    tips = np.flatnonzero(tipping)
    return int(reach[np.ix_(tips, tips)].sum()) == len(tips)


def _own_loads(weight: np.ndarray) -> np.ndarray:
    """(N, 3) loads of blocks carrying only their own weight, at their centres: no tipping moments."""
    return np.stack([weight, np.zeros_like(weight), np.zeros_like(weight)], axis=1)


def condense(
    shrunk: Contacts, centre: np.ndarray, weight: np.ndarray, carried: np.ndarray, load_centre: np.ndarray,
    tower: np.ndarray,
) -> tuple[Contacts, np.ndarray]:
    """The mechanism LP's input with the (standing) towers taken out: each tower's load becomes a point
    load at its centre of mass on the block it stands on. Returns the remaining contacts and each block's
    load as vertical force and tipping moments about its ``centre``, (N, 3), in the LP's scale."""
    load = np.zeros((len(centre), 3))
    load[:, 0] = weight
    foot = tower[shrunk.upper] & ~tower[np.maximum(shrunk.lower, 0)] & (shrunk.lower != TABLE)
    on, w = shrunk.lower[foot], carried[foot]
    arm = (load_centre[shrunk.upper[foot], :2] - centre[on, :2]) / _LENGTH_SCALE
    np.add.at(load, on, np.stack([w, w * arm[:, 1], -w * arm[:, 0]], axis=1))
    keep = ~tower[shrunk.upper]
    rest = Contacts(shrunk.upper[keep], shrunk.lower[keep], shrunk.lo[keep], shrunk.hi[keep])
    return rest, load


def knife_edge_margins(
    contacts: Contacts, lo: np.ndarray, hi: np.ndarray, carried: np.ndarray, load_centre: np.ndarray, modulus: float,
    line: np.ndarray | None = None,
) -> np.ndarray:
    """(K, 2) margins (m) for the x and y edges of each rectangle: the P-delta knife edge (see top) under
    the load that presses on the edge when its block tips over it (:func:`pivot_loads`), its centre of
    mass at ``load_centre`` (see carried_loads). ``line``: the edges' edge_lines, if already known."""
    height = load_centre[contacts.upper, 2] - lo[contacts.upper, 2]
    lean = GRAVITY * pivot_loads(contacts, carried, len(lo)) * height[:, None]  # W h
    if line is None:
        line = edge_lines(contacts, load_centre, len(lo))
    return KNIFE_EDGE_BASE + KNIFE_EDGE_PDELTA * np.cbrt(lean * _depth(contacts, lo, hi)[:, None] / modulus / line)


def edge_lines(contacts: Contacts, load_centre: np.ndarray, n: int) -> np.ndarray:
    """(K, 2) effective length L of each rectangle's x edges and y edges in the knife-edge model.

    Tipping over an edge, a block presses on a narrow strip along it whose width a(s) varies linearly
    along the edge (the foundation under a rigid block deforms in a plane). The strip's load per length
    goes as a^2 and its lever from the edge as a/3, so a load off-centre along the edge, by e, tapers the
    strip, and the knife edge behaves as a uniform strip of length L (1 + t^2/3)^3 / (1 + t^2)^2, where the
    taper t (0 to 1, where the far end of the strip just closes) solves 2 e / L = 2 t / (3 + t^2); beyond
    e = L / 4 the strip ends short of the far corner, a triangle 4 (L/2 - e) long, and L_eff = 64/27 (L/2 - e).
    Only blocks on a single support, with the load above the rectangle: there the load presses at its
    centre of mass; for a block on several, where it presses on each is not known before the LP, and the
    whole edge is used."""
    width = (contacts.hi - contacts.lo)[:, ::-1]  # an x edge runs along y
    mid = ((contacts.lo + contacts.hi) / 2)[:, ::-1]
    off = np.abs(load_centre[contacts.upper, 1::-1] - mid) / np.maximum(width, 1e-300)  # e / L along each edge
    single = np.bincount(contacts.upper, minlength=n)[contacts.upper] == 1
    # A load beyond one edge tips over it whatever the other edges do (and if it rests on the rectangle
    # above a falling load, it must not pull its own rectangle into a line).
    tapers = single & (off < 0.5).all(axis=1)
    # A load at the very corner leaves no strip; a micrometre keeps the margin finite (and the load out).
    return np.maximum(np.where(tapers[:, None], width * np.interp(off, *_EDGE_TAPER), width), 1e-6)


def _edge_taper(points: int = 2001) -> tuple[np.ndarray, np.ndarray]:
    """L_eff / L as a function of e / L in [0, 1/2] (see edge_lines), tabulated for np.interp: the
    linear interpolation is within 1.5e-7 of the formula."""
    r = np.linspace(0.0, 0.5, points)
    u = np.minimum(2 * r, 0.5)  # 2 e / L, up to where the strip's far end closes
    taper = np.where(u > 0, (1 - np.sqrt(1 - 3 * u**2)) / np.maximum(u, 1e-300), 0.0)
    return r, np.where(r <= 0.25, (1 + taper**2 / 3) ** 3 / (1 + taper**2) ** 2, 64 / 27 * (0.5 - r))


_EDGE_TAPER = _edge_taper()


def pivot_loads(contacts: Contacts, carried: np.ndarray, n: int) -> np.ndarray:
    """(K, 2) mass on each rectangle's x edges and y edges as its upper block tips over them. A block
    tipping over an x edge of one support lifts off every support whose x extent does not reach that
    edge line: a lintel tipping over the outer edge of one pillar puts its whole load on that pillar,
    not the half it rests with. Rectangles of one block whose extents overlap along the axis share the
    edge line, and the load, in proportion to what they carry at rest (``carried``, per rectangle, of
    ``n`` blocks)."""
    total = np.bincount(contacts.upper, weights=carried, minlength=n)  # each block's whole load
    same_block = contacts.upper[:, None] == contacts.upper[None, :]
    loads = np.empty((len(carried), 2))
    for axis in (0, 1):
        lo, hi = contacts.lo[:, axis], contacts.hi[:, axis]
        shares_line = same_block & (np.minimum(hi[:, None], hi[None]) > np.maximum(lo[:, None], lo[None]))
        sharing = shares_line.astype(float) @ carried
        loads[:, axis] = total[contacts.upper] * carried / np.maximum(sharing, 1e-12)
    return loads


def _depth(contacts: Contacts, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """(K,) depth D of each contact's elastic foundation: half the thinnest side of each compliant block."""
    half = (hi - lo).min(axis=1) / 2
    return half[contacts.upper] + np.where(contacts.lower == TABLE, 0.0, half[np.maximum(contacts.lower, 0)])


def sway(
    contacts: Contacts, lo: np.ndarray, hi: np.ndarray, carried: np.ndarray, load_centre: np.ndarray, modulus: float,
    reach: np.ndarray, tower: np.ndarray, line: np.ndarray | None = None, margin: float = 0.0,
) -> np.ndarray:
    """(N,) mask of the blocks above the lowest joint of a tower that sways over (none: it stands).

    A block on exactly one support is a compliant joint: leaning its load by a small angle t costs the
    elastic moment k t, with k = (d - KNIFE_EDGE_BASE)^3 E L / (KNIFE_EDGE_PDELTA^3 D) the stiffness left
    when the load's centre of mass is d inside the edge (the knife-edge model above, read backwards), and
    gains the moment W h t of the load above. Joints stacked on each other lean together: the tower stands
    iff K - G is positive definite, G[i, j] = W h of the higher of two joints one above the other (else 0).
    With a single joint this is the knife-edge margin again; a slender tower of several joints close to
    their margins sways over as a whole, as it does in the simulator. ``line``: the contacts' edge_lines,
    if already known; ``margin``: lp_stability's, taken off the width d of every joint."""
    n = len(lo)
    # Towers only (``tower``, see towers(); ``reach``, upward_closure): where a block rests on several
    # supports, where its load goes depends on the whole structure's equilibrium, which the LP judges.
    joint = np.flatnonzero(tower[contacts.upper])
    if line is None:
        line = edge_lines(contacts, load_centre, n)
    upper = contacts.upper[joint]
    lean = GRAVITY * carried[joint] * (load_centre[upper, 2] - lo[upper, 2])  # W h
    related = reach[upper][:, upper]  # [i, j]: joint j is at or above joint i
    coupling = np.maximum(np.where(related, lean[None, :], 0.0), np.where(related.T, lean[:, None], 0.0))
    # The stiffness of every joint leaning over each of its four edges, (4, J): +x, -x, +y, -y in rows.
    centre = load_centre[upper, :2]
    inside = np.concatenate([contacts.hi[joint] - centre, centre - contacts.lo[joint]], axis=1).T[[0, 2, 1, 3]]
    stiffness = (np.maximum(inside - KNIFE_EDGE_BASE - margin, 0.0) ** 3 * modulus * np.repeat(line[joint].T, 2, axis=0)
                 / (KNIFE_EDGE_PDELTA**3 * _depth(contacts, lo, hi)[joint]))
    weak = ~(stiffness > coupling.sum(axis=1)).all(axis=1)  # diagonally dominant ones are positive definite
    order = np.argsort(-lo[upper, 2], kind="stable")  # eliminate from the top down
    for k in np.flatnonzero(weak):
        failed = _first_negative_pivot(np.diag(stiffness[k]) - coupling, order)
        if failed is not None:
            return reach[upper[failed]]
    return np.zeros(n, dtype=bool)


def _first_negative_pivot(matrix: np.ndarray, order: np.ndarray) -> int | None:
    """Symmetric Gaussian elimination in ``order``; the index of the first pivot <= 0, if any."""
    m = matrix.copy()
    for step, i in enumerate(order):
        if m[i, i] <= 0:
            return int(i)
        rest = order[step + 1 :]
        m[np.ix_(rest, rest)] -= np.outer(m[rest, i], m[i, rest]) / m[i, i]
    return None


def shrink(contacts: Contacts, margin: np.ndarray) -> Contacts:
    """Rectangles moved in by ``margin`` ((K, 2) for x and y) on every side; narrower ones collapse onto
    their centre line."""
    mid = (contacts.lo + contacts.hi) / 2
    return Contacts(
        upper=contacts.upper,
        lower=contacts.lower,
        lo=np.minimum(contacts.lo + margin, mid),
        hi=np.maximum(contacts.hi - margin, mid),
    )


def between(contacts: Contacts, standing: np.ndarray) -> Contacts:
    """The contacts whose upper block and lower block (or the table) are both still standing."""
    keep = standing[contacts.upper] & ((contacts.lower == TABLE) | standing[np.maximum(contacts.lower, 0)])
    return Contacts(contacts.upper[keep], contacts.lower[keep], contacts.lo[keep], contacts.hi[keep])


def mechanism(
    contacts: Contacts, centre: np.ndarray, load: np.ndarray, mobile: np.ndarray, bottom: np.ndarray | None = None,
    friction: float | None = None,
) -> np.ndarray:
    """(N,) mask of the ``mobile`` blocks that move in the optimal collapse mechanism (none: it stands).

    ``load`` (N, 3) is each block's vertical load and its two moments about the block's centre in the
    variables' scale (see _dual_rows): the work its motion y does is load . y. The other blocks of
    ``contacts`` are held fixed; blocks in no contact are gone.

    The support contacts first carry vertical forces only. Where blocks move, and ``bottom`` (each block's
    bottom height, where its support contacts lie) is given, the groups of blocks resting on each other
    that they belong to are judged again with Coulomb ``friction`` (default FRICTION) at the contacts
    (see _friction_rows): two stacks leaning apart under a lintel stand when friction under the lintel
    holds their tops. Friction only takes mechanisms away, so it is needed only where the frictionless
    LP finds one, and only where a block rests on a moving support and on another."""
    n = len(centre)
    moving = np.zeros(n, dtype=bool)
    block = np.flatnonzero(mobile)
    if not len(block):
        return moving
    upper, lower, lo, hi = _mobile_contacts(contacts, mobile)
    start, index, value = _dual_rows(upper, lower, lo, hi, centre[block])
    bound = np.ones(3 * len(block))
    # The warm start costs more than it saves on LPs of a few blocks (setting a basis takes 0.07 ms).
    held = _resting_corners(upper, lo, hi, centre[block], load[block]) if len(block) >= _WARM_BLOCKS else None
    y, work = _solve(load[block].ravel(), -bound, bound, start, index, value, held)
    if work > -_WORK_TOL:
        return moving
    moving[block] = np.abs(y.reshape(-1, 3)).max(axis=1) > _MOVING_TOL
    friction = FRICTION if friction is None else friction
    if bottom is None or friction <= 0:
        return moving
    # Friction can only hold a block that rests on a moving support and on another: each other block
    # can follow its one moving support (or stay on its fixed ones) without sliding, so the mechanism
    # stands as it is.
    several = np.bincount(contacts.upper, minlength=n)[contacts.upper] > 1
    on_moving = (contacts.lower != TABLE) & moving[np.maximum(contacts.lower, 0)]
    if not (several & on_moving).any():
        return moving
    # The LP is separable over groups of blocks resting on each other; the others stand already.
    return _friction_mechanism(contacts, centre, load, mobile & _same_group(groups(contacts, n), moving), bottom,
                               friction)


def _friction_mechanism(
    contacts: Contacts, centre: np.ndarray, load: np.ndarray, mobile: np.ndarray, bottom: np.ndarray, friction: float
) -> np.ndarray:
    """mechanism() with Coulomb ``friction`` at the support contacts (see _friction_rows); ``bottom``: each
    block's bottom height, where its support contacts lie."""
    moving = np.zeros(len(centre), dtype=bool)
    block = np.flatnonzero(mobile)
    upper, lower, lo, hi = _mobile_contacts(contacts, mobile)
    # Rectangles shrunk to lines become strips a micrometre wide: the same knife edge, and then every block
    # has a rectangle of some area for the starting basis (a block on one line turns about it freely).
    strip = np.where(hi - lo < _STRIP, (_STRIP - (hi - lo)) / 2, 0.0)
    lo, hi = lo - strip, hi + strip
    plane = bottom[contacts.upper[mobile[contacts.upper]]]  # a support contact lies under its upper block
    start, index, value = _friction_rows(upper, lower, lo, hi, centre[block], plane, friction)
    cost = np.concatenate([load[block], np.zeros((len(block), 3))], axis=1).ravel()
    bound = np.ones(len(cost))
    held = _friction_basis(upper, lo, hi, centre[block], load[block])
    y, work = _solve(cost, -bound, bound, start, index, value, held)
    if work > -_WORK_TOL:
        return moving
    moving[block] = np.abs(y.reshape(-1, 6)).max(axis=1) > _MOVING_TOL
    return moving


def _mobile_contacts(contacts: Contacts, mobile: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The contacts under ``mobile`` blocks, their blocks numbered among the mobile ones: (upper, lower, lo,
    hi); a contact with a fixed lower block is one with the table."""
    column = np.full(len(mobile), TABLE)
    column[mobile] = np.arange(int(mobile.sum()))
    keep = mobile[contacts.upper]
    lower = column[np.maximum(contacts.lower[keep], 0)]
    lower[contacts.lower[keep] == TABLE] = TABLE
    return column[contacts.upper[keep]], lower, contacts.lo[keep], contacts.hi[keep]


def _resting_corners(
    upper: np.ndarray, lo: np.ndarray, hi: np.ndarray, centre: np.ndarray, load: np.ndarray
) -> np.ndarray | None:
    """Rows of _dual_rows (three per block) for a starting basis at y = 0, nothing moving: three corners
    of one support rectangle of each block, the triangle of it (split along its diagonal) that holds the
    block's load point, on the rectangle that holds it, else on the largest. Started there, the primal
    simplex needs a few pivots per moving block (a median of 5 in all) instead of about one per variable
    from the slack basis (about 100 for 30 blocks). None where a block rests on lines only."""
    blocks = len(centre)
    weight = np.maximum(load[:, 0], 1e-300)
    at = centre[:, :2] + np.stack([-load[:, 2], load[:, 1]], axis=1) / weight[:, None] * _LENGTH_SCALE
    size = hi - lo
    area = size.prod(axis=1)
    holds = ((at[upper] >= lo) & (at[upper] <= hi)).all(axis=1)
    # Per block, its rectangle of most area among those that hold the load point, else among all.
    order = np.lexsort((area, holds, area > 0, upper))
    last = np.flatnonzero(np.r_[upper[order][1:] != upper[order][:-1], True])
    chosen = np.full(blocks, -1)
    chosen[upper[order][last]] = order[last]
    if (chosen < 0).any() or (area[chosen] <= 0).any():
        return None
    uv = (np.clip(at, lo[chosen], hi[chosen]) - lo[chosen]) / size[chosen]
    corners = np.where((uv[:, 0] >= uv[:, 1])[:, None], [0, 1, 2], [0, 2, 3])  # see _corners
    return (4 * chosen[:, None] + corners).ravel()


def _friction_basis(
    upper: np.ndarray, lo: np.ndarray, hi: np.ndarray, centre: np.ndarray, load: np.ndarray
) -> np.ndarray | None:
    """Rows of _friction_rows (six per block) for a starting basis at y = 0: on the three corners a, b, c
    that _resting_corners picks, the generators +x, -x, +y at a, +x, +y at b and +x at c (nonsingular for
    any rectangle of nonzero area and any height of the centre of mass above it)."""
    corners = _resting_corners(upper, lo, hi, centre, load)
    if corners is None:
        return None
    a, b, c = 4 * corners.reshape(-1, 3).T  # generator rows per corner row: +x, -x, +y, -y
    return np.stack([a, a + 1, a + 2, b, b + 2, c], axis=1).ravel()


def _dual_rows(
    upper: np.ndarray, lower: np.ndarray, lo: np.ndarray, hi: np.ndarray, centre: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-wise sparse A': one row per rectangle corner (see _corners), the upward velocity of the upper
    block at the corner minus that of the lower block (the table does not move). Variables per block b are
    y[3b] = vertical velocity, y[3b+1] = rate about x, y[3b+2] = rate about y (scaled by _LENGTH_SCALE)."""
    corner_x, corner_y = _corners(lo, hi)
    up, down = np.repeat(upper, 4), np.repeat(lower, 4)

    def velocity_terms(block: np.ndarray) -> np.ndarray:
        # (R, 3): the upward velocity at (x, y) of block b, vz + wx (y - cy) - wy (x - cx), per variable.
        arm_y = (corner_y - centre[block, 1]) / _LENGTH_SCALE
        arm_x = (corner_x - centre[block, 0]) / _LENGTH_SCALE
        return np.stack([np.ones_like(arm_x), arm_y, -arm_x], axis=1)

    return _packed(up, velocity_terms(up), down, -velocity_terms(np.maximum(down, 0)))


def _friction_rows(
    upper: np.ndarray, lower: np.ndarray, lo: np.ndarray, hi: np.ndarray, centre: np.ndarray, plane: np.ndarray,
    friction: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-wise sparse rows of the mechanism LP with Coulomb friction at the support contacts (at height
    ``plane``): six variables per block, those of _dual_rows then vx, vy and the rate about z (scaled like
    the others), and per rectangle corner four rows, u . (n + mu d) >= 0 for d = +x, -x, +y, -y, with u
    the upper block's velocity at the corner minus the lower one's. They are the Farkas dual of
    compression-only corner forces inside the friction pyramid |f_x|, |f_y| <= mu f_n, so a block may only
    slide on another while lifting off it (the associative flow rule of limit analysis)."""
    corner_x, corner_y = _corners(lo, hi)
    corner_z = np.repeat(plane, 4)
    up, down = np.repeat(upper, 4), np.repeat(lower, 4)

    def velocity(block: np.ndarray) -> np.ndarray:
        # (R, 3, 6): the z, x and y velocity of ``block`` at the corners, per variable.
        dx, dy, dz = ((np.stack([corner_x, corner_y, corner_z], axis=1) - centre[block]) / _LENGTH_SCALE).T
        one, zero = np.ones_like(dx), np.zeros_like(dx)
        return np.stack([np.stack([one, dy, -dx, zero, zero, zero], axis=1),  # vz + wx dy - wy dx
                         np.stack([zero, zero, dz, one, zero, -dy], axis=1),  # vx + wy dz - wz dy
                         np.stack([zero, -dz, zero, zero, one, dx], axis=1)], axis=1)  # vy + wz dx - wx dz

    directions = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    generator = np.concatenate([np.ones((4, 1)), friction * directions], axis=1)  # n + mu d, as (z, x, y)
    # Each corner's four generator rows, one after the other.
    up_vals = np.einsum("gc,rcv->rgv", generator, velocity(up)).reshape(-1, 6)
    down_vals = -np.einsum("gc,rcv->rgv", generator, velocity(np.maximum(down, 0))).reshape(-1, 6)
    return _packed(np.repeat(up, 4), up_vals, np.repeat(down, 4), down_vals)


def _corners(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(4K,) x and (4K,) y of each rectangle's corners, in the order (lo, lo), (hi, lo), (hi, hi), (lo, hi)
    that _resting_corners and _friction_basis count rows by."""
    return (np.stack([lo[:, 0], hi[:, 0], hi[:, 0], lo[:, 0]], axis=1).ravel(),
            np.stack([lo[:, 1], lo[:, 1], hi[:, 1], hi[:, 1]], axis=1).ravel())


def _packed(
    upper: np.ndarray, upper_vals: np.ndarray, lower: np.ndarray, lower_vals: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row-wise sparse (start, index, value) of rows with ``upper_vals`` (R, V) on the V variables of block
    ``upper`` (R,) and ``lower_vals`` on those of block ``lower``, left out where that is the table."""
    width = upper_vals.shape[1]
    columns = np.arange(width)
    cols = np.concatenate([width * upper[:, None] + columns, width * np.maximum(lower, 0)[:, None] + columns], axis=1)
    vals = np.concatenate([upper_vals, lower_vals], axis=1)
    used = np.concatenate([np.ones(upper_vals.shape, dtype=bool),
                           np.repeat((lower != TABLE)[:, None], width, axis=1)], axis=1) & (vals != 0)
    start = np.concatenate([[0], np.cumsum(used.sum(axis=1))])
    return start, cols[used], vals[used]


_SOLVERS = threading.local()
_ROWWISE = int(highspy.MatrixFormat.kRowwise)
_MINIMIZE = int(highspy.ObjSense.kMinimize)
_BASIC, _AT_LOWER = highspy.HighsBasisStatus.kBasic, highspy.HighsBasisStatus.kLower
_DUAL, _PRIMAL = 1, 4  # HiGHS simplex_strategy values
_WARM_BLOCKS = 8  # mechanism LPs of this many blocks or more start from _resting_corners
_SCALE_DEFAULT = 2  # HiGHS's simplex_scale_strategy default


def _solver() -> highspy._core._Highs:
    """This thread's HiGHS instance (a new one costs 0.15 ms, a third of a small LP's solve)."""
    h = getattr(_SOLVERS, "highs", None)
    if h is None:
        # The public highspy.Highs prints a banner on stdout at construction (from C, so it cannot be
        # captured), which would corrupt the CLI's JSON; the pybind core class is the same solver, quiet.
        h = _SOLVERS.highs = highspy._core._Highs()
        h.setOptionValue("output_flag", False)
        # Measured on random 5-100 block structures: presolve costs more than it saves on these small LPs
        # (1.3-2x); from the slack basis, dual simplex with Dantzig pricing is 10-25% faster than primal or
        # the defaults (see _solve for the strategy).
        h.setOptionValue("presolve", "off")
        h.setOptionValue("simplex_dual_edge_weight_strategy", 0)
    return h


def _solve(
    cost: np.ndarray, lower: np.ndarray, upper: np.ndarray, start: np.ndarray, index: np.ndarray, value: np.ndarray,
    held: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """min cost'y s.t. rows(y) >= 0, lower <= y <= upper, with HiGHS; returns (y, optimum). ``held``: rows
    (one per variable) that make a nonsingular starting basis with every variable basic and y = 0."""
    h = _solver()
    rows = len(start) - 1
    # The array form of passModel: building a HighsLp attribute by attribute costs more than the copy.
    passed = h.passModel(len(cost), rows, len(index), _ROWWISE, _MINIMIZE, 0.0, cost, lower, upper,
                         np.zeros(rows), np.full(rows, highspy.kHighsInf), start.astype(np.int32),
                         index.astype(np.int32), value, np.zeros(len(cost), dtype=np.int32))  # all continuous
    if passed != highspy.HighsStatus.kOk:  # run() would solve the previous model again
        raise RuntimeError(f"HiGHS rejected the mechanism LP: {passed}")
    if held is not None:
        row_status = np.full(rows, _BASIC, dtype=object)
        row_status[held] = _AT_LOWER
        basis = highspy.HighsBasis()
        basis.col_status = [_BASIC] * len(cost)
        basis.row_status = row_status.tolist()
        basis.valid = True
        # y = 0 is feasible, so the primal simplex starts there; from the slack basis (y at its bounds) the
        # dual simplex is the faster one.
        warm = h.setBasis(basis) == highspy.HighsStatus.kOk
        h.setOptionValue("simplex_strategy", _PRIMAL if warm else _DUAL)
        # From y = 0 the few pivots need no scaling, which costs 8 % of such a solve; from the slack basis
        # scaling pays for itself.
        h.setOptionValue("simplex_scale_strategy", 0 if warm else _SCALE_DEFAULT)
    else:
        h.setOptionValue("simplex_strategy", _DUAL)
        h.setOptionValue("simplex_scale_strategy", _SCALE_DEFAULT)
    h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal and held is not None:
        h.clearSolver()  # a start the simplex could not work from (never seen): again from the slack basis
        h.setOptionValue("simplex_strategy", _DUAL)
        h.setOptionValue("simplex_scale_strategy", _SCALE_DEFAULT)
        h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        raise RuntimeError(f"HiGHS could not solve the mechanism LP: {h.modelStatusToString(h.getModelStatus())}")
    return np.asarray(h.getSolution().col_value), h.getInfo().objective_function_value
