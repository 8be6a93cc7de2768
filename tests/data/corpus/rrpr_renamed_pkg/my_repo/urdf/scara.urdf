<?xml version="1.0"?>
<!-- RRPR SCARA as exported for ROS: world link, transmissions, gazebo plugins, no damping. -->
<robot name="renamed_pkg_scara">
  <link name="world"/>
  <joint name="world_to_base" type="fixed">
    <parent link="world"/>
    <child link="base_link"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
  </joint>
  <link name="base_link">
    <inertial><origin xyz="0 0 0.2"/><mass value="8"/>
      <inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.05"/></inertial>
    <visual><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.08" length="0.4"/></geometry></visual>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base_link"/><child link="upper_arm"/>
    <origin xyz="0 0 0.4" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="80" velocity="4"/>
  </joint>
  <link name="upper_arm">
    <inertial><origin xyz="0.175 0 0"/><mass value="6"/>
      <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.07" iyz="0" izz="0.07"/></inertial>
    <visual><geometry><mesh filename="package://scara_description/meshes/upper_arm.stl"/></geometry></visual>
    <collision><geometry><mesh filename="package://scara_description/meshes/upper_arm.stl"/></geometry></collision>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/><child link="forearm"/>
    <origin xyz="0.35 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.5" upper="2.5" effort="40" velocity="5"/>
  </joint>
  <link name="forearm">
    <inertial><origin xyz="0.15 0 0"/><mass value="4"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial>
    <visual><origin xyz="0.15 0 0"/><geometry><box size="0.3 0.08 0.06"/></geometry></visual>
  </link>
  <joint name="quill" type="prismatic">
    <parent link="forearm"/><child link="spline"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 -1"/>
    <limit lower="0" upper="0.18" effort="150" velocity="1"/>
  </joint>
  <link name="spline">
    <inertial><origin xyz="0 0 -0.1"/><mass value="1.5"/>
      <inertia ixx="0.005" ixy="0" ixz="0" iyy="0.005" iyz="0" izz="0.0003"/></inertial>
    <visual><origin xyz="0 0 -0.1"/><geometry><cylinder radius="0.015" length="0.3"/></geometry></visual>
  </link>
  <joint name="wrist" type="continuous">
    <parent link="spline"/><child link="tool"/>
    <origin xyz="0 0 -0.25" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="tool">
    <inertial><mass value="0.4"/>
      <inertia ixx="0.0004" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0004"/></inertial>
    <visual><geometry><cylinder radius="0.03" length="0.03"/></geometry></visual>
  </link>
  <transmission name="shoulder_trans">
    <type>transmission_interface/SimpleTransmission</type>
    <joint name="shoulder"><hardwareInterface>hardware_interface/EffortJointInterface</hardwareInterface></joint>
    <actuator name="shoulder_motor"><mechanicalReduction>50</mechanicalReduction></actuator>
  </transmission>
  <gazebo reference="upper_arm"><material>Gazebo/Orange</material></gazebo>
  <gazebo>
    <plugin name="gazebo_ros_control" filename="libgazebo_ros_control.so">
      <robotNamespace>/scara</robotNamespace>
    </plugin>
  </gazebo>
</robot>
