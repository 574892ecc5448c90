<?xml version="1.0"?>
<!-- The 2-link planar arm of Xu & Qiao (2013), Sec. 4, eqs. (40)-(41): links r1 = 1 m and
     r2 = 0.8 m, point masses m1 = m2 = 0.5 kg at the link tips (no rotational inertia).
     The arm moves in the vertical x-z plane (gravity -z, as in every URDF); both joints turn
     about -y, so q is measured from the x axis and a positive q lifts the link (the paper's
     convention: G1 = (m1+m2) r1 g cos q1 + m2 r2 g cos(q1+q2)). The limits (+-2 pi) only
     bound the simulation; the paper's arm has none. -->
<robot name="two_link_paper">
  <link name="base_link"/>
  <joint name="joint1" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="2000" velocity="30"/>
  </joint>
  <link name="link1">
    <inertial>
      <origin xyz="1.0 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="joint2" type="revolute">
    <parent link="link1"/>
    <child link="link2"/>
    <origin xyz="1.0 0 0" rpy="0 0 0"/>
    <axis xyz="0 -1 0"/>
    <limit lower="-6.283185307179586" upper="6.283185307179586" effort="2000" velocity="30"/>
  </joint>
  <link name="link2">
    <inertial>
      <origin xyz="0.8 0 0" rpy="0 0 0"/>
      <mass value="0.5"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="link2"/>
    <child link="tip"/>
    <origin xyz="0.8 0 0" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
