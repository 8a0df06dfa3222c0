<?xml version="1.0"?>
<!-- A test arm of our own (not tuned to any robot): a revolute joint about a tilted axis, a
     prismatic joint, a continuous joint; a fixed sensor plate merged into a link; inertials with
     rotated origins; a tool flange on a fixed joint. -->
<robot name="slider_arm">
  <link name="world"/>
  <joint name="mount" type="fixed">
    <parent link="world"/><child link="base"/>
    <origin xyz="0.1 -0.2 0.3" rpy="0.1 0.0 0.3"/>
  </joint>
  <link name="base">
    <inertial><mass value="5.0"/><inertia ixx="0.1" ixy="0" ixz="0" iyy="0.1" iyz="0" izz="0.1"/></inertial>
  </link>
  <joint name="swing" type="revolute">
    <parent link="base"/><child link="column"/>
    <origin xyz="0 0 0.2" rpy="0 0.2 0"/>
    <axis xyz="0.2 0.1 1"/>
    <limit lower="-2.5" upper="2.5" effort="80" velocity="2"/>
    <dynamics damping="0.7" friction="1.5"/>
  </joint>
  <link name="column">
    <inertial><origin xyz="0.01 0.02 0.15" rpy="0.3 -0.2 0.1"/><mass value="3.0"/>
      <inertia ixx="0.05" ixy="0.001" ixz="-0.002" iyy="0.04" iyz="0.003" izz="0.02"/></inertial>
  </link>
  <joint name="plate_mount" type="fixed">
    <parent link="column"/><child link="plate"/>
    <origin xyz="0.05 0 0.1" rpy="0 0 1.0"/>
  </joint>
  <link name="plate">
    <inertial><origin xyz="0.02 0 0" rpy="0 0 0"/><mass value="0.4"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.002" iyz="0" izz="0.001"/></inertial>
  </link>
  <joint name="lift" type="prismatic">
    <parent link="column"/><child link="carriage"/>
    <origin xyz="0 0.05 0.3" rpy="0.1 0 0"/>
    <axis xyz="0 0.3 1"/>
    <limit lower="-0.2" upper="0.4" effort="300" velocity="0.5"/>
  </joint>
  <link name="carriage">
    <inertial><origin xyz="0.05 0 0.02" rpy="0 0.4 0"/><mass value="1.5"/>
      <inertia ixx="0.01" ixy="0" ixz="0.001" iyy="0.012" iyz="0" izz="0.008"/></inertial>
  </link>
  <joint name="wrist" type="continuous">
    <parent link="carriage"/><child link="hand"/>
    <origin xyz="0.2 0 0" rpy="0 1.2 0"/>
    <axis xyz="1 0 0"/>
  </joint>
  <link name="hand">
    <inertial><origin xyz="0.03 0.01 0" rpy="0.5 0 0"/><mass value="0.8"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.003" iyz="0.0002" izz="0.0025"/></inertial>
  </link>
  <joint name="flange" type="fixed">
    <parent link="hand"/><child link="tool"/>
    <origin xyz="0.1 0 0" rpy="0 0 0.5"/>
  </joint>
  <link name="tool"/>
</robot>
