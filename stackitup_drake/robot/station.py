"""The simulated build station: the scenario's FR3 and hand on the table, the blocks in the supply area and
the joint-level controllers, as a Diagram with named ports (STATION_INPUTS: the arm's desired state and
acceleration, one finger's desired state; STATION_OUTPUTS: the arm's and hand's measured state, the body
poses, the contact results, the query object), in the style of a hardware station. A controller drives it
through its inputs: :class:`PlanFollower` plays the planned trajectories, and :func:`execution_diagram`
puts the two in one Diagram.

Contact is the stability judge's (stability/sim.py: compliant-hydroelastic blocks on a rigid table, SAP
"lagged" solver), so the finished structure stands as the judge says it would. The station steps at 1 ms
(the scenario's plant_config), the judge at 0.5 ms: the judge's smaller step matters only for the top
blocks of stacks taller than about 20 cm within 1-5 mm of their knife edge, and halves the robot
simulation's speed. The finger pads are rigid hydroelastic: the block is held by friction over a contact
patch that its own compliance shapes (compliant pads, as rubber is, cost a carried block's every step
twice as much). Blocks that take no part in the current pick and place are held still (IdleBlocks): the
station would otherwise spend most of its time on contacts that nothing disturbs.

The two fingers are coupled (a SAP coupler constraint, as the real hand's mimic joint). Control: every
arm joint and finger is a PD-controlled actuator of the plant (Drake's implicit PD in the
SAP solver, stable at Franka's stiff joint-impedance gains). The arm adds an inverse-dynamics
feedforward of the planned motion (gravity, Coriolis, joint damping, M qddot); each finger's force is
clamped at the scenario's grasp force by its actuator's effort limit, so commanding a closed hand squeezes
the block with that force.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import (
    AddContactMaterial,
    AddRigidHydroelasticProperties,
    CollisionFilterDeclaration,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    ProximityProperties,
    Role,
    RoleAssign,
    SceneGraph,
)
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser, ProcessModelDirectives
from pydrake.multibody.plant import AddMultibodyPlant, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, PdControllerGains, RigidBody
from pydrake.systems.controllers import InverseDynamics
from pydrake.systems.framework import Diagram, DiagramBuilder, LeafSystem, System
from pydrake.systems.primitives import AffineSystem, ConstantVectorSource, MatrixGain, PassThrough, TrajectorySource

from stackitup_drake.blocks import Block, BlockLibrary, Structure
from stackitup_drake.robot import fr3_model as fr3
from stackitup_drake.robot.scenario import Scenario
from stackitup_drake.robot.timeline import Timeline
from stackitup_drake.stability.geometry import block_masses
from stackitup_drake.stability.sim import DEFAULT_SETTINGS, SimSettings, add_blocks, add_table

FINGER_BODIES = ("fr3_leftfinger", "fr3_rightfinger")
STATION_INPUTS = ("fr3.desired_state", "fr3.desired_acceleration", "hand.desired_state")
STATION_OUTPUTS = ("fr3.state_estimated", "hand.state_measured", "body_poses", "contact_results", "query_object")
CONTROLLER_OUTPUTS = ("phase",)  # what a controller tells the watchers besides the station's inputs


@dataclass
class Station:
    diagram: Diagram
    plant: MultibodyPlant
    scene_graph: SceneGraph
    arm: ModelInstanceIndex
    hand: ModelInstanceIndex
    blocks: dict[int, RigidBody]  # by block id
    robot_bodies: list[RigidBody]
    table: RigidBody


class IdleBlocks:
    """Holds still the blocks that take no part in the current pick and place, as if welded where they lie:
    each is locked (its velocities held at zero in the contact solve) and its contacts with the table and
    with the other idle blocks are not computed. A build station spends most of its time on contacts
    between blocks that nothing touches (the supply area, the finished part of the structure); the robot
    and the blocks in play still touch idle blocks as usual, and a collision with one is still seen. Call
    :meth:`hold` between simulator steps, with the ids of the blocks in play (None: every block)."""

    def __init__(self, station: Station):
        self._station = station
        self._filter = None
        self._held: set[int] = set()

    def hold(self, root_context, in_play: set[int] | None) -> None:
        station = self._station
        idle = set() if in_play is None else set(station.blocks) - set(in_play)
        if idle == self._held:
            return
        plant_context = station.plant.GetMyMutableContextFromRoot(root_context)
        for block_id, body in station.blocks.items():
            (body.Lock if block_id in idle else body.Unlock)(plant_context)
        manager = station.scene_graph.collision_filter_manager(
            station.scene_graph.GetMyMutableContextFromRoot(root_context))
        if self._filter is not None:
            manager.RemoveDeclaration(self._filter)
            self._filter = None
        if idle:
            geometries = station.plant.CollectRegisteredGeometries(
                [station.blocks[i] for i in sorted(idle)] + [station.table])
            self._filter = manager.ApplyTransient(CollisionFilterDeclaration().ExcludeWithin(geometries))
        self._held = idle


class InverseDynamicsFeedforward(Diagram):
    """tau = M(q_d) qddot_d + C(q_d, v_d) v_d + D v_d - tau_g(q_d) for the arm (D: the joint damping),
    from the planned motion (inputs desired_state [q, v] and desired_acceleration), on a plant holding
    only the FR3 and the hand with its fingers open and still. Drake's InverseDynamics does the work; two
    linear maps add and drop the fingers."""

    def __init__(self, scenario: Scenario):
        super().__init__()
        # Held here: InverseDynamics only refers to its plant.
        self._plant = plant = MultibodyPlant(0.0)
        parser = Parser(plant)
        parser.package_map().Add(fr3.FR3_PACKAGE, str(fr3.FR3_MODEL_DIR))
        ProcessModelDirectives(scenario.model_directives(), plant, parser)
        plant.Finalize()
        arm, fingers = 7, plant.num_positions() - 7
        builder = DiagramBuilder()
        # [q, v] -> [q, open fingers, v, 0]: a stateless affine system, y = D u + y0.
        D = np.zeros((2 * (arm + fingers), 2 * arm))
        D[:arm, :arm] = D[arm + fingers:2 * arm + fingers, arm:] = np.eye(arm)
        y0 = np.zeros(2 * (arm + fingers))
        y0[arm:arm + fingers] = fr3.FINGER_POSITION_UPPER
        state = builder.AddNamedSystem("with_fingers", AffineSystem(
            np.zeros((0, 0)), np.zeros((0, 2 * arm)), np.zeros(0), np.zeros((2 * (arm + fingers), 0)), D, y0))
        accel = builder.AddNamedSystem("with_finger_acceleration", MatrixGain(np.eye(arm + fingers, arm)))
        dynamics = builder.AddNamedSystem("inverse_dynamics", InverseDynamics(plant))
        arm_only = builder.AddNamedSystem("arm_torques", MatrixGain(np.eye(arm, arm + fingers)))
        builder.Connect(state.get_output_port(), dynamics.get_input_port_estimated_state())
        builder.Connect(accel.get_output_port(), dynamics.get_input_port_desired_acceleration())
        builder.Connect(dynamics.get_output_port_generalized_force(), arm_only.get_input_port())
        builder.ExportInput(state.get_input_port(), "desired_state")
        builder.ExportInput(accel.get_input_port(), "desired_acceleration")
        builder.ExportOutput(arm_only.get_output_port(), "actuation")
        builder.BuildInto(self)
        self.set_name("inverse_dynamics_feedforward")


def _pad_properties(scenario: Scenario) -> ProximityProperties:
    cfg = scenario.pad_contact
    props = ProximityProperties()
    AddContactMaterial(dissipation=cfg.dissipation, friction=CoulombFriction(cfg.friction, cfg.friction),
                       properties=props)
    AddRigidHydroelasticProperties(props)
    return props


def build_station(
    scenario: Scenario,
    structure: Structure,
    start_positions: np.ndarray,
    library: BlockLibrary | None = None,
    settings: SimSettings = DEFAULT_SETTINGS,
    meshcat: Meshcat | None = None,
    start_yaws: np.ndarray | None = None,
) -> Station:
    """The station with the blocks of ``structure`` at ``start_positions`` (N, 3) (turned about z by
    ``start_yaws``, rad, where given), as a Diagram with named ports (STATION_INPUTS, STATION_OUTPUTS, and
    the optional input ``applied_spatial_force`` for disturbances): the arm and hand controllers are inside,
    their references come in through the input ports (from a PlanFollower, a PickAndPlace, or any
    controller of the same ports)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlant(scenario.plant_config, builder)
    # The table and blocks first: sim.add_blocks adds bodies to the default model instance, which the
    # plant allows only while no other model instance exists.
    supply = Structure([Block(b.id, b.type, b.size, p) for b, p in zip(structure.blocks, start_positions)])
    table = add_table(plant, settings, covering=supply, lockable=True)
    bodies = add_blocks(plant, structure, block_masses(structure, library, settings.density), settings, library)
    yaws = np.zeros(len(bodies)) if start_yaws is None else start_yaws
    for body, position, yaw in zip(bodies, start_positions, yaws):
        plant.SetDefaultFloatingBaseBodyPose(body, RigidTransform(RotationMatrix.MakeZRotation(yaw), position))
    parser = Parser(plant)
    parser.package_map().Add(fr3.FR3_PACKAGE, str(fr3.FR3_MODEL_DIR))
    ProcessModelDirectives(scenario.model_directives(), parser)
    arm = plant.GetModelInstanceByName("fr3")
    hand = plant.GetModelInstanceByName("franka_hand")
    arm_gains = scenario.arm_controller
    for name, kp, kd in zip(fr3.ARM_JOINT_NAMES, arm_gains.kp, arm_gains.kd):
        plant.GetJointActuatorByName(name, arm).set_controller_gains(PdControllerGains(p=kp, d=kd))
    hand_cfg = scenario.hand_controller
    for name in fr3.FINGER_JOINT_NAMES:
        actuator = plant.GetJointActuatorByName(name, hand)
        actuator.set_controller_gains(PdControllerGains(p=hand_cfg.kp, d=hand_cfg.kd))
        actuator.set_effort_limit(hand_cfg.grasp_force)

    # The real hand's second finger mimics the first. Without the coupling, two force-clamped fingers hold a
    # block in neutral balance and it slides sideways with the fingers whenever the hand accelerates.
    finger1, finger2 = (plant.GetJointByName(name, hand) for name in fr3.FINGER_JOINT_NAMES)
    plant.AddCouplerConstraint(finger1, finger2, 1.0, 0.0)
    plant.Finalize()
    fr3.filter_table_collisions(plant, scene_graph, arm, [table])
    inspector = scene_graph.model_inspector()
    for finger in FINGER_BODIES:
        for gid in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(finger, hand)):
            assert inspector.GetProperties(gid, Role.kProximity) is not None
            scene_graph.AssignRole(plant.get_source_id(), gid, _pad_properties(scenario), RoleAssign.kReplace)

    # The arm: the plant's implicit PD towards fr3.desired_state, plus the inverse-dynamics feedforward.
    feedforward = builder.AddSystem(InverseDynamicsFeedforward(scenario))
    arm_reference = builder.AddNamedSystem("fr3_reference", PassThrough(14))
    builder.Connect(arm_reference.get_output_port(), plant.get_desired_state_input_port(arm))
    builder.Connect(arm_reference.get_output_port(), feedforward.GetInputPort("desired_state"))
    builder.Connect(feedforward.GetOutputPort("actuation"), plant.get_actuation_input_port(arm))
    builder.ExportInput(arm_reference.get_input_port(), "fr3.desired_state")
    builder.ExportInput(feedforward.GetInputPort("desired_acceleration"), "fr3.desired_acceleration")
    # The hand: one finger's reference [q, qdot], fanned out to both: [q, q, qdot, qdot].
    fan_out = builder.AddNamedSystem("hand_fan_out", MatrixGain(np.array([[1, 0], [1, 0], [0, 1], [0, 1]], float)))
    builder.Connect(fan_out.get_output_port(), plant.get_desired_state_input_port(hand))
    builder.ExportInput(fan_out.get_input_port(), "hand.desired_state")
    zero = builder.AddSystem(ConstantVectorSource(np.zeros(2)))
    builder.Connect(zero.get_output_port(), plant.get_actuation_input_port(hand))

    builder.ExportInput(plant.get_applied_spatial_force_input_port(), "applied_spatial_force")
    builder.ExportOutput(plant.get_state_output_port(arm), "fr3.state_estimated")
    builder.ExportOutput(plant.get_state_output_port(hand), "hand.state_measured")
    builder.ExportOutput(plant.get_body_poses_output_port(), "body_poses")
    builder.ExportOutput(plant.get_contact_results_output_port(), "contact_results")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    if meshcat is not None:
        MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(publish_period=1 / 30))
    diagram = builder.Build()
    diagram.set_name("fr3_build_station")
    robot_bodies = [plant.get_body(b) for inst in (arm, hand) for b in plant.GetBodyIndices(inst)]
    return Station(
        diagram, plant, scene_graph, arm, hand, {b.id: body for b, body in zip(structure.blocks, bodies)},
        robot_bodies, table,
    )


class PhaseClock(LeafSystem):
    """The plan's phase at the current time (output ``phase``, a timeline.Phase)."""

    def __init__(self, timeline: Timeline):
        super().__init__()
        self.set_name("phase_clock")
        self.DeclareAbstractOutputPort("phase", lambda: AbstractValue.Make(timeline.phases[0]),
                                       lambda c, out: out.set_value(timeline.phase_at(c.get_time())))


class PlanFollower(Diagram):
    """The open-loop controller of the station: the planned arm motion and finger command as references
    (outputs fr3.desired_state, fr3.desired_acceleration and hand.desired_state, the station's inputs), and
    the plan's ``phase``."""

    def __init__(self, timeline: Timeline):
        super().__init__()
        builder = DiagramBuilder()
        arm = builder.AddNamedSystem("arm_reference", TrajectorySource(timeline.arm, 1))
        accel = builder.AddNamedSystem("arm_acceleration", TrajectorySource(timeline.arm.MakeDerivative(2)))
        finger = builder.AddNamedSystem("hand_reference", TrajectorySource(timeline.finger, 1))
        clock = builder.AddSystem(PhaseClock(timeline))
        builder.ExportOutput(arm.get_output_port(), "fr3.desired_state")
        builder.ExportOutput(accel.get_output_port(), "fr3.desired_acceleration")
        builder.ExportOutput(finger.get_output_port(), "hand.desired_state")
        builder.ExportOutput(clock.get_output_port(), "phase")
        builder.BuildInto(self)
        self.set_name("plan_follower")


def execution_diagram(station: Station, controller: System, watchers: tuple[System, ...] = ()) -> Diagram:
    """The station and a controller in one Diagram, every station input fed by the controller's output
    of the same name (STATION_INPUTS), every controller input by the station's output of its name (a
    closed-loop controller); each watcher's inputs fed by the station's or (``phase``) the controller's
    outputs of their names. The station's, the controller's other and the watchers' outputs stay exported
    under their names."""
    builder = DiagramBuilder()
    builder.AddSystem(station.diagram)
    builder.AddSystem(controller)
    for name in STATION_INPUTS:
        builder.Connect(controller.GetOutputPort(name), station.diagram.GetInputPort(name))
    for name in STATION_OUTPUTS:
        builder.ExportOutput(station.diagram.GetOutputPort(name), name)
    for watcher in watchers:
        builder.AddSystem(watcher)
        for k in range(watcher.num_input_ports()):
            port = watcher.get_input_port(k)
            source = controller if port.get_name() in CONTROLLER_OUTPUTS else station.diagram
            builder.Connect(source.GetOutputPort(port.get_name()), port)
        for k in range(watcher.num_output_ports()):
            port = watcher.get_output_port(k)
            if station.diagram.HasInputPort(port.get_name()):  # a disturbance (faults.Pusher)
                builder.Connect(port, station.diagram.GetInputPort(port.get_name()))
            else:
                builder.ExportOutput(port, port.get_name())
    for k in range(controller.num_input_ports()):  # a closed-loop controller reads the station
        port = controller.get_input_port(k)
        builder.Connect(station.diagram.GetOutputPort(port.get_name()), port)
    for k in range(controller.num_output_ports()):
        name = controller.get_output_port(k).get_name()
        if name not in STATION_INPUTS:
            builder.ExportOutput(controller.get_output_port(k), name)
    diagram = builder.Build()
    diagram.set_name("fr3_execution")
    return diagram
