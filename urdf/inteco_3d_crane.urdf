<?xml version="1.0"?>
<robot name="inteco_3d_crane" xmlns:crane_pin="https://github.com/crane-pin/crane-pin/urdf">
  <link name="world">
    <visual>
      <origin xyz="0.0 -0.42000000000000004 0.0" rpy="0 0 0"/>
      <geometry><box size="0.76 0.02 0.02"/></geometry>
      <material name="rail"><color rgba="0.50 0.50 0.50 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.0 0.42000000000000004 0.0" rpy="0 0 0"/>
      <geometry><box size="0.76 0.02 0.02"/></geometry>
      <material name="rail"><color rgba="0.50 0.50 0.50 1"/></material>
    </visual>
  </link>
  <joint name="gantry_travel" type="prismatic">
    <parent link="world"/>
    <child link="gantry"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.3" upper="0.3" effort="34.0" velocity="0.3"/>
    <dynamics damping="100.0" friction="5.0"/>
  </joint>
  <link name="gantry">
    <inertial>
      <origin xyz="0.0 0.0 0.6" rpy="0 0 0"/>
      <mass value="2.2"/>
      <inertia ixx="0.38133333333333336" iyy="0.2642933333333333" izz="0.11762666666666671" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 -0.42000000000000004 0.6" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 1.2"/></geometry>
      <material name="steel"><color rgba="0.85 0.55 0.10 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.0 0.42000000000000004 0.6" rpy="0 0 0"/>
      <geometry><box size="0.02 0.02 1.2"/></geometry>
      <material name="steel"><color rgba="0.85 0.55 0.10 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.0 0.0 1.22" rpy="0 0 0"/>
      <geometry><box size="0.04 0.8400000000000001 0.02"/></geometry>
      <material name="steel"><color rgba="0.85 0.55 0.10 1"/></material>
    </visual>
  </link>
  <joint name="trolley_travel" type="prismatic">
    <parent link="gantry"/>
    <child link="trolley"/>
    <origin xyz="0.0 0.0 1.2" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-0.35" upper="0.35" effort="34.0" velocity="0.3"/>
    <dynamics damping="82.0" friction="7.5"/>
  </joint>
  <link name="trolley">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="1.155"/>
      <inertia ixx="0.00017325" iyy="0.00017325" izz="0.00017325" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.009" rpy="0 0 0"/>
      <geometry><box size="0.03 0.03 0.018"/></geometry>
      <material name="trolley"><color rgba="0.20 0.35 0.70 1"/></material>
    </visual>
  </link>
  <joint name="rope_1_sway_x" type="revolute">
    <parent link="trolley"/>
    <child link="rope_1_gimbal"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-0.785" upper="0.785" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_1_gimbal"/>
  <joint name="rope_1_sway_y" type="revolute">
    <parent link="rope_1_gimbal"/>
    <child link="rope_1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-0.785" upper="0.785" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_1">
    <visual>
      <origin xyz="0.0 0.0 -0.25" rpy="0 0 0"/>
      <geometry><cylinder radius="0.001" length="0.5"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
  </link>
  <joint name="hoist" type="prismatic">
    <parent link="rope_1"/>
    <child link="rope_1_lower"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit lower="0.16" upper="0.98" effort="34.0" velocity="0.3"/>
    <dynamics damping="75.0" friction="10.0"/>
  </joint>
  <link name="rope_1_lower">
  </link>
  <joint name="hook_mount" type="fixed">
    <parent link="rope_1_lower"/>
    <child link="hook"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
  </joint>
  <link name="hook">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0" iyy="0.0" izz="0.0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.05 0.05 0.05"/></geometry>
      <material name="hook"><color rgba="0.95 0.80 0.10 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="0.003"/>
  </link>
  <crane_pin:initial_position joint="hoist" value="0.5"/>
</robot>
