<?xml version="1.0"?>
<!-- PRRR SCARA (lift column first) with a two-finger gripper; placeholder inertias (mass 1,
     I = 1) as CAD exporters write them; meshes that are not there. -->
<robot name="prrr_gripper">
  <link name="base_link">
    <visual><geometry><mesh filename="package://vendor_meshes/base.dae"/></geometry></visual>
  </link>
  <joint name="lift" type="prismatic">
    <parent link="base_link"/><child link="column"/>
    <origin xyz="0 0 0.2"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.1" upper="0.3" effort="300" velocity="0.5"/>
    <dynamics damping="1.0"/>
  </joint>
  <link name="column">
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><geometry><mesh filename="meshes/column.stl"/></geometry></visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="column"/><child link="link1"/>
    <origin xyz="0 0 0.1"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="60" velocity="3"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link1">
    <inertial><origin xyz="0.2 0 0"/><mass value="1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
    <visual><geometry><mesh filename="meshes/link1.stl"/></geometry></visual>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="link1"/><child link="link2"/>
    <origin xyz="0.4 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="4"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="link2">
    <inertial><origin xyz="0.15 0 0"/><mass value="1"/>
      <inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <joint name="wrist" type="revolute">
    <parent link="link2"/><child link="hand"/>
    <origin xyz="0.3 0 -0.05"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="10" velocity="6"/>
    <dynamics damping="0.5"/>
  </joint>
  <link name="hand">
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <joint name="finger_left" type="prismatic">
    <parent link="hand"/><child link="finger_l"/>
    <origin xyz="0 0.02 -0.05"/>
    <axis xyz="0 1 0"/>
    <limit lower="0" upper="0.03" effort="20" velocity="0.1"/>
  </joint>
  <link name="finger_l">
    <inertial><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
  <joint name="finger_right" type="prismatic">
    <parent link="hand"/><child link="finger_r"/>
    <origin xyz="0 -0.02 -0.05"/>
    <axis xyz="0 -1 0"/>
    <limit lower="0" upper="0.03" effort="20" velocity="0.1"/>
  </joint>
  <link name="finger_r">
    <inertial><mass value="0.05"/><inertia ixx="1e-5" ixy="0" ixz="0" iyy="1e-5" iyz="0" izz="1e-5"/></inertial>
  </link>
</robot>
