<?xml version="1.0"?>
<!--
 Universal Robots UR5e, built from UR's published "DH parameters for calculations
 of kinematics and dynamics" (standard DH: d1 = 0.1625, a2 = -0.425, a3 = -0.3922,
 d4 = 0.1333, d5 = 0.0997, d6 = 0.0996 m; link masses 3.761, 8.058, 2.846, 1.37, 1.3,
 0.365 kg; centres of mass as published, in DH frames). Link i's URDF frame is DH
 frame i-1 turned by q_i, so each joint origin is the previous DH row
 Tz(d) Tx(a) Rx(alpha) and each inertial origin is the published COM moved into
 that frame. UR publishes no inertia tensors: they are uniform cylinders along each
 link (as ROS's ur_description does), radius 60/60/50/45/45/45 mm. Drive data
 (gear ratio 101, rotor inertia, torque constant) are typical values for UR's joint
 sizes, not published figures. Units: m, kg, kg m^2, rad, rad/s, N m.
-->
<robot name="ur5e">
  <link name="world"/>
  <joint name="world_joint" type="fixed"><parent link="world"/><child link="base_link"/><origin xyz="0 0 0" rpy="0 0 0"/></joint>
  <link name="base_link"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="4.0"/><inertia ixx="0.00443" ixy="0" ixz="0" iyy="0.00443" iyz="0" izz="0.0072"/></inertial></link>
  <joint name="shoulder_pan_joint" type="revolute"><parent link="base_link"/><child link="shoulder_link"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-6.2832" upper="6.2832" effort="150" velocity="3.1416"/></joint>
  <link name="shoulder_link"><inertial><origin xyz="0 -0.00193 0.13689" rpy="1.5708 0 0"/><mass value="3.761"/><inertia ixx="0.0116611" ixy="0" ixz="0" iyy="0.0067698" iyz="-2.99503e-19" izz="0.0116611"/></inertial></link>
  <joint name="shoulder_lift_joint" type="revolute"><parent link="shoulder_link"/><child link="upper_arm_link"/><origin xyz="0 0 0.1625" rpy="1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="-6.2832" upper="6.2832" effort="150" velocity="3.1416"/></joint>
  <link name="upper_arm_link"><inertial><origin xyz="-0.2125 0 0.11336" rpy="0 0 0"/><mass value="8.058"/><inertia ixx="0.0145044" ixy="0" ixz="0" iyy="0.128542" iyz="0" izz="0.128542"/></inertial></link>
  <joint name="elbow_joint" type="revolute"><parent link="upper_arm_link"/><child link="forearm_link"/><origin xyz="-0.425 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-6.2832" upper="6.2832" effort="150" velocity="3.1416"/></joint>
  <link name="forearm_link"><inertial><origin xyz="-0.2422 0 0.0265" rpy="0 0 0"/><mass value="2.846"/><inertia ixx="0.0035575" ixy="0" ixz="0" iyy="0.0382599" iyz="0" izz="0.0382599"/></inertial></link>
  <joint name="wrist_1_joint" type="revolute"><parent link="forearm_link"/><child link="wrist_1_link"/><origin xyz="-0.3922 0 0" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-6.2832" upper="6.2832" effort="28" velocity="3.1416"/></joint>
  <link name="wrist_1_link"><inertial><origin xyz="0 -0.01634 0.1315" rpy="1.5708 0 0"/><mass value="1.37"/><inertia ixx="0.00272218" ixy="0" ixz="0" iyy="0.00138713" iyz="-8.17484e-20" izz="0.00272218"/></inertial></link>
  <joint name="wrist_2_joint" type="revolute"><parent link="wrist_1_link"/><child link="wrist_2_link"/><origin xyz="0 0 0.1333" rpy="1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="-6.2832" upper="6.2832" effort="28" velocity="3.1416"/></joint>
  <link name="wrist_2_link"><inertial><origin xyz="0 0.01634 0.0979" rpy="-1.5708 0 0"/><mass value="1.3"/><inertia ixx="0.00173497" ixy="0" ixz="0" iyy="0.00131625" iyz="2.56391e-20" izz="0.00173497"/></inertial></link>
  <joint name="wrist_3_joint" type="revolute"><parent link="wrist_2_link"/><child link="wrist_3_link"/><origin xyz="0 0 0.0997" rpy="-1.5708 0 0"/><axis xyz="0 0 1"/><limit lower="-6.2832" upper="6.2832" effort="28" velocity="3.1416"/></joint>
  <link name="wrist_3_link"><inertial><origin xyz="0 0 0.098441" rpy="0 0 0"/><mass value="0.365"/><inertia ixx="0.000486519" ixy="0" ixz="0" iyy="0.000486519" iyz="0" izz="0.000369562"/></inertial></link>
  <joint name="flange_joint" type="fixed"><parent link="wrist_3_link"/><child link="flange"/><origin xyz="0 0 0.0996" rpy="0 0 0"/></joint>
  <link name="flange"/>
  <arcollide>
    <drive joint="shoulder_pan_joint" gear_ratio="101" rotor_inertia="3e-05" torque_constant="0.125"/>
    <drive joint="shoulder_lift_joint" gear_ratio="101" rotor_inertia="3e-05" torque_constant="0.125"/>
    <drive joint="elbow_joint" gear_ratio="101" rotor_inertia="3e-05" torque_constant="0.125"/>
    <drive joint="wrist_1_joint" gear_ratio="101" rotor_inertia="1e-05" torque_constant="0.092"/>
    <drive joint="wrist_2_joint" gear_ratio="101" rotor_inertia="1e-05" torque_constant="0.092"/>
    <drive joint="wrist_3_joint" gear_ratio="101" rotor_inertia="1e-05" torque_constant="0.092"/>
  </arcollide>
</robot>
