<?xml version="1.0"?>
<robot name="fish">
  <link name="s00">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00145567 0.00198098"/></geometry>
    </visual>
  </link>
  <link name="s01_yaw_link">
  </link>
  <joint name="s01_yaw" type="revolute">
    <parent link="s00"/>
    <child link="s01_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s01">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00183465 0.00253222"/></geometry>
    </visual>
  </link>
  <joint name="s01_pitch" type="revolute">
    <parent link="s01_yaw_link"/>
    <child link="s01"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s02_yaw_link">
  </link>
  <joint name="s02_yaw" type="revolute">
    <parent link="s01"/>
    <child link="s02_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s02">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.002098 0.00291528"/></geometry>
    </visual>
  </link>
  <joint name="s02_pitch" type="revolute">
    <parent link="s02_yaw_link"/>
    <child link="s02"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s03_yaw_link">
  </link>
  <joint name="s03_yaw" type="revolute">
    <parent link="s02"/>
    <child link="s03_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s03">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00228209 0.00318304"/></geometry>
    </visual>
  </link>
  <joint name="s03_pitch" type="revolute">
    <parent link="s03_yaw_link"/>
    <child link="s03"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s04_yaw_link">
  </link>
  <joint name="s04_yaw" type="revolute">
    <parent link="s03"/>
    <child link="s04_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s04">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00240405 0.00336044"/></geometry>
    </visual>
  </link>
  <joint name="s04_pitch" type="revolute">
    <parent link="s04_yaw_link"/>
    <child link="s04"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s05_yaw_link">
  </link>
  <joint name="s05_yaw" type="revolute">
    <parent link="s04"/>
    <child link="s05_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s05">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.0024742 0.00346247"/></geometry>
    </visual>
  </link>
  <joint name="s05_pitch" type="revolute">
    <parent link="s05_yaw_link"/>
    <child link="s05"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s06_yaw_link">
  </link>
  <joint name="s06_yaw" type="revolute">
    <parent link="s05"/>
    <child link="s06_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s06">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00249967 0.00349952"/></geometry>
    </visual>
  </link>
  <joint name="s06_pitch" type="revolute">
    <parent link="s06_yaw_link"/>
    <child link="s06"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s07_yaw_link">
  </link>
  <joint name="s07_yaw" type="revolute">
    <parent link="s06"/>
    <child link="s07_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s07">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.0024859 0.0034795"/></geometry>
    </visual>
  </link>
  <joint name="s07_pitch" type="revolute">
    <parent link="s07_yaw_link"/>
    <child link="s07"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s08_yaw_link">
  </link>
  <joint name="s08_yaw" type="revolute">
    <parent link="s07"/>
    <child link="s08_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s08">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00243728 0.00340876"/></geometry>
    </visual>
  </link>
  <joint name="s08_pitch" type="revolute">
    <parent link="s08_yaw_link"/>
    <child link="s08"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s09_yaw_link">
  </link>
  <joint name="s09_yaw" type="revolute">
    <parent link="s08"/>
    <child link="s09_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s09">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00235748 0.00329269"/></geometry>
    </visual>
  </link>
  <joint name="s09_pitch" type="revolute">
    <parent link="s09_yaw_link"/>
    <child link="s09"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s10_yaw_link">
  </link>
  <joint name="s10_yaw" type="revolute">
    <parent link="s09"/>
    <child link="s10_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s10">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00224968 0.00313589"/></geometry>
    </visual>
  </link>
  <joint name="s10_pitch" type="revolute">
    <parent link="s10_yaw_link"/>
    <child link="s10"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s11_yaw_link">
  </link>
  <joint name="s11_yaw" type="revolute">
    <parent link="s10"/>
    <child link="s11_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s11">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00211662 0.00294235"/></geometry>
    </visual>
  </link>
  <joint name="s11_pitch" type="revolute">
    <parent link="s11_yaw_link"/>
    <child link="s11"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s12_yaw_link">
  </link>
  <joint name="s12_yaw" type="revolute">
    <parent link="s11"/>
    <child link="s12_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s12">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00196065 0.00271549"/></geometry>
    </visual>
  </link>
  <joint name="s12_pitch" type="revolute">
    <parent link="s12_yaw_link"/>
    <child link="s12"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s13_yaw_link">
  </link>
  <joint name="s13_yaw" type="revolute">
    <parent link="s12"/>
    <child link="s13_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s13">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.0017837 0.0024581"/></geometry>
    </visual>
  </link>
  <joint name="s13_pitch" type="revolute">
    <parent link="s13_yaw_link"/>
    <child link="s13"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s14_yaw_link">
  </link>
  <joint name="s14_yaw" type="revolute">
    <parent link="s13"/>
    <child link="s14_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s14">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00158717 0.00217224"/></geometry>
    </visual>
  </link>
  <joint name="s14_pitch" type="revolute">
    <parent link="s14_yaw_link"/>
    <child link="s14"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s15_yaw_link">
  </link>
  <joint name="s15_yaw" type="revolute">
    <parent link="s14"/>
    <child link="s15_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s15">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00137171 0.00185885"/></geometry>
    </visual>
  </link>
  <joint name="s15_pitch" type="revolute">
    <parent link="s15_yaw_link"/>
    <child link="s15"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s16_yaw_link">
  </link>
  <joint name="s16_yaw" type="revolute">
    <parent link="s15"/>
    <child link="s16_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s16">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.00113666 0.00151696"/></geometry>
    </visual>
  </link>
  <joint name="s16_pitch" type="revolute">
    <parent link="s16_yaw_link"/>
    <child link="s16"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s17_yaw_link">
  </link>
  <joint name="s17_yaw" type="revolute">
    <parent link="s16"/>
    <child link="s17_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s17">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.000878426 0.00114135"/></geometry>
    </visual>
  </link>
  <joint name="s17_pitch" type="revolute">
    <parent link="s17_yaw_link"/>
    <child link="s17"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s18_yaw_link">
  </link>
  <joint name="s18_yaw" type="revolute">
    <parent link="s17"/>
    <child link="s18_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s18">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.000583776 0.000712765"/></geometry>
    </visual>
  </link>
  <joint name="s18_pitch" type="revolute">
    <parent link="s18_yaw_link"/>
    <child link="s18"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s19_yaw_link">
  </link>
  <joint name="s19_yaw" type="revolute">
    <parent link="s18"/>
    <child link="s19_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s19">
    <visual>
      <origin xyz="-0.0009 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00135 0.0003 0.0003"/></geometry>
    </visual>
  </link>
  <joint name="s19_pitch" type="revolute">
    <parent link="s19_yaw_link"/>
    <child link="s19"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
  <link name="s20_yaw_link">
  </link>
  <joint name="s20_yaw" type="revolute">
    <parent link="s19"/>
    <child link="s20_yaw_link"/>
    <origin xyz="-0.0018 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="s20">
    <visual>
      <origin xyz="-0.0028 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.003 0.00025 0.0032"/></geometry>
    </visual>
  </link>
  <joint name="s20_pitch" type="revolute">
    <parent link="s20_yaw_link"/>
    <child link="s20"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 1 0"/>
    <limit lower="-0.05" upper="0.05" effort="1" velocity="1"/>
  </joint>
</robot>
