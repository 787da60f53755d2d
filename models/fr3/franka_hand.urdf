<?xml version="1.0"?>
<!-- Franka Hand for Drake, primitive geometry only: the hand body, two fingers and the fr3_hand_tcp frame.
     Derived from franka_description (Apache-2.0, Copyright 2023 Franka Robotics GmbH); see NOTICE.
     The real second finger mimics the first; here both are independent actuated prismatic joints so that a
     controller commands each (Drake simulation does not support URDF mimic joints). -->
<robot name="franka_hand" xmlns:drake="http://drake.mit.edu">
  <link name="fr3_hand">
    <inertial>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <mass value="0.6544"/>
      <inertia ixx="1.5825e-03" ixy="0" ixz="0" iyy="4.8710e-04" iyz="0" izz="1.5825e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.04" length="0.1"/></geometry>
      <material name="franka_hand_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.04" rpy="1.5707963267948966 0 0"/>
      <geometry><capsule radius="0.04" length="0.1"/></geometry>
    </collision>
  </link>
  <!-- Tool centre point, between the finger pads. -->
  <frame name="fr3_hand_tcp" link="fr3_hand" xyz="0 0 0.1034" rpy="0 0 0"/>
  <!-- Both fingers share one geometry in their own frame: the finger body from its joint to the tip, with the
       pad (the only collision geometry) at the tip; the pad's inner face is the finger frame's y = 0 plane. -->
  <link name="fr3_leftfinger">
    <inertial>
      <origin xyz="0 0.00758 0.02725" rpy="0 0 0"/>
      <mass value="0.0291"/>
      <inertia ixx="7.7631e-06" ixy="0" ixz="0" iyy="7.9455e-06" iyz="0" izz="1.3029e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0.00758 0.02725" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.0545"/></geometry>
      <material name="franka_hand_grey"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0.00758 0.04525" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.0185"/></geometry>
    </collision>
  </link>
  <link name="fr3_rightfinger">
    <inertial>
      <origin xyz="0 0.00758 0.02725" rpy="0 0 0"/>
      <mass value="0.0291"/>
      <inertia ixx="7.7631e-06" ixy="0" ixz="0" iyy="7.9455e-06" iyz="0" izz="1.3029e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0.00758 0.02725" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.0545"/></geometry>
      <material name="franka_hand_grey"><color rgba="0.3 0.3 0.3 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0.00758 0.04525" rpy="0 0 0"/>
      <geometry><box size="0.0175 0.0152 0.0185"/></geometry>
    </collision>
  </link>
  <joint name="fr3_finger_joint1" type="prismatic">
    <parent link="fr3_hand"/>
    <child link="fr3_leftfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" velocity="0.2" effort="100"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="fr3_finger_joint2" type="prismatic">
    <parent link="fr3_hand"/>
    <child link="fr3_rightfinger"/>
    <origin xyz="0 0 0.0584" rpy="0 0 3.141592653589793"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.04" velocity="0.2" effort="100"/>
    <dynamics damping="0.1"/>
  </joint>
  <transmission name="fr3_finger_joint1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="fr3_finger_joint1"/>
    <actuator name="fr3_finger_joint1"/>
  </transmission>
  <transmission name="fr3_finger_joint2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="fr3_finger_joint2"/>
    <actuator name="fr3_finger_joint2"/>
  </transmission>
  <!-- The pads touch at zero opening and the fingers slide inside the hand capsule: the hand is one mechanism,
       its parts never collide with each other. -->
  <drake:collision_filter_group name="franka_hand">
    <drake:member link="fr3_hand"/>
    <drake:member link="fr3_leftfinger"/>
    <drake:member link="fr3_rightfinger"/>
    <drake:ignored_collision_filter_group name="franka_hand"/>
  </drake:collision_filter_group>
</robot>
