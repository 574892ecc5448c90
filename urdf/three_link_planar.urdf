<?xml version="1.0"?>
<!-- A 3-link planar arm in the vertical x-z plane (gravity -z): uniform rods of lengths
     0.5, 0.4, 0.3 m and masses 2.0, 1.5, 1.0 kg (COM at mid-length, I = m l^2 / 12 about the
     axes across the rod, a thin-rod 1e-4 kg m^2 along it), joints about -y with +-170 deg limits. -->
<robot name="three_link_planar">
  <link name="base_link"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.96706" upper="2.96706" effort="300" velocity="10"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="2.0"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.04166666667" iyz="0" izz="0.04166666667"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.96706" upper="2.96706" effort="300" velocity="10"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
  </link>
  <joint name="joint3" type="revolute">
    <parent link="link2"/>
    <child link="link3"/>
    <origin xyz="0.4 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-2.96706" upper="2.96706" effort="300" velocity="10"/>
  </joint>
  <link name="link3">
    <inertial>
      <origin xyz="0.15 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0075" iyz="0" izz="0.0075"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="link3"/>
    <child link="tip"/>
    <origin xyz="0.3 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
