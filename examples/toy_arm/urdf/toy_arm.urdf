<?xml version="1.0"?>
<robot name="gripper_arm">
  <link name="base">
    <visual><geometry><mesh filename="package://toy_arm/meshes/base.stl"/></geometry></visual>
  </link>
  <link name="upper">
    <visual><origin xyz="0 0 0.1"/><geometry><mesh filename="package://toy_arm/meshes/upper.obj"/></geometry></visual>
  </link>
  <link name="fore">
    <visual><origin xyz="0 0 0.08"/><geometry><mesh filename="package://toy_arm/meshes/fore.dae"/></geometry></visual>
  </link>
  <link name="slider"><visual><geometry><box size="0.04 0.04 0.02"/></geometry></visual></link>
  <link name="wrist"><visual><geometry><sphere radius="0.02"/></geometry></visual></link>
  <link name="finger_l"><visual><origin xyz="0 0 0.02"/>
    <geometry><cylinder radius="0.005" length="0.04"/></geometry></visual></link>
  <link name="finger_r"><visual><origin xyz="0 0 0.02"/>
    <geometry><cylinder radius="0.005" length="0.04"/></geometry></visual></link>
  <link name="tool"/>
  <joint name="shoulder" type="revolute">
    <parent link="base"/><child link="upper"/>
    <origin xyz="0 0 0.05" rpy="0.1 -0.2 0.3"/><axis xyz="0 1 0"/>
    <limit lower="-1.5" upper="1.5" effort="1" velocity="1"/>
  </joint>
  <joint name="elbow" type="continuous">
    <parent link="upper"/><child link="fore"/>
    <origin xyz="0.01 0 0.2" rpy="0 0.4 0"/><axis xyz="1 1 0"/>
  </joint>
  <joint name="extend" type="prismatic">
    <parent link="fore"/><child link="slider"/>
    <origin xyz="0 0 0.16"/><axis xyz="0 0 1"/>
    <limit lower="0" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <joint name="wrist_fixed" type="fixed">
    <parent link="slider"/><child link="wrist"/><origin xyz="0 0.01 0.03" rpy="0.3 0 0"/>
  </joint>
  <joint name="grip" type="revolute">
    <parent link="wrist"/><child link="finger_l"/>
    <origin xyz="0.015 0 0.02"/><axis xyz="0 1 0"/>
    <limit lower="0" upper="0.6" effort="1" velocity="1"/>
  </joint>
  <joint name="grip_mirror" type="revolute">
    <parent link="wrist"/><child link="finger_r"/>
    <origin xyz="-0.015 0 0.02"/><axis xyz="0 1 0"/>
    <limit lower="-0.6" upper="0" effort="1" velocity="1"/>
    <mimic joint="grip" multiplier="-1" offset="0"/>
  </joint>
  <joint name="tool_fixed" type="fixed">
    <parent link="finger_l"/><child link="tool"/><origin xyz="0 0 0.04"/>
  </joint>
</robot>
