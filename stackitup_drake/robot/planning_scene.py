"""A planning scene: the FR3 and hand, the table and the blocks as they lie at one moment of the build,
in a continuous-time plant whose collision queries the IK and trajectory constraints use.

Blocks that are not being handled are fixed boxes (anchored geometry). The held block is a box welded to
the TCP. Carried through the air it keeps its true size; while it leaves the table and is set down it is
shrunk by ``HELD_SHRINK`` on each side and at its bottom (``HeldBox.shrink``): it may then come down right
beside a block it touches in the structure and onto its supports, which a minimum-distance constraint on
its true size would forbid. The finger pads are exempt from collision with ``pad_exempt`` blocks (the
block being grasped, the supports it is set down on) and the table: the room for the fingers is checked
exactly in grasps.finger_boxes instead.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Box, CollisionFilterDeclaration, GeometryId, GeometrySet, SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.parsing import Parser, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import Frame, ModelInstanceIndex, SpatialInertia
from pydrake.systems.framework import Context, Diagram, DiagramBuilder

from stackitup_drake.robot import fr3_model as fr3
from stackitup_drake.robot.scenario import Scenario
from stackitup_drake.stability.sim import TABLE_SIZE

HELD_SHRINK = 0.004  # m, each side and the bottom of the held block
FINGER_BODIES = ("fr3_leftfinger", "fr3_rightfinger")


@dataclass(frozen=True)
class FixedBox:
    """A block lying still: its id, centre and size [w, l, h] (axis-aligned)."""

    id: int
    centre: np.ndarray
    size: np.ndarray


@dataclass(frozen=True)
class HeldBox:
    """The block in the hand: its size, the TCP's pose in the block frame (Grasp.X_BT), and how much its
    collision box is shrunk on each side and at the bottom."""

    id: int
    size: np.ndarray
    X_BT: RigidTransform
    shrink: float = 0.0


@dataclass
class PlanningScene:
    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    context: Context  # the diagram's
    plant_context: Context
    arm: ModelInstanceIndex
    hand: ModelInstanceIndex
    tcp: Frame
    block_geometry: dict[int, GeometryId] = field(default_factory=dict)

    def set_q(self, q: np.ndarray) -> None:
        self.plant.SetPositions(self.plant_context, q)

    def min_distance(self, q: np.ndarray, limit: float = 0.05) -> float:
        """The smallest signed distance between unfiltered geometry pairs at ``q`` (capped at ``limit``)."""
        self.set_q(q)
        query = self.plant.get_geometry_query_input_port().Eval(self.plant_context)
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(limit)
        return min((p.distance for p in pairs), default=limit)

    def colliding_pairs(self, q: np.ndarray, tol: float = 0.0) -> list[tuple[str, str]]:
        """Names of the geometry pairs closer than ``tol`` at ``q`` (for error messages)."""
        self.set_q(q)
        query = self.plant.get_geometry_query_input_port().Eval(self.plant_context)
        inspector = query.inspector()
        return [
            (inspector.GetName(p.id_A), inspector.GetName(p.id_B))
            for p in query.ComputeSignedDistancePairwiseClosestPoints(max(tol, 1e-6))
            if p.distance < tol
        ]


def build_planning_scene(
    scenario: Scenario,
    fixed: list[FixedBox],
    held: HeldBox | None = None,
    pad_exempt: tuple[int, ...] = (),
) -> PlanningScene:
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parser = Parser(plant)
    parser.package_map().Add(fr3.FR3_PACKAGE, str(fr3.FR3_MODEL_DIR))
    ProcessModelDirectives(scenario.model_directives(), plant, parser)
    arm = plant.GetModelInstanceByName("fr3")
    hand = plant.GetModelInstanceByName("franka_hand")
    friction = CoulombFriction(0.6, 0.6)
    world = plant.world_body()
    table_id = plant.RegisterCollisionGeometry(
        world, RigidTransform([0, 0, -TABLE_SIZE[2] / 2]), Box(*TABLE_SIZE), "table", friction
    )
    block_geometry: dict[int, GeometryId] = {}
    for box in fixed:
        block_geometry[box.id] = plant.RegisterCollisionGeometry(
            world, RigidTransform(box.centre), Box(*box.size), f"block{box.id}", friction
        )
    tcp = plant.GetFrameByName(fr3.TCP_FRAME, hand)
    if held is not None:
        body = plant.AddRigidBody(
            "held_block", plant.AddModelInstance("held"), SpatialInertia.SolidBoxWithMass(0.1, *held.size)
        )
        shrunk = np.asarray(held.size) - [2 * held.shrink, 2 * held.shrink, held.shrink]
        # Raised by half the bottom shrink so the top face stays where it is.
        block_geometry[held.id] = plant.RegisterCollisionGeometry(
            body, RigidTransform([0, 0, held.shrink / 2]), Box(*shrunk), f"held_block{held.id}", friction
        )
        plant.WeldFrames(tcp, body.body_frame(), held.X_BT.inverse())
    plant.Finalize()

    manager = scene_graph.collision_filter_manager()
    base = plant.CollectRegisteredGeometries([plant.GetBodyByName(n, arm) for n in fr3.TABLE_FILTERED_LINKS])
    manager.Apply(CollisionFilterDeclaration().ExcludeBetween(base, GeometrySet(table_id)))
    pads = plant.CollectRegisteredGeometries([plant.GetBodyByName(n, hand) for n in FINGER_BODIES])
    exempt = [table_id] + [block_geometry[i] for i in pad_exempt if i in block_geometry]
    if held is not None:
        exempt.append(block_geometry[held.id])
    manager.Apply(CollisionFilterDeclaration().ExcludeBetween(pads, GeometrySet(exempt)))

    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return PlanningScene(
        diagram, plant, scene_graph, context, plant.GetMyMutableContextFromRoot(context), arm, hand, tcp,
        block_geometry,
    )
