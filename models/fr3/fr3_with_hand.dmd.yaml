# FR3 arm with the Franka Hand welded to the flange (link8), as on the real robot.
# The arm base is left free: weld fr3::fr3_link0 to the world (or a table) in the including scenario,
# or load through stackitup_drake.robot.fr3_model.add_fr3_with_hand, which does.
# Default arm positions are the "ready" pose (q = 0 lies outside the limits of joints 4 and 6); fingers open.
directives:
- add_model:
    name: fr3
    file: package://stackitup_fr3/fr3.urdf
    default_joint_positions:
      fr3_joint1: [0.0]
      fr3_joint2: [-0.7853981633974483]
      fr3_joint3: [0.0]
      fr3_joint4: [-2.356194490192345]
      fr3_joint5: [0.0]
      fr3_joint6: [1.5707963267948966]
      fr3_joint7: [0.7853981633974483]
- add_model:
    name: franka_hand
    file: package://stackitup_fr3/franka_hand.urdf
    default_joint_positions:
      fr3_finger_joint1: [0.04]
      fr3_finger_joint2: [0.04]
- add_weld:
    parent: fr3::fr3_link8
    child: franka_hand::fr3_hand
    X_PC:
      rotation: !Rpy { deg: [0.0, 0.0, -45.0] }
