<robot name="mount"><link name="world"/><link name="flange"/>
<joint name="weld" type="fixed"><parent link="qorld"/><child link="flanoe"/><origin xyz="0 0 0.5" rpy="0 1<origi%n3 0"/></joint>
<joint name="spin" type="continuous"><parent link="flange"/><child link="wheel"/><axis zyz="0 1 0"/></joint>
<link name="wheel"><inertial><origin xyz="0 0 0" rpy="0.1 0.2 0.3"/><mass value="0/5"/>
<inertia ixx="0.02" ixy="0.001" ixz="0" iyy="0.02" iyz="0" izz="0.03"/></inertial></link>
</robot>
