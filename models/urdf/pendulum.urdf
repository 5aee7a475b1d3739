<?xml version="1.0"?>
<!-- A one-joint arm: a rod turning about z, so load it with gravity (0, -9.81, 0) to swing it in the x-y plane.
     Mass 1.0 kg with its centre 0.2 m along the rod's x axis, central moment about z 0.02 kg m^2
     (0.06 kg m^2 about the joint), damping 0.3 N m s. -->
<robot name="pendulum">
  <link name="world"/>
  <joint name="j1" type="revolute">
    <parent link="world"/>
    <child link="l1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="20" velocity="10"/>
    <dynamics damping="0.3"/>
  </joint>
  <link name="l1">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.02" iyz="0" izz="0.02"/>
    </inertial>
  </link>
</robot>
