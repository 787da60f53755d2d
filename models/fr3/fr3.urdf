<?xml version="1.0"?>
<!-- Franka Research 3 arm (link0..link8) for Drake, primitive geometry only.
     Derived from franka_description (Apache-2.0, Copyright 2023 Franka Robotics GmbH); see NOTICE.
     Collision (and visual) shapes are franka_arm.xacro's self-collision capsules; the inertias are those of
     uniform solids filling them, with fr3.md's masses. link7's capsules are defined in a frame yawed by pi/4,
     folded into their origins here. -->
<robot name="fr3" xmlns:drake="http://drake.mit.edu">
  <link name="fr3_link0">
    <inertial>
      <origin xyz="-0.075 0 0.06" rpy="0 0 0"/>
      <mass value="2.3966"/>
      <inertia ixx="3.6864e-03" ixy="0" ixz="0" iyy="4.7159e-03" iyz="0" izz="4.7159e-03"/>
    </inertial>
    <visual>
      <origin xyz="-0.075 0 0.06" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.06" length="0.03"/></geometry>
      <material name="fr3_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <collision>
      <origin xyz="-0.075 0 0.06" rpy="0 1.5707963267948966 0"/>
      <geometry><capsule radius="0.06" length="0.03"/></geometry>
    </collision>
  </link>
  <link name="fr3_link1">
    <inertial>
      <origin xyz="0 0 -0.1915" rpy="0 0 0"/>
      <mass value="2.9275"/>
      <inertia ixx="3.5242e-02" ixy="0" ixz="0" iyy="3.5242e-02" iyz="0" izz="5.0372e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.1915" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.283"/></geometry>
      <material name="fr3_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.1915" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.283"/></geometry>
    </collision>
  </link>
  <link name="fr3_link2">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.9355"/>
      <inertia ixx="1.2787e-02" ixy="0" ixz="0" iyy="1.2787e-02" iyz="0" izz="4.8612e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.12"/></geometry>
      <material name="fr3_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>
  <link name="fr3_link3">
    <inertial>
      <origin xyz="0 0 -0.145" rpy="0 0 0"/>
      <mass value="2.2449"/>
      <inertia ixx="1.2215e-02" ixy="0" ixz="0" iyy="1.2215e-02" iyz="0" izz="3.7597e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.145" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.15"/></geometry>
      <material name="fr3_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.145" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.15"/></geometry>
    </collision>
  </link>
  <link name="fr3_link4">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="2.6156"/>
      <inertia ixx="1.1394e-02" ixy="0" ixz="0" iyy="1.1394e-02" iyz="0" izz="4.3314e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.12"/></geometry>
      <material name="fr3_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.12"/></geometry>
    </collision>
  </link>
  <link name="fr3_link5">
    <inertial>
      <origin xyz="0 0.01146 -0.24138" rpy="0 0 0"/>
      <mass value="2.3271"/>
      <inertia ixx="1.4955e-02" ixy="0" ixz="0" iyy="1.3127e-02" iyz="-2.9700e-03" izz="5.1977e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.26" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.1"/></geometry>
      <material name="fr3_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <visual>
      <origin xyz="0 0.08 -0.13" rpy="0 0 0"/>
      <geometry><capsule radius="0.025" length="0.14"/></geometry>
      <material name="fr3_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.26" rpy="0 0 0"/>
      <geometry><capsule radius="0.06" length="0.1"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.08 -0.13" rpy="0 0 0"/>
      <geometry><capsule radius="0.025" length="0.14"/></geometry>
    </collision>
  </link>
  <link name="fr3_link6">
    <inertial>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <mass value="1.817"/>
      <inertia ixx="4.5342e-03" ixy="0" ixz="0" iyy="4.5342e-03" iyz="0" izz="2.0648e-03"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.08"/></geometry>
      <material name="fr3_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 -0.03" rpy="0 0 0"/>
      <geometry><capsule radius="0.05" length="0.08"/></geometry>
    </collision>
  </link>
  <link name="fr3_link7">
    <inertial>
      <origin xyz="0.00539 0.00539 0.01914" rpy="0 0 0"/>
      <mass value="0.6271"/>
      <inertia ixx="2.4782e-03" ixy="-1.2780e-04" ixz="-2.1238e-04" iyy="2.4782e-03" iyz="-2.1238e-04" izz="6.9951e-04"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.01" rpy="0 0 0.7853981633974483"/>
      <geometry><capsule radius="0.04" length="0.14"/></geometry>
      <material name="fr3_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.0424264 0.0424264 0.082" rpy="0 1.5707963267948966 0.7853981633974483"/>
      <geometry><capsule radius="0.03" length="0.01"/></geometry>
      <material name="fr3_white"><color rgba="0.92 0.92 0.92 1"/></material>
    </visual>
    <collision>
      <origin xyz="0 0 0.01" rpy="0 0 0.7853981633974483"/>
      <geometry><capsule radius="0.04" length="0.14"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0424264 0.0424264 0.082" rpy="0 1.5707963267948966 0.7853981633974483"/>
      <geometry><capsule radius="0.03" length="0.01"/></geometry>
    </collision>
  </link>
  <!-- Flange: massless, covered by the link7 and hand capsules. -->
  <link name="fr3_link8"/>
  <joint name="fr3_joint1" type="revolute">
    <parent link="fr3_link0"/>
    <child link="fr3_link1"/>
    <origin xyz="0 0 0.333" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.7437" upper="2.7437" velocity="2.62" effort="87" drake:acceleration="10"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="fr3_joint2" type="revolute">
    <parent link="fr3_link1"/>
    <child link="fr3_link2"/>
    <origin xyz="0 0 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.7837" upper="1.7837" velocity="2.62" effort="87" drake:acceleration="10"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="fr3_joint3" type="revolute">
    <parent link="fr3_link2"/>
    <child link="fr3_link3"/>
    <origin xyz="0 -0.316 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9007" upper="2.9007" velocity="2.62" effort="87" drake:acceleration="10"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="fr3_joint4" type="revolute">
    <parent link="fr3_link3"/>
    <child link="fr3_link4"/>
    <origin xyz="0.0825 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0421" upper="-0.1518" velocity="2.62" effort="87" drake:acceleration="10"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="fr3_joint5" type="revolute">
    <parent link="fr3_link4"/>
    <child link="fr3_link5"/>
    <origin xyz="-0.0825 0.384 0" rpy="-1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8065" upper="2.8065" velocity="5.26" effort="12" drake:acceleration="10"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="fr3_joint6" type="revolute">
    <parent link="fr3_link5"/>
    <child link="fr3_link6"/>
    <origin xyz="0 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="0.5445" upper="4.5169" velocity="4.18" effort="12" drake:acceleration="10"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="fr3_joint7" type="revolute">
    <parent link="fr3_link6"/>
    <child link="fr3_link7"/>
    <origin xyz="0.088 0 0" rpy="1.5707963267948966 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0159" upper="3.0159" velocity="5.26" effort="12" drake:acceleration="10"/>
    <dynamics damping="0.1"/>
  </joint>
  <joint name="fr3_joint8" type="fixed">
    <parent link="fr3_link7"/>
    <child link="fr3_link8"/>
    <origin xyz="0 0 0.107" rpy="0 0 0"/>
  </joint>
  <transmission name="fr3_joint1_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="fr3_joint1"/>
    <actuator name="fr3_joint1"/>
  </transmission>
  <transmission name="fr3_joint2_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="fr3_joint2"/>
    <actuator name="fr3_joint2"/>
  </transmission>
  <transmission name="fr3_joint3_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="fr3_joint3"/>
    <actuator name="fr3_joint3"/>
  </transmission>
  <transmission name="fr3_joint4_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="fr3_joint4"/>
    <actuator name="fr3_joint4"/>
  </transmission>
  <transmission name="fr3_joint5_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="fr3_joint5"/>
    <actuator name="fr3_joint5"/>
  </transmission>
  <transmission name="fr3_joint6_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="fr3_joint6"/>
    <actuator name="fr3_joint6"/>
  </transmission>
  <transmission name="fr3_joint7_transmission">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="fr3_joint7"/>
    <actuator name="fr3_joint7"/>
  </transmission>
</robot>
