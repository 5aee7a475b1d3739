<?xml version="1.0"?>
<!-- A spatial arm for testing the URDF-to-Simbody mapping away from the planar special case: a yaw joint
     about z, a pitch joint about y, a prismatic joint along the forearm, a wrist joint about a skew axis,
     and a welded tool. Joint origins and inertial frames are rotated (rpy), inertia tensors have products
     of inertia, and one joint has no <dynamics> (damping 0). Gravity along -z. -->
<robot name="spatial_arm">
  <link name="base_link">
    <inertial>
      <origin xyz="0 0 0.05" rpy="0 0 0"/>
      <mass value="5.0"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.08"/>
    </inertial>
  </link>
  <joint name="yaw" type="continuous">
    <parent link="base_link"/>
    <child link="turret"/>
    <origin xyz="0 0 0.1" rpy="0 0 0.3"/>
    <axis xyz="0 0 1"/>
    <dynamics damping="0.8"/>
  </joint>
  <link name="turret">
    <inertial>
      <origin xyz="0.01 0.02 0.1" rpy="0.2 -0.1 0.4"/>
      <mass value="2.0"/>
      <inertia ixx="0.02" ixy="0.001" ixz="-0.002" iyy="0.025" iyz="0.0015" izz="0.015"/>
    </inertial>
  </link>
  <joint name="pitch" type="revolute">
    <parent link="turret"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0.2" rpy="0.1 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="50" velocity="5"/>
    <dynamics damping="0.6"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.2 0 0.01" rpy="0 0.3 0"/>
      <mass value="1.5"/>
      <inertia ixx="0.002" ixy="0" ixz="0.0005" iyy="0.03" iyz="0" izz="0.03"/>
    </inertial>
  </link>
  <joint name="extend" type="prismatic">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.4 0 0" rpy="0 0 -0.2"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.1" upper="0.2" effort="100" velocity="1"/>
    <dynamics damping="4.0"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0.1 0.01 0" rpy="-0.3 0.2 0.1"/>
      <mass value="0.8"/>
      <inertia ixx="0.001" ixy="0.0001" ixz="0" iyy="0.008" iyz="-0.0002" izz="0.0085"/>
    </inertial>
  </link>
  <joint name="wrist" type="revolute">
    <parent link="forearm"/>
    <child link="hand"/>
    <origin xyz="0.25 0 0" rpy="0 0.5 0"/>
    <axis xyz="0.6 0 0.8"/>
    <limit lower="-3" upper="3" effort="10" velocity="8"/>
  </joint>
  <link name="hand">
    <inertial>
      <origin xyz="0.03 0 0.02" rpy="0.4 0.1 -0.5"/>
      <mass value="0.4"/>
      <inertia ixx="0.0006" ixy="0.00005" ixz="0.00002" iyy="0.0008" iyz="0" izz="0.001"/>
    </inertial>
  </link>
  <joint name="tool_mount" type="fixed">
    <parent link="hand"/>
    <child link="tool"/>
    <origin xyz="0.08 0 0" rpy="0 0 0.7"/>
  </joint>
  <link name="tool">
    <inertial>
      <origin xyz="0.02 0 0" rpy="0 0.2 0"/>
      <mass value="0.2"/>
      <inertia ixx="0.0001" ixy="0" ixz="0" iyy="0.0003" iyz="0" izz="0.0003"/>
    </inertial>
  </link>
</robot>
