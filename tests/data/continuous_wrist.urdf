<?xml version="1.0"?>
<!-- A 3-joint test arm whose last joint is continuous (a wrist that turns without end),
     and its twin file with that joint revolute: same links, same dynamics. -->
<robot name="continuous_wrist">
  <link name="base"/>
  <link name="upper">
    <inertial><origin xyz="0.2 0 0"/><mass value="2.0"/>
      <inertia ixx="0.002" ixy="0" ixz="0" iyy="0.03" iyz="0" izz="0.03"/></inertial>
  </link>
  <link name="fore">
    <inertial><origin xyz="0.15 0 0"/><mass value="1.0"/>
      <inertia ixx="0.001" ixy="0" ixz="0" iyy="0.008" iyz="0" izz="0.008"/></inertial>
  </link>
  <link name="hand">
    <inertial><origin xyz="0.01 0.02 0.03"/><mass value="0.3"/>
      <inertia ixx="0.0004" ixy="0.00001" ixz="0" iyy="0.0003" iyz="0" izz="0.0002"/></inertial>
  </link>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="40" velocity="5"/><dynamics damping="0.1" friction="0.2"/>
  </joint>
  <joint name="elbow" type="revolute">
    <parent link="upper"/><child link="fore"/><origin xyz="0.4 0 0" rpy="1.5708 0 0"/>
    <axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="20" velocity="5"/>
  </joint>
  <joint name="wrist" type="continuous">
    <parent link="fore"/><child link="hand"/><origin xyz="0.3 0 0" rpy="0 1.5708 0"/>
    <axis xyz="0.6 0 0.8"/><limit effort="3" velocity="10"/><dynamics damping="0.01"/>
  </joint>
</robot>
