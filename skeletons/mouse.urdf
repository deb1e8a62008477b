<?xml version="1.0"?>
<robot name="mouse">
  <link name="head">
    <visual>
      <origin xyz="0.004 0 0.001" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.017 0.0095 0.0085"/></geometry>
    </visual>
    <visual>
      <origin xyz="-0.004 0.006 0.007" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.003 0.0035 0.004"/></geometry>
    </visual>
    <visual>
      <origin xyz="-0.004 -0.006 0.007" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.003 0.0035 0.004"/></geometry>
    </visual>
  </link>
  <link name="neck_yaw_link">
  </link>
  <joint name="neck_yaw" type="revolute">
    <parent link="head"/>
    <child link="neck_yaw_link"/>
    <origin xyz="-0.018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6" upper="0.6" effort="1" velocity="1"/>
  </joint>
  <link name="neck">
    <visual>
      <origin xyz="-0.013 0 0.001" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.019 0.0125 0.0105"/></geometry>
    </visual>
  </link>
  <joint name="neck_pitch" type="revolute">
    <parent link="neck_yaw_link"/>
    <child link="neck"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="back_yaw_link">
  </link>
  <joint name="back_yaw" type="revolute">
    <parent link="neck"/>
    <child link="back_yaw_link"/>
    <origin xyz="-0.028 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6" upper="0.6" effort="1" velocity="1"/>
  </joint>
  <link name="back">
    <visual>
      <origin xyz="-0.014 0 0.002" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.02 0.0165 0.0135"/></geometry>
    </visual>
  </link>
  <joint name="back_pitch" type="revolute">
    <parent link="back_yaw_link"/>
    <child link="back"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="hip_yaw_link">
  </link>
  <joint name="hip_yaw" type="revolute">
    <parent link="back"/>
    <child link="hip_yaw_link"/>
    <origin xyz="-0.028 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6" upper="0.6" effort="1" velocity="1"/>
  </joint>
  <link name="hip">
    <visual>
      <origin xyz="-0.009 0 0.001" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.017 0.016 0.0125"/></geometry>
    </visual>
  </link>
  <joint name="hip_pitch" type="revolute">
    <parent link="hip_yaw_link"/>
    <child link="hip"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="tail_base_yaw_link">
  </link>
  <joint name="tail_base_yaw" type="revolute">
    <parent link="hip"/>
    <child link="tail_base_yaw_link"/>
    <origin xyz="-0.018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.6" upper="0.6" effort="1" velocity="1"/>
  </joint>
  <link name="tail_base">
    <visual>
      <origin xyz="-0.04 0 -0.004" rpy="0 -0.12 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.042 0.0025 0.0025"/></geometry>
    </visual>
  </link>
  <joint name="tail_base_pitch" type="revolute">
    <parent link="tail_base_yaw_link"/>
    <child link="tail_base"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
</robot>
