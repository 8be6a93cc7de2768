<?xml version="1.0"?>
<!-- A compact table-top SCARA (RRPR) for the "design for your own arm" example:
     l1 = 0.325 m, l2 = 0.275 m, uniform-box links, a quill with a tool-changer flange. -->
<robot name="compact_scara">
  <material name="grey"><color rgba="0.4 0.4 0.45 1"/></material>
  <material name="white"><color rgba="0.92 0.92 0.92 1"/></material>
  <material name="red"><color rgba="0.85 0.2 0.2 1"/></material>
  <link name="base">
    <visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.07" length="0.4"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="arm1"/>
    <origin xyz="0 0 0.45"/><axis xyz="0 0 1"/>
    <limit lower="-2.9" upper="2.9" effort="60" velocity="6"/>
    <dynamics damping="0.3"/>
  </joint>
  <link name="arm1">
    <inertial><origin xyz="0.16 0 0"/><mass value="6.0"/>
      <inertia ixx="0.01" iyy="0.06" izz="0.065" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.1625 0 0"/><geometry><box size="0.325 0.1 0.08"/></geometry><material name="white"/></visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="arm1"/><child link="arm2"/>
    <origin xyz="0.325 0 0.08"/><axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="30" velocity="8"/>
    <dynamics damping="0.2"/>
  </joint>
  <link name="arm2">
    <inertial><origin xyz="0.14 0 0"/><mass value="4.0"/>
      <inertia ixx="0.005" iyy="0.03" izz="0.032" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0.1375 0 0"/><geometry><box size="0.275 0.08 0.07"/></geometry><material name="white"/></visual>
  </link>
  <joint name="quill" type="prismatic">
    <parent link="arm2"/><child link="spline"/>
    <origin xyz="0.275 0 0"/><axis xyz="0 0 -1"/>
    <limit lower="0" upper="0.15" effort="200" velocity="1"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="spline">
    <inertial><origin xyz="0 0 -0.05"/><mass value="1.2"/>
      <inertia ixx="0.004" iyy="0.004" izz="0.0002" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.05"/><geometry><cylinder radius="0.015" length="0.3"/></geometry><material name="grey"/></visual>
  </link>
  <joint name="wrist" type="revolute">
    <parent link="spline"/><child link="tool"/>
    <origin xyz="0 0 -0.2"/><axis xyz="0 0 1"/>
    <limit lower="-6.28" upper="6.28" effort="5" velocity="15"/>
    <dynamics damping="0.02"/>
  </joint>
  <link name="tool">
    <inertial><origin xyz="0 0 -0.02"/><mass value="0.4"/>
      <inertia ixx="0.0004" iyy="0.0004" izz="0.0006" ixy="0" ixz="0" iyz="0"/></inertial>
    <visual><origin xyz="0 0 -0.02"/><geometry><cylinder radius="0.035" length="0.04"/></geometry><material name="red"/></visual>
  </link>
</robot>
