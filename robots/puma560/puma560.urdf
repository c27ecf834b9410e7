<?xml version="1.0"?>
<robot name="puma560">
  <link name="base_link">
    <visual><origin xyz="0.0 0.0 0.02" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.2" length="0.04"/></geometry><material name="dark"><color rgba="0.22 0.23 0.26 1"/></material></visual>
    <visual><origin xyz="0.0 0.0 0.29" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.11" length="0.5"/></geometry><material name="cream"><color rgba="0.86 0.83 0.74 1"/></material></visual>
  </link>
  <joint name="joint1" type="revolute"><parent link="base_link"/><child link="link1"/><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><axis xyz="0.0 0.0 1.0"/><limit lower="-12.566" upper="12.566" effort="56" velocity="100"/></joint>
  <link name="link1">
    <inertial><origin xyz="0.0 0.0 0.6718299999999999" rpy="1.5707963267948966 0.0 0.0"/><mass value="0.0"/><inertia ixx="0.0" ixy="0" ixz="0" iyy="0.35" iyz="0" izz="0.0"/></inertial>
    <visual><origin xyz="0.0 0.0 0.6" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.12" length="0.14"/></geometry><material name="dark"><color rgba="0.22 0.23 0.26 1"/></material></visual>
    <visual><origin xyz="0.0 -0.02 0.6718" rpy="1.5707963267948966 0.0 0.0"/><geometry><cylinder radius="0.1" length="0.22"/></geometry><material name="cream"><color rgba="0.86 0.83 0.74 1"/></material></visual>
  </link>
  <joint name="joint2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0.0 0.0 0.6718299999999999" rpy="1.5707963267948966 0.0 0.0"/><axis xyz="0.0 0.0 1.0"/><limit lower="-12.566" upper="12.566" effort="97" velocity="100"/></joint>
  <link name="link2">
    <inertial><origin xyz="0.068 0.006 0.2275" rpy="0.0 0.0 0.0"/><mass value="17.4"/><inertia ixx="0.13" ixy="0" ixz="0" iyy="0.524" iyz="0" izz="0.539"/></inertial>
    <visual><origin xyz="0.0 0.0 0.08" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.11" length="0.12"/></geometry><material name="dark"><color rgba="0.22 0.23 0.26 1"/></material></visual>
    <visual><origin xyz="0.16 0.0 0.11" rpy="0.0 0.0 0.0"/><geometry><box size="0.56 0.16 0.11"/></geometry><material name="cream"><color rgba="0.86 0.83 0.74 1"/></material></visual>
    <visual><origin xyz="0.4318 0.0 0.13" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.085" length="0.13"/></geometry><material name="dark"><color rgba="0.22 0.23 0.26 1"/></material></visual>
  </link>
  <joint name="joint3" type="revolute"><parent link="link2"/><child link="link3"/><origin xyz="0.4318 0.0 0.0" rpy="0.0 0.0 0.0"/><axis xyz="0.0 0.0 1.0"/><limit lower="-12.566" upper="12.566" effort="52" velocity="100"/></joint>
  <link name="link3">
    <inertial><origin xyz="0.0 0.07 0.16415" rpy="-1.5707963267948966 0.0 0.0"/><mass value="4.8"/><inertia ixx="0.066" ixy="0" ixz="0" iyy="0.086" iyz="0" izz="0.0125"/></inertial>
    <visual><origin xyz="0.0203 0.02 0.15" rpy="0.0 0.0 0.0"/><geometry><box size="0.13 0.2 0.12"/></geometry><material name="cream"><color rgba="0.86 0.83 0.74 1"/></material></visual>
    <visual><origin xyz="0.0203 0.25 0.15" rpy="-1.5707963267948966 0.0 0.0"/><geometry><cylinder radius="0.055" length="0.3"/></geometry><material name="cream"><color rgba="0.86 0.83 0.74 1"/></material></visual>
    <visual><origin xyz="0.0203 0.4318 0.15005" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.06"/></geometry><material name="dark"><color rgba="0.22 0.23 0.26 1"/></material></visual>
  </link>
  <joint name="joint4" type="fixed"><parent link="link3"/><child link="link4"/><origin xyz="0.0203 0.0 0.15005" rpy="-1.5707963267948966 0.0 0.0"/></joint>
  <link name="link4">
    <inertial><origin xyz="0.0 1.1634144591899855e-18 0.45080000000000003" rpy="1.5707963267948966 0.0 0.0"/><mass value="0.82"/><inertia ixx="0.0018" ixy="0" ixz="0" iyy="0.0013" iyz="0" izz="0.0018"/></inertial>
  </link>
  <joint name="joint5" type="fixed"><parent link="link4"/><child link="link5"/><origin xyz="0.0 0.0 0.4318" rpy="1.5707963267948966 0.0 0.0"/></joint>
  <link name="link5">
    <inertial><origin xyz="0.0 0.0 0.0" rpy="-1.5707963267948966 0.0 0.0"/><mass value="0.34"/><inertia ixx="0.0003" ixy="0" ixz="0" iyy="0.0004" iyz="0" izz="0.0003"/></inertial>
  </link>
  <joint name="joint6" type="fixed"><parent link="link5"/><child link="link6"/><origin xyz="0.0 0.0 0.0" rpy="-1.5707963267948966 0.0 0.0"/></joint>
  <link name="link6">
    <inertial><origin xyz="0.0 0.0 0.032" rpy="0.0 0.0 0.0"/><mass value="0.09"/><inertia ixx="0.00015" ixy="0" ixz="0" iyy="0.00015" iyz="0" izz="4e-05"/></inertial>
    <visual><origin xyz="0.0 0.0 0.03" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.035" length="0.06"/></geometry><material name="accent"><color rgba="0.85 0.33 0.10 1"/></material></visual>
  </link>
  <joint name="tool_joint" type="fixed"><parent link="link6"/><child link="tool"/><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/></joint>
  <link name="tool">
  </link>
</robot>
