<?xml version="1.0"?>
<robot name="cad_export">
  <link name="world"/>
  <joint name="hinge" type="revolute">
    <parent link="world"/><child link="frame"/>
    <axis xyz="1 2 2"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  <link name="frame"/>
  <joint name="mount" type="fixed">
    <parent link="frame"/><child link="flange"/>
    <origin xyz="0.2 0 0"/>
  </joint>
  <link name="flange"/>
  <joint name="bolt" type="fixed">
    <parent link="flange"/><child link="part"/>
    <origin xyz="0 0.1 -0.3" rpy="0.1 0 0"/>
  </joint>
  <link name="part">
    <inertial>
      <origin xyz="0.3 -0.1 0.2" rpy="0.4 -0.7 1.1"/>
      <mass value="2.5"/>
      <inertia ixx="0.04" ixy="0.002" ixz="-0.001" iyy="0.05" iyz="0.003" izz="0.06"/>
    </inertial>
  </link>
</robot>
