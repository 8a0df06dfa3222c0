<?xml version="1.0"?>
<!-- written by jointsim (components.physics.urdf.dh_as_urdf) from the standard DH links of sooss_4dof -->
<robot name="sooss_4dof">
  <link name="base"/>
  <joint name="joint1" type="continuous">
    <parent link="base"/>
    <child link="turn1"/>
    <origin xyz="0 0 0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="turn1"/>
  <joint name="dh1" type="fixed">
    <parent link="turn1"/>
    <child link="link1"/>
    <origin xyz="0.0 0.0 0.0" rpy="-1.5707963267948966 0.0 0.0"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.0 0.0 0.0" rpy="0 0 0"/>
      <mass value="4.229"/>
      <inertia ixx="0.0088809" ixy="0.0" ixz="0.0" iyy="0.0076122" iyz="0.0" izz="0.0088809"/>
    </inertial>
  </link>
  <joint name="joint2" type="continuous">
    <parent link="link1"/>
    <child link="turn2"/>
    <origin xyz="0 0 0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="turn2"/>
  <joint name="dh2" type="fixed">
    <parent link="turn2"/>
    <child link="link2"/>
    <origin xyz="0.53 0.0 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="-0.265 0.0 0.0" rpy="0 0 0"/>
      <mass value="7.73"/>
      <inertia ixx="0.009662500000000003" ixy="0.0" ixz="0.0" iyy="0.1857776666666667" iyz="0.0" izz="0.1857776666666667"/>
    </inertial>
  </link>
  <joint name="joint3" type="continuous">
    <parent link="link2"/>
    <child link="turn3"/>
    <origin xyz="0 0 0" rpy="0.0 0.0 0.0"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="turn3"/>
  <joint name="dh3" type="fixed">
    <parent link="turn3"/>
    <child link="link3"/>
    <origin xyz="0.39 0.0 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="-0.195 0.0 0.0" rpy="0 0 0"/>
      <mass value="6.64"/>
      <inertia ixx="0.005312" ixy="0.0" ixz="0.0" iyy="0.086818" iyz="0.0" izz="0.086818"/>
    </inertial>
  </link>
  <joint name="joint4" type="continuous">
    <parent link="link3"/>
    <child link="turn4"/>
    <origin xyz="0 0 0" rpy="0.0 0.0 0.20943951023931956"/>
    <axis xyz="0 0 1"/>
  </joint>
  <link name="turn4"/>
  <joint name="dh4" type="fixed">
    <parent link="turn4"/>
    <child link="link4"/>
    <origin xyz="0.225 0.0 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
  <link name="link4">
    <inertial>
      <origin xyz="-0.1125 0.0 0.0" rpy="0 0 0"/>
      <mass value="4.02"/>
      <inertia ixx="0.00246225" ixy="0.0" ixz="0.0" iyy="0.0181905" iyz="0.0" izz="0.0181905"/>
    </inertial>
  </link>
</robot>
