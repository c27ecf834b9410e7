<?xml version="1.0"?>
<robot name="planar_rr">
  <link name="base_link">
    <visual><origin xyz="0.0 0.0 -1.17" rpy="0.0 0.0 0.0"/><geometry><box size="0.3 0.3 0.06"/></geometry><material name="dark"><color rgba="0.22 0.23 0.26 1"/></material></visual>
    <visual><origin xyz="0.0 0.12 -0.6" rpy="0.0 0.0 0.0"/><geometry><cylinder radius="0.05" length="1.1"/></geometry><material name="steel"><color rgba="0.55 0.58 0.62 1"/></material></visual>
    <visual><origin xyz="0.0 0.06 0.0" rpy="1.5707963267948966 0.0 0.0"/><geometry><cylinder radius="0.09" length="0.08"/></geometry><material name="dark"><color rgba="0.22 0.23 0.26 1"/></material></visual>
  </link>
  <joint name="joint1" type="revolute"><parent link="base_link"/><child link="link1"/><origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/><axis xyz="0.0 -1.0 0.0"/><limit lower="-12.566" upper="12.566" effort="1000" velocity="100"/></joint>
  <link name="link1">
    <inertial><origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/><mass value="0.5"/><inertia ixx="0.0" ixy="0" ixz="0" iyy="0.0" iyz="0" izz="0.0"/></inertial>
    <visual><origin xyz="0.5 0.0 0.0" rpy="0.0 1.5707963267948966 0.0"/><geometry><cylinder radius="0.035" length="1.0"/></geometry><material name="cream"><color rgba="0.86 0.83 0.74 1"/></material></visual>
    <visual><origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.08"/></geometry><material name="accent"><color rgba="0.85 0.33 0.10 1"/></material></visual>
  </link>
  <joint name="joint2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="1.0 0.0 0.0" rpy="0.0 0.0 0.0"/><axis xyz="0.0 -1.0 0.0"/><limit lower="-12.566" upper="12.566" effort="1000" velocity="100"/></joint>
  <link name="link2">
    <inertial><origin xyz="0.85 0.0 0.0" rpy="0.0 0.0 0.0"/><mass value="1.5"/><inertia ixx="0.0" ixy="0" ixz="0" iyy="0.0" iyz="0" izz="0.0"/></inertial>
    <visual><origin xyz="0.425 0.0 0.0" rpy="0.0 1.5707963267948966 0.0"/><geometry><cylinder radius="0.03" length="0.85"/></geometry><material name="cream"><color rgba="0.86 0.83 0.74 1"/></material></visual>
    <visual><origin xyz="0.85 0.0 0.0" rpy="0.0 0.0 0.0"/><geometry><sphere radius="0.1"/></geometry><material name="accent"><color rgba="0.85 0.33 0.10 1"/></material></visual>
  </link>
  <joint name="tool_joint" type="fixed"><parent link="link2"/><child link="tool"/><origin xyz="0.85 0.0 0.0" rpy="0.0 0.0 0.0"/></joint>
  <link name="tool">
  </link>
</robot>
