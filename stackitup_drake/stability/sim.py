"""The simulation judge, the final word on stability: the blocks stand under gravity in a Drake
MultibodyPlant for ``duration`` seconds (or until every block has been at rest for 0.3 s), and a block
stays in place if its centre moved less than 1 cm and it turned less than 0.1 rad (5.7 degrees).
:func:`strict_check` (STRICT_SETTINGS) is the stricter final verdict that `build` reports: half the step,
3 s, every block within 1 cm and 5 degrees throughout; it stops early only once "it stands" is certain
(SimSettings.certain_stop: no load near a tipping edge, every block at rest and far inside the tolerances).

Contact, as measured (docs/stability_lp.md, docs/benchmarks.md, benchmarks/judge_agreement.py):
box-box point contact collapses stacks, so blocks are compliant-hydroelastic boxes on a rigid-hydroelastic
table, with the "lagged" (SAP-based) discrete contact solver. The faster alternative (small point-contact
spheres on every block's 8 corners) was rejected: when neither block's corner lies in the contact rectangle
(a 12 cm bar crossing a 5 cm cube) nothing touches and the top block falls through.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    AddCompliantHydroelasticProperties,
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    Box,
    HalfSpace,
    Meshcat,
    MeshcatVisualizer,
    ProximityProperties,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import (
    AddMultibodyPlant,
    CoulombFriction,
    MultibodyPlant,
    MultibodyPlantConfig,
)
from pydrake.multibody.tree import RigidBody, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import Diagram, DiagramBuilder

from stackitup_drake.blocks import BlockLibrary, Structure
from stackitup_drake.contacts import support_contacts
from stackitup_drake.stability.geometry import (
    DEFAULT_DENSITY,
    HYDROELASTIC_MODULUS,
    block_masses,
    rest_heights,
    side_overlaps,
    validate_structure,
)
from stackitup_drake.stability.lp import lp_stability

TABLE_SIZE = (2.0, 2.0, 0.1)
TABLE_MARGIN = 0.5  # m of table drawn beyond the outermost block
_GREY = (0.6, 0.6, 0.6)


class _NoDeformableHalfSpaceNotice(logging.Filter):
    """Drake says once per process that a rigid half-space gets no deformable contact; the judges have no
    deformable bodies, so it would only confuse a user reading the build's output."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "half spaces are not currently supported for deformable contact" not in record.getMessage()


logging.getLogger("drake").addFilter(_NoDeformableHalfSpaceNotice())


@dataclass(frozen=True)
class SimSettings:
    """Contact and verdict settings. The defaults were tuned against the LP judge (see lp.py)."""

    # With 1e8 Pa (geometry.HYDROELASTIC_MODULUS) the step must be small: at 2 ms a 20-block column drifts
    # 5 mm and tall towers fall; at 1 ms the top blocks of 30-50 cm stacks of short blocks still tip 2-5 mm
    # inside the knife edge that 0.5 ms and the LP find (benchmarks/judge_agreement.py --tower-tops).
    time_step: float = 5e-4
    duration: float = 2.0
    hydroelastic_modulus: float = HYDROELASTIC_MODULUS
    friction: float = 0.6  # wood on wood
    # Hunt-Crossley dissipation (s/m); damps the small bounces of blocks settling onto their supports.
    dissipation: float = 5.0
    # Collision boxes are this much narrower on each side than the blocks (plus half any side overlap):
    # side-by-side blocks then do not touch at rest, as the LP assumes (frictionless sides), and the
    # simulation of a wall is about 1.5x faster.
    side_clearance: float = 1e-4
    move_tol: float = 0.01  # metres
    turn_tol: float = 0.1  # radians
    # Early stop: once every block, fallen or standing, has stayed within settle_move and settle_turn of
    # its pose for settle_window seconds (checked every check_interval from settle_after on), nothing
    # will move again and the verdict is read there. A block that tips over starts moving within tenths of
    # a second, and a falling neighbour is still moving when it knocks a block over.
    early_stop: bool = True
    settle_after: float = 0.6  # s
    settle_window: float = 0.3  # s
    settle_move: float = 2e-4  # m
    settle_turn: float = 5e-3  # rad
    check_interval: float = 0.05  # s
    density: float = DEFAULT_DENSITY  # kg/m^3 for blocks whose type is not in the library
    # Judge each block by its farthest excursion from its starting pose over the run (sampled every
    # check_interval), not only by where it ends: a block must *stay* within move_tol and turn_tol.
    worst_excursion: bool = False
    # The strict check's early stop, taken only where "it stands" is certain. Being at rest is no proof on
    # its own: a block near its knife edge leaves its unstable rest slowly (exponentially). So the run may
    # stop only if the LP judge finds the structure standing with every support rectangle shrunk by a
    # further certain_margin (no load near a tipping edge: each block rests in a stable equilibrium), and
    # then, from certain_after on, once every block has stayed within settle_move and settle_turn over the
    # last settle_window, within certain_move and certain_turn of its start throughout (a tenth of the
    # tolerances), and would stay within half the tolerances if it crept on at the last window's pace to
    # the end of the run (some blocks creep or rock slowly, by tenths of a mm over the 3 s). The verdict is
    # then the full run's (benchmarks/strict_early_stop.py measures it).
    certain_stop: bool = False
    certain_margin: float = 2e-3  # m
    certain_after: float = 0.5  # s (STRICT_SETTINGS: 0.2)
    certain_move: float = 1e-3  # m
    certain_turn: float = float(np.radians(0.5))


DEFAULT_SETTINGS = SimSettings()

# The final verdict's settings (strict_check): what `build` reports as stable must also stand in an
# independent judge's simulation (1 cm and 5 degrees over 2-3 s at 0.5 ms), so this one is stricter than that:
# half its step, 3 s, every block within 1 cm and 5 degrees of its starting pose throughout. Not the normal
# early stop ("at rest for 0.3 s" is no proof that a block near its knife edge will not tip later), only
# the certain one (certain_stop).
# The certain stop first looks at 0.2 s, over a 0.15 s window (at rest: within 0.2 mm, as over the normal
# judge's 0.3 s; 0.1 mm fails blocks that rock by a tenth of a millimetre and runs them the whole 3 s):
# replayed on the full runs of 130 structures, stopping from 0.1 s to 0.5 s changed no verdict, since no
# structure the LP certifies falls (benchmarks/strict_early_stop.py --replay).
STRICT_SETTINGS = SimSettings(
    time_step=2.5e-4,
    duration=3.0,
    turn_tol=float(np.radians(5.0)),
    early_stop=False,
    worst_excursion=True,
    certain_stop=True,
    certain_after=0.2,
    settle_window=0.15,
)
_RETRIES = 2  # a simulation that blows up runs again with half the step, at most this often


@dataclass(frozen=True)
class SimResult:
    """The simulation judge's verdict; per-block arrays follow ``structure.blocks``."""

    stable: bool
    stability: float
    falling: list[int]
    displacement: np.ndarray = field(repr=False)  # metres
    rotation: np.ndarray = field(repr=False)  # radians
    cpu_seconds: float = 0.0
    simulated_seconds: float = 0.0  # settings.duration, or less where the blocks came to rest earlier
    # The settings asked for (a run that blew up was retried at a smaller step): whose verdict this is.
    settings: SimSettings = field(default=DEFAULT_SETTINGS, repr=False)
    # The poses the verdict sampled (every check_interval, from t = 0), as (time, positions (N, 3), rotation
    # matrices (N, 3, 3)): what a replay of this run draws (viz/replay.py); empty where none were sampled.
    trace: tuple = field(default=(), repr=False)

    @property
    def strict(self) -> bool:
        """Whether this is the strict final verdict (STRICT_SETTINGS, see strict_check)."""
        return self.settings == STRICT_SETTINGS


@dataclass
class BlockScene:
    """A built diagram with the blocks on a table; ``bodies`` follows ``structure.blocks``."""

    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    bodies: list[RigidBody]


def plant_config(settings: SimSettings) -> MultibodyPlantConfig:
    return MultibodyPlantConfig(
        time_step=settings.time_step,
        discrete_contact_approximation="lagged",
        contact_model="hydroelastic_with_fallback",
    )


def _material(settings: SimSettings) -> ProximityProperties:
    props = ProximityProperties()
    AddContactMaterial(
        dissipation=settings.dissipation,
        friction=CoulombFriction(settings.friction, settings.friction),
        properties=props,
    )
    return props


def add_table(
    plant: MultibodyPlant,
    settings: SimSettings = DEFAULT_SETTINGS,
    covering: Structure | None = None,
    *,
    lockable: bool = False,
) -> RigidBody:
    """A rigid-hydroelastic table with its top face at z = 0, drawn as a TABLE_SIZE slab centred on the
    origin, grown to reach TABLE_MARGIN beyond every block of ``covering``; returns the body that carries
    it. For the judges it is a half-space on the world body: a box's top face gives the same contact
    patch but costs more (with a box the strict check of 2-10 block structures took 1.2-1.5x as long), and
    a half-space has no edge for a far or toppled block to fall past. ``lockable`` (the build station,
    whose idle blocks are locked) makes it a box on a body welded to the world instead: Drake 1.51.1
    crashes when a locked body shares a plant with contact on the world body's geometry, and a half-space
    on any other body crashes its broad phase once the scene holds about 15 geometries."""
    size, centre = np.array(TABLE_SIZE), np.zeros(2)
    if covering is not None and covering.blocks:
        lo, hi = covering.lo_hi()
        low = np.minimum(lo[:, :2].min(axis=0) - TABLE_MARGIN, -size[:2] / 2)
        high = np.maximum(hi[:, :2].max(axis=0) + TABLE_MARGIN, size[:2] / 2)
        size[:2], centre = high - low, (low + high) / 2
    X_WT = RigidTransform([centre[0], centre[1], -size[2] / 2])
    props = _material(settings)
    if lockable:
        table = plant.AddRigidBody("table", SpatialInertia.SolidBoxWithMass(1.0, *size))  # welded: no dynamics
        plant.WeldFrames(plant.world_frame(), table.body_frame(), X_WT)
        AddRigidHydroelasticProperties(float(max(size)), props)
        plant.RegisterCollisionGeometry(table, RigidTransform(), Box(*size), "table", props)
        plant.RegisterVisualGeometry(table, RigidTransform(), Box(*size), "table", [0.8, 0.7, 0.55, 1.0])
        return table
    table = plant.world_body()
    AddRigidHydroelasticProperties(props)
    plant.RegisterCollisionGeometry(table, RigidTransform(), HalfSpace(), "table", props)
    plant.RegisterVisualGeometry(table, X_WT, Box(*size), "table", [0.8, 0.7, 0.55, 1.0])
    return table


HIDDEN_ALPHA = 0.45


def add_blocks(
    plant: MultibodyPlant,
    structure: Structure,
    masses: np.ndarray,
    settings: SimSettings = DEFAULT_SETTINGS,
    library: BlockLibrary | None = None,
    prefix: str = "block",
) -> list[RigidBody]:
    """Add each block as a free compliant-hydroelastic box body named ``{prefix}{id}``, by default posed at
    ``rest_positions(structure)``; colours from the library where the type is known, hidden blocks
    see-through."""
    bodies = []
    lo, hi = structure.lo_hi()
    clearance = settings.side_clearance + side_overlaps(lo, hi) / 2
    for block, mass, position, inset in zip(structure.blocks, masses, rest_positions(structure), clearance):
        body = plant.AddRigidBody(f"{prefix}{block.id}", SpatialInertia.SolidBoxWithMass(mass, *block.size))
        props = _material(settings)
        # The resolution hint is ignored for boxes (they are not tessellated finer).
        AddCompliantHydroelasticProperties(float(max(block.size)), settings.hydroelastic_modulus, props)
        # Unvalidated input (validate=False) may interpenetrate by more than a block is wide: keep a core.
        inset = min(inset, 0.25 * float(min(block.size[:2])))
        collision = Box(*(block.size - [2 * inset, 2 * inset, 0.0]))
        plant.RegisterCollisionGeometry(body, RigidTransform(), collision, "collision", props)
        rgb = np.array(library[block.type].rgb) / 255 if library is not None and block.type in library else _GREY
        alpha = HIDDEN_ALPHA if block.hidden else 1.0  # hidden supports see-through, as in view3d.png
        plant.RegisterVisualGeometry(body, RigidTransform(), Box(*block.size), "visual", [*rgb, alpha])
        plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(position))
        bodies.append(body)
    return bodies


def rest_positions(structure: Structure) -> np.ndarray:
    """(N, 3) block centres with each block resting exactly on its highest support (see rest_heights)."""
    lo, hi = structure.lo_hi()
    positions = (lo + hi) / 2
    positions[:, 2] += rest_heights(lo, hi, support_contacts(lo, hi)) - lo[:, 2]
    return positions


def build_scene(
    structure: Structure,
    library: BlockLibrary | None = None,
    settings: SimSettings = DEFAULT_SETTINGS,
    meshcat: Meshcat | None = None,
) -> BlockScene:
    """The blocks of ``structure`` on a table in a finalized plant, optionally drawn in ``meshcat``."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(plant_config(settings), builder)
    add_table(plant, settings, covering=structure)
    bodies = add_blocks(plant, structure, block_masses(structure, library, settings.density), settings, library)
    plant.Finalize()
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    return BlockScene(builder.Build(), plant, scene_graph, bodies)


def simulate(
    structure: Structure,
    library: BlockLibrary | None = None,
    settings: SimSettings = DEFAULT_SETTINGS,
    *,
    html: str | Path | None = None,
    validate: bool = True,
) -> SimResult:
    """Let the structure stand for ``settings.duration`` s and judge each block; ``html`` writes a
    self-contained Meshcat replay there."""
    start = time.process_time()
    if validate:
        validate_structure(structure)
    if not structure.blocks:
        return SimResult(True, 1.0, [], np.zeros(0), np.zeros(0), 0.0, settings=settings)
    asked = settings
    # Whether an early stop could be certain (SimSettings.certain_stop): every load well inside its edges.
    may_stop = settings.early_stop or (settings.certain_stop and lp_stability(
        structure, library, density=settings.density, modulus=settings.hydroelastic_modulus,
        friction=settings.friction, margin=settings.certain_margin, validate=False).stable)
    for retry in range(_RETRIES + 1):
        meshcat = Meshcat() if html is not None else None
        scene = build_scene(structure, library, settings, meshcat)
        simulator = Simulator(scene.diagram)
        if meshcat is not None:
            meshcat.StartRecording(set_visualizations_while_recording=False)
        try:
            position, orientation, worst, trace = _settle(simulator, scene, settings, may_stop)
            break
        except RuntimeError as exc:
            # Rarely, a contact solve blows up ("SceneGraph encountered a non-finite value"); a smaller step
            # gets through it.
            if "non-finite" not in str(exc) or retry == _RETRIES:
                raise
            settings = replace(settings, time_step=settings.time_step / 2)
    if meshcat is not None:
        meshcat.StopRecording()
        meshcat.PublishRecording()
        Path(html).write_text(meshcat.StaticHtml(), encoding="utf-8")
    start_positions = rest_positions(structure)
    displacement = np.linalg.norm(position - start_positions, axis=1)
    rotation = _angles(np.broadcast_to(np.eye(3), orientation.shape), orientation)
    if settings.worst_excursion:
        displacement, rotation = np.maximum(displacement, worst[0]), np.maximum(rotation, worst[1])
    moved = (displacement >= settings.move_tol) | (rotation >= settings.turn_tol)
    return SimResult(
        stable=not moved.any(),
        stability=float(1.0 - moved.mean()),
        falling=[b.id for b, m in zip(structure.blocks, moved) if m],
        displacement=displacement,
        rotation=rotation,
        cpu_seconds=time.process_time() - start,
        simulated_seconds=simulator.get_context().get_time(),
        settings=asked,
        trace=tuple(trace),
    )


def strict_check(
    structure: Structure, library: BlockLibrary | None = None, *, validate: bool = True
) -> SimResult:
    """The final verdict: ``simulate`` with STRICT_SETTINGS (0.25 ms step, 3 s, every block within 1 cm and
    5 degrees of its starting pose throughout the run, stopped early only where it certainly stands; see
    SimSettings.certain_stop). `build` reports this verdict in
    structure.json, `stackitup evaluate` scores stability with it, and `stackitup check --sim --strict`
    runs it on any structure file."""
    return simulate(structure, library, STRICT_SETTINGS, validate=validate)


def _settle(
    simulator: Simulator, scene: BlockScene, settings: SimSettings, may_stop: bool
) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray], list]:
    """Advance to ``settings.duration``, or, where ``may_stop``, stop once the blocks are at rest (see
    SimSettings.early_stop and certain_stop); the blocks' final positions (N, 3) and rotation matrices
    (N, 3, 3), each block's farthest distance and angle from its starting pose at the checks (every
    check_interval; zeros unless settings.worst_excursion), and the poses at the start and at every check
    (SimResult.trace)."""
    context = scene.plant.GetMyContextFromRoot(simulator.get_context())

    def poses() -> tuple[np.ndarray, np.ndarray]:
        X = [scene.plant.EvalBodyPoseInWorld(context, body) for body in scene.bodies]
        return np.array([x.translation() for x in X]), np.array([x.rotation().matrix() for x in X])

    start_position, start_rotation = poses()
    trace = [(0.0, start_position, start_rotation)]
    if not may_stop and not settings.worst_excursion:
        simulator.AdvanceTo(settings.duration)
        return *poses(), (np.zeros(len(scene.bodies)), np.zeros(len(scene.bodies))), []
    watch = RestWatch(settings, start_position, start_rotation)
    checks = int(np.ceil(settings.duration / settings.check_interval - 1e-9))
    for k in range(1, checks + 1):
        t = min(settings.duration, k * settings.check_interval)
        simulator.AdvanceTo(t)
        position, rotation = poses()
        trace.append((t, position, rotation))
        if watch.at_rest(t, position, rotation) and may_stop:
            break
    far, turned_most = (watch.far, watch.turned_most) if settings.worst_excursion else (
        np.zeros_like(watch.far), np.zeros_like(watch.turned_most))
    return position, rotation, (far, turned_most), trace


class RestWatch:
    """The early stops' test over the poses checked every check_interval (SimSettings.early_stop and
    certain_stop), kept apart from the simulation so that recorded runs can be replayed through it
    (benchmarks/strict_early_stop.py --replay)."""

    def __init__(self, settings: SimSettings, start_position: np.ndarray, start_rotation: np.ndarray):
        self.settings = settings
        self.certain = not settings.early_stop  # without the normal early stop, only the certain one
        self.start = (start_position, start_rotation)
        self.far = np.zeros(len(start_position))  # each block's farthest distance from its start so far
        self.turned_most = np.zeros(len(start_position))
        self.history: list[tuple[float, np.ndarray, np.ndarray]] = []  # poses over the last settle_window

    def at_rest(self, t: float, position: np.ndarray, rotation: np.ndarray) -> bool:
        """Record the poses at time ``t``; whether the run may stop here: every block has stayed within
        settle_move and settle_turn over the last settle_window (from settle_after, or certain_after, on),
        and for the certain stop, is certain to stay within the tolerances (:meth:`certainly_within`)."""
        s = self.settings
        self.far = np.maximum(self.far, np.linalg.norm(position - self.start[0], axis=1))
        self.turned_most = np.maximum(self.turned_most, _angles(self.start[1], rotation))
        self.history = [h for h in self.history if h[0] >= t - s.settle_window - 1e-9] + [(t, position, rotation)]
        if t < (s.certain_after if self.certain else s.settle_after) or self.history[0][0] > t - s.settle_window + 1e-9:
            return False
        moved = max(np.linalg.norm(p - position, axis=1).max() for _, p, _ in self.history)
        turned = max(_angles(r, rotation).max() for _, _, r in self.history)
        return moved < s.settle_move and turned < s.settle_turn and (
            not self.certain or self.certainly_within(t, moved, turned))

    def certainly_within(self, t: float, moved: float, turned: float) -> bool:
        """The strict check's stop (certain_stop), given every block at rest: each has stayed within
        certain_move and certain_turn of its start, and would stay within half the tolerances even if it
        crept on to the end of the run at the pace of the last settle_window (``moved``, ``turned``)."""
        s = self.settings
        creep = (s.duration - t) / s.settle_window
        far, turned_most = self.far.max(initial=0.0), self.turned_most.max(initial=0.0)
        return (far < s.certain_move and turned_most < s.certain_turn
                and far + creep * moved < s.move_tol / 2 and turned_most + creep * turned < s.turn_tol / 2)


def _angles(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N,) angles (rad) of the rotations between the rotation matrices a[i] and b[i]."""
    cos = (np.einsum("nij,nij->n", a, b) - 1) / 2  # trace(a' b) = 1 + 2 cos(angle)
    return np.arccos(np.clip(cos, -1.0, 1.0))
