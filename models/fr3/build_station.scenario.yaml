# The FR3 build station (loaded by stackitup_drake/robot/scenario.py, in the style of the manipulation
# course's scenario files): a plant configuration, model directives, and the station's own settings.
#
# World frame = structure frame: the table top is z = 0, x right, y away from the viewer, z up. The FR3
# stands on the table behind the build site (y = +0.45 m) facing the viewer (-y); the supply area lies on
# the robot's sides and behind it.

plant_config:
  time_step: 0.001                            # 1e8 Pa blocks hold at 1 ms (the judge's 0.5 ms: see station.py)
  discrete_contact_approximation: lagged      # SAP; also what makes the implicit PD controllers possible
  contact_model: hydroelastic_with_fallback   # boxes hydroelastic, the arm's capsules point contact

directives:
- add_directives:
    file: package://stackitup_fr3/fr3_with_hand.dmd.yaml
- add_weld:
    parent: world
    child: fr3::fr3_link0
    X_PC:
      translation: [0.0, 0.45, 0.0]
      rotation: !Rpy { deg: [0.0, 0.0, -90.0] }

# Axis-aligned box (structure frame) in which structures are built; it matches the generator's workspace.
build_site:
  lo: [-0.3, -0.2, 0.0]
  hi: [0.3, 0.2, 0.5]

# Where the blocks lie at the start, upright and axis-aligned, in poses the planner knows: slots whose
# centres are between min_radius and max_radius from the robot base, outside the build site (plus keep_out),
# at least `spacing` apart (footprint to footprint) so that the hand (9 cm either side of the TCP along the
# fingers, from 2.3 cm above the TCP) passes over the neighbours of the block it grasps.
supply:
  min_radius: 0.36
  max_radius: 0.64
  keep_out: 0.08
  spacing: 0.08
  grid: 0.01

# Arm: the plant's implicit PD per joint (N m/rad, N m s/rad) plus an inverse-dynamics feedforward of the
# planned motion. Franka's own joint-impedance example gains.
arm_controller:
  kp: [600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0]
  kd: [50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0]

# Hand: position control of each finger with the force clamped at grasp_force (the actuator's effort limit).
hand_controller:
  kp: 4000.0           # N/m
  kd: 40.0             # N s/m
  grasp_force: 20.0    # N per finger (the real hand holds up to 70 N continuously)
  speed: 0.1           # m/s of each finger when opening or closing (limit 0.2)

# Finger pads: rigid hydroelastic, so that a block is held by friction over a contact patch (the block's own
# compliance shapes it). Compliant pads, as rubber is, made a carried block's every step cost twice as much:
# the contact of two compliant meshes is a tetrahedron-tetrahedron intersection.
pad_contact:
  friction: 1.0
  dissipation: 5.0
