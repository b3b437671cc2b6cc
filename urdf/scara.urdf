<?xml version='1.0' encoding='utf-8'?>
<robot name="scara">
  <link name="base_link">
    <visual name="base_link_visual">
      <geometry>
        <cylinder radius="0.12" length="0.7"/>
      </geometry>
      <origin xyz="0.0 0.0 0.35" rpy="0.0 -0.0 0.0"/>
      <material name="base_link_color">
        <color rgba="0.3 0.3 0.3 1.0"/>
      </material>
    </visual>
    <collision name="base_link_collision">
      <geometry>
        <cylinder radius="0.12" length="0.7"/>
      </geometry>
      <origin xyz="0.0 0.0 0.35" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="link1">
    <inertial>
      <origin xyz="0.25 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="15.0"/>
      <inertia ixx="0.02087" ixy="0.0" ixz="0.0" iyy="0.02087" iyz="0.0" izz="0.02087"/>
    </inertial>
    <visual name="link1_visual">
      <geometry>
        <box size="0.5 0.12 0.08"/>
      </geometry>
      <origin xyz="0.25 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="link1_color">
        <color rgba="0.9 0.5 0.1 1.0"/>
      </material>
    </visual>
    <collision name="link1_collision">
      <geometry>
        <box size="0.5 0.12 0.08"/>
      </geometry>
      <origin xyz="0.25 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="link2">
    <inertial>
      <origin xyz="0.2 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="12.0"/>
      <inertia ixx="0.087" ixy="0.0" ixz="0.0" iyy="0.087" iyz="0.0" izz="0.087"/>
    </inertial>
    <visual name="link2_visual">
      <geometry>
        <box size="0.4 0.1 0.06"/>
      </geometry>
      <origin xyz="0.2 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="link2_color">
        <color rgba="0.9 0.6 0.2 1.0"/>
      </material>
    </visual>
    <collision name="link2_collision">
      <geometry>
        <box size="0.4 0.1 0.06"/>
      </geometry>
      <origin xyz="0.2 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="link3">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="3.0"/>
      <inertia ixx="0.05" ixy="0.0" ixz="0.0" iyy="0.05" iyz="0.0" izz="0.05"/>
    </inertial>
    <visual name="link3_visual">
      <geometry>
        <cylinder radius="0.02" length="0.6"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="link3_color">
        <color rgba="0.7 0.7 0.75 1.0"/>
      </material>
    </visual>
    <collision name="link3_collision">
      <geometry>
        <cylinder radius="0.02" length="0.6"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="link4">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <mass value="3.0"/>
      <inertia ixx="0.02" ixy="0.0" ixz="0.0" iyy="0.02" iyz="0.0" izz="0.02"/>
    </inertial>
    <visual name="link4_visual">
      <geometry>
        <cylinder radius="0.04" length="0.03"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="link4_color">
        <color rgba="0.2 0.4 0.8 1.0"/>
      </material>
    </visual>
    <collision name="link4_collision">
      <geometry>
        <cylinder radius="0.04" length="0.03"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    </collision>
  </link>
  <link name="tool0"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0.0 0.0 0.7" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="300.0" velocity="6.0" lower="-2.6" upper="2.6"/>
    <dynamics damping="5.0" friction="10.0"/>
  </joint>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0.0 0.08" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="100.0" velocity="6.0" lower="-2.6" upper="2.6"/>
    <dynamics damping="5.0" friction="10.0"/>
  </joint>
  <joint name="joint3" type="prismatic">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="200.0" velocity="1.0" lower="-0.42" upper="0.0"/>
    <dynamics damping="5.0" friction="10.0"/>
  </joint>
  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0.0 0.0 -0.3" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 -1.0"/>
    <limit effort="150.0" velocity="20.0" lower="-6.283185307179586" upper="6.283185307179586"/>
    <dynamics damping="5.0" friction="10.0"/>
  </joint>
  <joint name="tool0_joint" type="fixed">
    <parent link="link4"/>
    <child link="tool0"/>
    <origin xyz="0.0 0.0 -0.015" rpy="0.0 -0.0 0.0"/>
  </joint>
</robot>
