<?xml version="1.0"?>
<!-- The paper's arm of two_link_arm.urdf with Coulomb friction added, 0.5 N m at the shoulder and 0.1 N m at
     the elbow (<dynamics friction>; the paper's arm has none), for
     examples/paper_comparison/scenarios/friction_stops_effort.json. Otherwise the same file:
     the paper's two-link direct-drive arm (shared/notes/paper.md, shared/notes/simbody-urdfdom.md).
     Horizontal: both joints turn about z and gravity acts along -z, so G(q) = 0.
     m1 = 4.0 kg, l1 = 0.5 m, lc1 = 0.25 m, I1zz = 2.422 kg m^2 (central);
     m2 = 2.42 kg, lc2 = 0.2 m, I2zz = 0.0992 kg m^2 (central); damping 5.3 and 1.1 N m s.
     Then p1 = m1 lc1^2 + m2 (l1^2 + lc2^2) + I1 + I2 = 3.473, p2 = m2 lc2^2 + I2 = 0.196,
     p3 = m2 l1 lc2 = 0.242.
     The x and y moments do no work in this motion but must make each tensor physical: the triangle
     inequality Ixx + Iyy >= Izz needs Ixx + Iyy >= 2.422 for link 1 and >= 0.0992 for link 2
     (0.01 each would not do). -->
<robot name="two_link_arm_friction">
  <link name="world"/>
  <joint name="shoulder" type="revolute">
    <parent link="world"/>
    <child link="upper_arm"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="5" velocity="10"/>
    <dynamics damping="5.3" friction="0.5"/>
  </joint>
  <link name="upper_arm">
    <inertial>
      <origin xyz="0.25 0 0" rpy="0 0 0"/>
      <mass value="4.0"/>
      <inertia ixx="1.25" ixy="0" ixz="0" iyy="1.25" iyz="0" izz="2.422"/>
    </inertial>
  </link>
  <joint name="elbow" type="revolute">
    <parent link="upper_arm"/>
    <child link="forearm"/>
    <origin xyz="0.5 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.14159" upper="3.14159" effort="5" velocity="10"/>
    <dynamics damping="1.1" friction="0.1"/>
  </joint>
  <link name="forearm">
    <inertial>
      <origin xyz="0.2 0 0" rpy="0 0 0"/>
      <mass value="2.42"/>
      <inertia ixx="0.05" ixy="0" ixz="0" iyy="0.05" iyz="0" izz="0.0992"/>
    </inertial>
  </link>
</robot>
