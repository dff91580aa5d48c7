<?xml version="1.0"?>
<robot name="shipyard_gantry_chain" xmlns:crane_pin="https://github.com/crane-pin/crane-pin/urdf">
  <link name="world">
    <visual>
      <origin xyz="0.0 -31.2 0.0" rpy="0 0 0"/>
      <geometry><box size="212.0 1.2 1.2"/></geometry>
      <material name="rail"><color rgba="0.50 0.50 0.50 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.0 31.2 0.0" rpy="0 0 0"/>
      <geometry><box size="212.0 1.2 1.2"/></geometry>
      <material name="rail"><color rgba="0.50 0.50 0.50 1"/></material>
    </visual>
  </link>
  <joint name="gantry_travel" type="prismatic">
    <parent link="world"/>
    <child link="gantry"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-100.0" upper="100.0" effort="100000.0" velocity="0.67"/>
    <dynamics damping="5000.0" friction="5000.0"/>
  </joint>
  <link name="gantry">
    <inertial>
      <origin xyz="0.0 0.0 25.0" rpy="0 0 0"/>
      <mass value="400000.0"/>
      <inertia ixx="203333333.33333334" iyy="83525333.33333334" izz="120192000.0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 -31.2 25.0" rpy="0 0 0"/>
      <geometry><box size="1.2 1.2 50.0"/></geometry>
      <material name="steel"><color rgba="0.85 0.55 0.10 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.0 31.2 25.0" rpy="0 0 0"/>
      <geometry><box size="1.2 1.2 50.0"/></geometry>
      <material name="steel"><color rgba="0.85 0.55 0.10 1"/></material>
    </visual>
    <visual>
      <origin xyz="0.0 0.0 51.2" rpy="0 0 0"/>
      <geometry><box size="2.4 62.4 1.2"/></geometry>
      <material name="steel"><color rgba="0.85 0.55 0.10 1"/></material>
    </visual>
  </link>
  <joint name="trolley_travel" type="prismatic">
    <parent link="gantry"/>
    <child link="trolley"/>
    <origin xyz="0.0 0.0 50.0" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-25.0" upper="25.0" effort="25000.0" velocity="0.6"/>
    <dynamics damping="1000.0" friction="1000.0"/>
  </joint>
  <link name="trolley">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="60000.0"/>
      <inertia ixx="32399.999999999996" iyy="32399.999999999996" izz="32399.999999999996" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.5399999999999999" rpy="0 0 0"/>
      <geometry><box size="1.7999999999999998 1.7999999999999998 1.0799999999999998"/></geometry>
      <material name="trolley"><color rgba="0.20 0.35 0.70 1"/></material>
    </visual>
  </link>
  <joint name="rope_1_sway_x" type="revolute">
    <parent link="trolley"/>
    <child link="rope_1_gimbal"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="50000.0" friction="0.0"/>
  </joint>
  <link name="rope_1_gimbal"/>
  <joint name="rope_1_sway_y" type="revolute">
    <parent link="rope_1_gimbal"/>
    <child link="rope_1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="50000.0" friction="0.0"/>
  </joint>
  <link name="rope_1">
    <inertial>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <mass value="156.25"/>
      <inertia ixx="127.54720052083333" iyy="127.54720052083333" izz="0.78125" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="3.125"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="0.75"/>
  </link>
  <joint name="rope_2_sway_x" type="revolute">
    <parent link="rope_1"/>
    <child link="rope_2_gimbal"/>
    <origin xyz="0.0 0.0 -3.125" rpy="0 0 0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_2_gimbal"/>
  <joint name="rope_2_sway_y" type="revolute">
    <parent link="rope_2_gimbal"/>
    <child link="rope_2"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_2">
    <inertial>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <mass value="156.25"/>
      <inertia ixx="127.54720052083333" iyy="127.54720052083333" izz="0.78125" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="3.125"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="0.75"/>
  </link>
  <joint name="rope_3_sway_x" type="revolute">
    <parent link="rope_2"/>
    <child link="rope_3_gimbal"/>
    <origin xyz="0.0 0.0 -3.125" rpy="0 0 0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_3_gimbal"/>
  <joint name="rope_3_sway_y" type="revolute">
    <parent link="rope_3_gimbal"/>
    <child link="rope_3"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_3">
    <inertial>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <mass value="156.25"/>
      <inertia ixx="127.54720052083333" iyy="127.54720052083333" izz="0.78125" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="3.125"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="0.75"/>
  </link>
  <joint name="rope_4_sway_x" type="revolute">
    <parent link="rope_3"/>
    <child link="rope_4_gimbal"/>
    <origin xyz="0.0 0.0 -3.125" rpy="0 0 0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_4_gimbal"/>
  <joint name="rope_4_sway_y" type="revolute">
    <parent link="rope_4_gimbal"/>
    <child link="rope_4"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_4">
    <inertial>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <mass value="156.25"/>
      <inertia ixx="127.54720052083333" iyy="127.54720052083333" izz="0.78125" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="3.125"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="0.75"/>
  </link>
  <joint name="rope_5_sway_x" type="revolute">
    <parent link="rope_4"/>
    <child link="rope_5_gimbal"/>
    <origin xyz="0.0 0.0 -3.125" rpy="0 0 0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_5_gimbal"/>
  <joint name="rope_5_sway_y" type="revolute">
    <parent link="rope_5_gimbal"/>
    <child link="rope_5"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_5">
    <inertial>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <mass value="156.25"/>
      <inertia ixx="127.54720052083333" iyy="127.54720052083333" izz="0.78125" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="3.125"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="0.75"/>
  </link>
  <joint name="rope_6_sway_x" type="revolute">
    <parent link="rope_5"/>
    <child link="rope_6_gimbal"/>
    <origin xyz="0.0 0.0 -3.125" rpy="0 0 0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_6_gimbal"/>
  <joint name="rope_6_sway_y" type="revolute">
    <parent link="rope_6_gimbal"/>
    <child link="rope_6"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_6">
    <inertial>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <mass value="156.25"/>
      <inertia ixx="127.54720052083333" iyy="127.54720052083333" izz="0.78125" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="3.125"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="0.75"/>
  </link>
  <joint name="rope_7_sway_x" type="revolute">
    <parent link="rope_6"/>
    <child link="rope_7_gimbal"/>
    <origin xyz="0.0 0.0 -3.125" rpy="0 0 0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_7_gimbal"/>
  <joint name="rope_7_sway_y" type="revolute">
    <parent link="rope_7_gimbal"/>
    <child link="rope_7"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_7">
    <inertial>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <mass value="156.25"/>
      <inertia ixx="127.54720052083333" iyy="127.54720052083333" izz="0.78125" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="3.125"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="0.75"/>
  </link>
  <joint name="rope_8_sway_x" type="revolute">
    <parent link="rope_7"/>
    <child link="rope_8_gimbal"/>
    <origin xyz="0.0 0.0 -3.125" rpy="0 0 0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_8_gimbal"/>
  <joint name="rope_8_sway_y" type="revolute">
    <parent link="rope_8_gimbal"/>
    <child link="rope_8"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="rope_8">
    <inertial>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <mass value="156.25"/>
      <inertia ixx="127.54720052083333" iyy="127.54720052083333" izz="0.78125" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -1.5625" rpy="0 0 0"/>
      <geometry><cylinder radius="0.1" length="3.125"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="0.75"/>
  </link>
  <joint name="hook_mount" type="fixed">
    <parent link="rope_8"/>
    <child link="hook"/>
    <origin xyz="0.0 0.0 -3.125" rpy="0 0 0"/>
  </joint>
  <link name="hook">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="20000.0"/>
      <inertia ixx="21666.666666666668" iyy="21666.666666666668" izz="30000.0" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <geometry><box size="3.0 3.0 2.0"/></geometry>
      <material name="hook"><color rgba="0.95 0.80 0.10 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="60.0"/>
  </link>
</robot>
