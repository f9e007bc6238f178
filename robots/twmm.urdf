<?xml version="1.0"?>
<robot name="twmm">
<material name="wheel"><color rgba="0.15 0.15 0.15 1"/></material>
<material name="body"><color rgba="0.2 0.4 0.8 1"/></material>
<material name="arm"><color rgba="0.9 0.55 0.1 1"/></material>
<material name="tip"><color rgba="0.8 0.1 0.1 1"/></material>
<link name="world"/>
<link name="cart"/>
<link name="axle"/>
<link name="wheel_link"><inertial><origin xyz="0 0 0" rpy="0 0 0"/><mass value="8.5"/><inertia ixx="0.085" ixy="0" ixz="0" iyy="0.17" iyz="0" izz="0.085"/></inertial><visual><origin xyz="0 0 0" rpy="1.5707963267949 0 0"/><geometry><cylinder radius="0.2" length="0.06"/></geometry><material name="wheel"/></visual><visual><origin xyz="0 0 0" rpy="0 0 0"/><geometry><box size="0.02 0.064 0.36"/></geometry><material name="tip"/></visual></link>
<link name="body_link"><inertial><origin xyz="0 0 0.125" rpy="0 0 0"/><mass value="13"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial><visual><origin xyz="0 0 0.0625" rpy="0 0 0"/><geometry><box size="0.0625 0.16 0.125"/></geometry><material name="body"/></visual></link>
<link name="link1"><inertial><origin xyz="0 0 0.2" rpy="0 0 0"/><mass value="1.06"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial><visual><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.02" length="0.2"/></geometry><material name="arm"/></visual><visual><origin xyz="0 0 0.2" rpy="0 0 0"/><geometry><sphere radius="0.032"/></geometry><material name="tip"/></visual></link>
<link name="link2"><inertial><origin xyz="0 0 0.2" rpy="0 0 0"/><mass value="0.84"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial><visual><origin xyz="0 0 0.1" rpy="0 0 0"/><geometry><cylinder radius="0.017" length="0.2"/></geometry><material name="arm"/></visual><visual><origin xyz="0 0 0.2" rpy="0 0 0"/><geometry><sphere radius="0.0272"/></geometry><material name="tip"/></visual></link>
<link name="link3"><inertial><origin xyz="0 0 0.18" rpy="0 0 0"/><mass value="0.5"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial><visual><origin xyz="0 0 0.09" rpy="0 0 0"/><geometry><cylinder radius="0.014" length="0.18"/></geometry><material name="arm"/></visual><visual><origin xyz="0 0 0.18" rpy="0 0 0"/><geometry><sphere radius="0.0224"/></geometry><material name="tip"/></visual></link>
<joint name="base_x" type="prismatic"><parent link="world"/><child link="cart"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="1 0 0"/><limit lower="-1000.0" upper="1000.0" effort="1e6" velocity="1e6"/></joint>
<joint name="base_z" type="prismatic"><parent link="cart"/><child link="axle"/><origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-1000.0" upper="1000.0" effort="1e6" velocity="1e6"/></joint>
<joint name="wheel" type="revolute"><parent link="axle"/><child link="wheel_link"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1000.0" upper="1000.0" effort="1e6" velocity="1e6"/></joint>
<joint name="body" type="revolute"><parent link="axle"/><child link="body_link"/><origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1000.0" upper="1000.0" effort="1e6" velocity="1e6"/></joint>
<joint name="arm1" type="revolute"><parent link="body_link"/><child link="link1"/><origin xyz="0 0 0.125" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1000.0" upper="1000.0" effort="1e6" velocity="1e6"/></joint>
<joint name="arm2" type="revolute"><parent link="link1"/><child link="link2"/><origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1000.0" upper="1000.0" effort="1e6" velocity="1e6"/></joint>
<joint name="arm3" type="revolute"><parent link="link2"/><child link="link3"/><origin xyz="0 0 0.2" rpy="0 0 0"/><axis xyz="0 1 0"/><limit lower="-1000.0" upper="1000.0" effort="1e6" velocity="1e6"/></joint>
<joint name="tool" type="fixed"><parent link="link3"/><child link="tool_link"/><origin xyz="0 0 0.18" rpy="0 0 0"/></joint>
<link name="tool_link"/>
</robot>
