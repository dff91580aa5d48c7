<?xml version="1.0"?>
<robot name="shipyard_gantry_4rope" xmlns:crane_pin="https://github.com/crane-pin/crane-pin/urdf">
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
    <origin xyz="1.0 1.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="12500.0" friction="0.0"/>
  </joint>
  <link name="rope_1_gimbal"/>
  <joint name="rope_1_sway_y" type="revolute">
    <parent link="rope_1_gimbal"/>
    <child link="rope_1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="12500.0" friction="0.0"/>
  </joint>
  <link name="rope_1">
    <inertial>
      <origin xyz="0.0 0.0 -12.0" rpy="0 0 0"/>
      <mass value="300.0"/>
      <inertia ixx="14400.1875" iyy="14400.1875" izz="0.375" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -12.0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="24.0"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="2.88"/>
  </link>
  <joint name="rope_2_sway_x" type="revolute">
    <parent link="trolley"/>
    <child link="rope_2_gimbal"/>
    <origin xyz="-1.0 1.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="12500.0" friction="0.0"/>
  </joint>
  <link name="rope_2_gimbal"/>
  <joint name="rope_2_sway_y" type="revolute">
    <parent link="rope_2_gimbal"/>
    <child link="rope_2"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="12500.0" friction="0.0"/>
  </joint>
  <link name="rope_2">
    <inertial>
      <origin xyz="0.0 0.0 -12.0" rpy="0 0 0"/>
      <mass value="300.0"/>
      <inertia ixx="14400.1875" iyy="14400.1875" izz="0.375" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -12.0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="24.0"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="2.88"/>
  </link>
  <joint name="rope_3_sway_x" type="revolute">
    <parent link="trolley"/>
    <child link="rope_3_gimbal"/>
    <origin xyz="-1.0 -1.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="12500.0" friction="0.0"/>
  </joint>
  <link name="rope_3_gimbal"/>
  <joint name="rope_3_sway_y" type="revolute">
    <parent link="rope_3_gimbal"/>
    <child link="rope_3"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="12500.0" friction="0.0"/>
  </joint>
  <link name="rope_3">
    <inertial>
      <origin xyz="0.0 0.0 -12.0" rpy="0 0 0"/>
      <mass value="300.0"/>
      <inertia ixx="14400.1875" iyy="14400.1875" izz="0.375" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -12.0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="24.0"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="2.88"/>
  </link>
  <joint name="rope_4_sway_x" type="revolute">
    <parent link="trolley"/>
    <child link="rope_4_gimbal"/>
    <origin xyz="1.0 -1.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 -1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="12500.0" friction="0.0"/>
  </joint>
  <link name="rope_4_gimbal"/>
  <joint name="rope_4_sway_y" type="revolute">
    <parent link="rope_4_gimbal"/>
    <child link="rope_4"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="12500.0" friction="0.0"/>
  </joint>
  <link name="rope_4">
    <inertial>
      <origin xyz="0.0 0.0 -12.0" rpy="0 0 0"/>
      <mass value="300.0"/>
      <inertia ixx="14400.1875" iyy="14400.1875" izz="0.375" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual>
      <origin xyz="0.0 0.0 -12.0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="24.0"/></geometry>
      <material name="rope"><color rgba="0.15 0.15 0.15 1"/></material>
    </visual>
    <crane_pin:aerodynamics cda="2.88"/>
  </link>
  <joint name="block_x" type="prismatic">
    <parent link="trolley"/>
    <child link="block_x_link"/>
    <origin xyz="0.0 0.0 -25.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-25.0" upper="25.0" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="block_x_link"/>
  <joint name="block_y" type="prismatic">
    <parent link="block_x_link"/>
    <child link="block_y_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-25.0" upper="25.0" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="block_y_link"/>
  <joint name="block_z" type="prismatic">
    <parent link="block_y_link"/>
    <child link="block_z_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-25.0" upper="25.0" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="block_z_link"/>
  <joint name="block_yaw" type="revolute">
    <parent link="block_z_link"/>
    <child link="block_yaw_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit lower="-3.141592653589793" upper="3.141592653589793" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="block_yaw_link"/>
  <joint name="block_pitch" type="revolute">
    <parent link="block_yaw_link"/>
    <child link="block_pitch_link"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="0.0 1.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
  </joint>
  <link name="block_pitch_link"/>
  <joint name="block_roll" type="revolute">
    <parent link="block_pitch_link"/>
    <child link="hook"/>
    <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
    <axis xyz="1.0 0.0 0.0"/>
    <limit lower="-1.2" upper="1.2" effort="0.0" velocity="100.0"/>
    <dynamics damping="0.0" friction="0.0"/>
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
  </link>
  <joint name="hook_wind_mount" type="fixed">
    <parent link="hook"/>
    <child link="hook_wind"/>
    <origin xyz="0.5 0.0 0.0" rpy="0 0 0"/>
  </joint>
  <link name="hook_wind">
    <crane_pin:aerodynamics cda="60.0"/>
  </link>
  <crane_pin:loop_closure name="rope_1" type="point" parent_link="rope_1" parent_point="0.0 0.0 -24.0" child_link="hook" child_point="1.0 1.0 1.0"/>
  <crane_pin:loop_closure name="rope_2" type="point" parent_link="rope_2" parent_point="0.0 0.0 -24.0" child_link="hook" child_point="-1.0 1.0 1.0"/>
  <crane_pin:loop_closure name="rope_3" type="point" parent_link="rope_3" parent_point="0.0 0.0 -24.0" child_link="hook" child_point="-1.0 -1.0 1.0"/>
  <crane_pin:loop_closure name="rope_4" type="point" parent_link="rope_4" parent_point="0.0 0.0 -24.0" child_link="hook" child_point="1.0 -1.0 1.0"/>
  <crane_pin:suspension_point link="trolley" point="0 0 0"/>
</robot>
