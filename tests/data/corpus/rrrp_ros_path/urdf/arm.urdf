<?xml version="1.0"?>
<!-- RRRP SCARA with hand-written angles: the quill frame is flipped with rpy="3.14 0 0" (pi
     rounded), so the prismatic axis is anti-parallel to the others and 0.09 deg off. -->
<robot name="ros_path_rrrp">
  <link name="base">
    <visual><geometry><mesh filename="package://remote_meshes/meshes/link.stl"/></geometry></visual>
  </link>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="arm1"/>
    <origin xyz="0 0 0.3"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.8" upper="2.8" effort="50" velocity="3"/>
    <dynamics damping="0.4" friction="0.1"/>
  </joint>
  <link name="arm1">
    <inertial><origin xyz="0.15 0 0"/><mass value="5"/>
      <inertia ixx="0.008" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.05"/></inertial>
    <visual><geometry><mesh filename="package://remote_meshes/meshes/link.stl"/></geometry></visual>
  </link>
  <joint name="j2" type="revolute">
    <parent link="arm1"/><child link="arm2"/>
    <origin xyz="0.3 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.6" upper="2.6" effort="30" velocity="4"/>
    <dynamics damping="0.3"/>
  </joint>
  <link name="arm2">
    <inertial><origin xyz="0.12 0 0"/><mass value="3"/>
      <inertia ixx="0.004" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/></inertial>
  </link>
  <!-- a massless mounting link between the forearm and the wrist motor -->
  <joint name="wrist_mount" type="fixed">
    <parent link="arm2"/><child link="mount"/>
    <origin xyz="0.25 0 0"/>
  </joint>
  <link name="mount"/>
  <joint name="j3" type="revolute">
    <parent link="mount"/><child link="wrist"/>
    <origin xyz="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.1" upper="3.1" effort="5" velocity="8"/>
    <dynamics damping="0.02"/>
  </joint>
  <link name="wrist">
    <inertial><mass value="0.8"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.003"/></inertial>
  </link>
  <joint name="j4" type="prismatic">
    <parent link="wrist"/><child link="rod"/>
    <origin xyz="0 0 0" rpy="3.14 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.05" upper="0.15" effort="100" velocity="0.5"/>
    <dynamics damping="0.1"/>
  </joint>
  <link name="rod">
    <inertial><origin xyz="0 0 0.05"/><mass value="0.6"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.0001"/></inertial>
  </link>
</robot>
