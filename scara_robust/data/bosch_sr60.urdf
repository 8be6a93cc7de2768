<?xml version="1.0"?>
<!--
  Bosch Turboscara SR 60, RRTR, as used in the ISMCR 2018 paper (see docs/paper.md).

  From the paper: m1 = 15 kg, m2 = 12 kg, m3 = 3 kg (everything moved by joint 3 except the payload:
  quill 2.5 kg + tool flange 0.5 kg), l1 = 0.5 m, l2 = 0.4 m, nominal viscous friction of Table 1
  (0.5 N m s/rad on the revolute joints, 0.05 N s/m on the prismatic joint) in <dynamics damping>.

  Assumptions (the paper gives no inertias or centres of mass):
  * arm segments are uniform boxes: link 1 0.50 x 0.12 x 0.10 m, link 2 0.40 x 0.10 x 0.08 m,
    centre of mass at mid-length, principal axes along the segment;
  * the quill is a uniform steel-like cylinder r = 0.02 m, 0.40 m long, centred 0.10 m below
    the joint 3 frame; the flange a cylinder r = 0.04 m, 0.03 m high;
  * all centres of mass lie on the vertical plane of the arm at the joint height, so the axes of
    joints 1, 2, 4 stay principal and the planar dynamics is the textbook SCARA Lagrangian.
  Joint 3 is prismatic along the downward vertical (axis 0 0 -1): positive q3 lowers the tool, so
  the gravity term on joint 3 is -(m3 + m4) g as in the paper. The payload is not part of this file:
  scara_robust attaches it to joint 4.
  Joint limits follow the SR 60 datasheet class (about +-150 deg on joints 1, 2, 200 mm stroke);
  the simulation of the paper does not enforce them.
-->
<robot name="bosch_turboscara_sr60">
  <material name="base_grey"><color rgba="0.35 0.35 0.38 1"/></material>
  <material name="link1_orange"><color rgba="0.95 0.55 0.10 1"/></material>
  <material name="link2_blue"><color rgba="0.15 0.45 0.85 1"/></material>
  <material name="quill_steel"><color rgba="0.80 0.80 0.82 1"/></material>
  <material name="flange_green"><color rgba="0.20 0.70 0.30 1"/></material>

  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.3" rpy="0 0 0"/>
      <mass value="25.0"/>
      <inertia ixx="0.8" ixy="0" ixz="0" iyy="0.8" iyz="0" izz="0.2"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.015" rpy="0 0 0"/>
      <geometry><box size="0.30 0.30 0.03"/></geometry>
      <material name="base_grey"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.28" rpy="0 0 0"/>
      <geometry><cylinder radius="0.09" length="0.50"/></geometry>
      <material name="base_grey"/>
    </visual>
  </link>

  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0.60" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.618" upper="2.618" effort="120" velocity="6.0"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="15.0"/>
      <!-- uniform box 0.50 x 0.12 x 0.10: I = m/12 (b^2 + c^2) -->
      <inertia ixx="0.030500" ixy="0" ixz="0" iyy="0.325000" iyz="0" izz="0.330500"/>
    </inertial>
    <visual>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <geometry><box size="0.50 0.12 0.10"/></geometry>
      <material name="link1_orange"/>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.12"/></geometry>
      <material name="link1_orange"/>
    </visual>
  </link>

  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.50 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.618" upper="2.618" effort="80" velocity="8.0"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>

  <link name="link2">
    <inertial>
      <origin xyz="0.20 0 0" rpy="0 0 0"/>
      <mass value="12.0"/>
      <!-- uniform box 0.40 x 0.10 x 0.08 -->
      <inertia ixx="0.016400" ixy="0" ixz="0" iyy="0.166400" iyz="0" izz="0.170000"/>
    </inertial>
    <visual>
      <origin xyz="0.20 0 0.09" rpy="0 0 0"/>
      <geometry><box size="0.40 0.10 0.08"/></geometry>
      <material name="link2_blue"/>
    </visual>
    <visual>
      <origin xyz="0 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.065" length="0.09"/></geometry>
      <material name="link2_blue"/>
    </visual>
    <visual>
      <origin xyz="0.40 0 0.09" rpy="0 0 0"/>
      <geometry><cylinder radius="0.055" length="0.10"/></geometry>
      <material name="link2_blue"/>
    </visual>
  </link>

  <joint name="joint3" type="prismatic">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.40 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0.0" upper="0.20" effort="400" velocity="1.0"/>
    <dynamics damping="0.05" friction="0"/>
  </joint>

  <link name="link3">
    <inertial>
      <origin xyz="0 0 -0.10" rpy="0 0 0"/>
      <mass value="2.5"/>
      <!-- uniform cylinder r = 0.02, length 0.40: Izz = m r^2/2, Ixx = m (3 r^2 + L^2)/12 -->
      <inertia ixx="0.033583" ixy="0" ixz="0" iyy="0.033583" iyz="0" izz="0.000500"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.10" rpy="0 0 0"/>
      <geometry><cylinder radius="0.02" length="0.40"/></geometry>
      <material name="quill_steel"/>
    </visual>
  </link>

  <joint name="joint4" type="revolute">
    <parent link="link3"/>
    <child link="link4"/>
    <origin xyz="0 0 -0.30" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-6.283" upper="6.283" effort="20" velocity="12.0"/>
    <dynamics damping="0.5" friction="0"/>
  </joint>

  <link name="link4">
    <inertial>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <mass value="0.5"/>
      <!-- uniform cylinder r = 0.04, height 0.03 -->
      <inertia ixx="0.0002375" ixy="0" ixz="0" iyy="0.0002375" iyz="0" izz="0.000400"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.015" rpy="0 0 0"/>
      <geometry><cylinder radius="0.04" length="0.03"/></geometry>
      <material name="flange_green"/>
    </visual>
    <visual>
      <origin xyz="0.03 0 -0.015" rpy="0 0 0"/>
      <geometry><box size="0.03 0.012 0.012"/></geometry>
      <material name="flange_green"/>
    </visual>
  </link>
</robot>
