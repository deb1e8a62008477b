<?xml version="1.0"?>
<robot name="hand">
  <link name="palm">
    <visual>
      <origin xyz="-0.003 0.008 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.047 0.052 0.0145"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 -0.04 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.033 0.026 0.014"/></geometry>
    </visual>
  </link>
  <link name="wrist_radial">
  </link>
  <joint name="wrist_radial_fixed" type="fixed">
    <parent link="palm"/>
    <child link="wrist_radial"/>
    <origin xyz="0.022 -0.046 0" rpy="0 0 0"/>
  </joint>
  <link name="wrist_ulnar">
  </link>
  <joint name="wrist_ulnar_fixed" type="fixed">
    <parent link="palm"/>
    <child link="wrist_ulnar"/>
    <origin xyz="-0.022 -0.046 0" rpy="0 0 0"/>
  </joint>
  <link name="index_mcp_abd_link">
  </link>
  <joint name="index_mcp_abd" type="revolute">
    <parent link="palm"/>
    <child link="index_mcp_abd_link"/>
    <origin xyz="0.024 0.045 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="index_mcp">
    <visual>
      <origin xyz="0 0.02 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.009 0.0248 0.0081"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00945 0.00945 0.009"/></geometry>
    </visual>
  </link>
  <joint name="index_mcp_flex" type="revolute">
    <parent link="index_mcp_abd_link"/>
    <child link="index_mcp"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.35" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <link name="index_pip">
    <visual>
      <origin xyz="0 0.012 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00828 0.01488 0.007452"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.008694 0.008694 0.00828"/></geometry>
    </visual>
  </link>
  <joint name="index_pip_flex" type="revolute">
    <parent link="index_mcp"/>
    <child link="index_pip"/>
    <origin xyz="0 0.04 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.9" effort="1" velocity="1"/>
  </joint>
  <link name="index_dip">
    <visual>
      <origin xyz="0 0.0085 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00765 0.01054 0.006885"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0080325 0.0080325 0.00765"/></geometry>
    </visual>
  </link>
  <joint name="index_dip_flex" type="revolute">
    <parent link="index_pip"/>
    <child link="index_dip"/>
    <origin xyz="0 0.024 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.27" effort="1" velocity="1"/>
    <mimic joint="index_pip_flex" multiplier="0.666667" offset="0"/>
  </joint>
  <link name="index_tip">
  </link>
  <joint name="index_tip_fixed" type="fixed">
    <parent link="index_dip"/>
    <child link="index_tip"/>
    <origin xyz="0 0.02 0" rpy="0 0 0"/>
  </joint>
  <link name="middle_mcp_abd_link">
  </link>
  <joint name="middle_mcp_abd" type="revolute">
    <parent link="palm"/>
    <child link="middle_mcp_abd_link"/>
    <origin xyz="0.004 0.048 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="middle_mcp">
    <visual>
      <origin xyz="0 0.022 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0092 0.02728 0.00828"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00966 0.00966 0.0092"/></geometry>
    </visual>
  </link>
  <joint name="middle_mcp_flex" type="revolute">
    <parent link="middle_mcp_abd_link"/>
    <child link="middle_mcp"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.35" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <link name="middle_pip">
    <visual>
      <origin xyz="0 0.014 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.008464 0.01736 0.0076176"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0088872 0.0088872 0.008464"/></geometry>
    </visual>
  </link>
  <joint name="middle_pip_flex" type="revolute">
    <parent link="middle_mcp"/>
    <child link="middle_pip"/>
    <origin xyz="0 0.044 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.9" effort="1" velocity="1"/>
  </joint>
  <link name="middle_dip">
    <visual>
      <origin xyz="0 0.008925 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00782 0.011067 0.007038"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.008211 0.008211 0.00782"/></geometry>
    </visual>
  </link>
  <joint name="middle_dip_flex" type="revolute">
    <parent link="middle_pip"/>
    <child link="middle_dip"/>
    <origin xyz="0 0.028 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.27" effort="1" velocity="1"/>
    <mimic joint="middle_pip_flex" multiplier="0.666667" offset="0"/>
  </joint>
  <link name="middle_tip">
  </link>
  <joint name="middle_tip_fixed" type="fixed">
    <parent link="middle_dip"/>
    <child link="middle_tip"/>
    <origin xyz="0 0.021 0" rpy="0 0 0"/>
  </joint>
  <link name="ring_mcp_abd_link">
  </link>
  <joint name="ring_mcp_abd" type="revolute">
    <parent link="palm"/>
    <child link="ring_mcp_abd_link"/>
    <origin xyz="-0.015 0.045 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="ring_mcp">
    <visual>
      <origin xyz="0 0.0205 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0086 0.02542 0.00774"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00903 0.00903 0.0086"/></geometry>
    </visual>
  </link>
  <joint name="ring_mcp_flex" type="revolute">
    <parent link="ring_mcp_abd_link"/>
    <child link="ring_mcp"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.35" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <link name="ring_pip">
    <visual>
      <origin xyz="0 0.0135 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.007912 0.01674 0.0071208"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0083076 0.0083076 0.007912"/></geometry>
    </visual>
  </link>
  <joint name="ring_pip_flex" type="revolute">
    <parent link="ring_mcp"/>
    <child link="ring_pip"/>
    <origin xyz="0 0.041 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.9" effort="1" velocity="1"/>
  </joint>
  <link name="ring_dip">
    <visual>
      <origin xyz="0 0.008925 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00731 0.011067 0.006579"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0076755 0.0076755 0.00731"/></geometry>
    </visual>
  </link>
  <joint name="ring_dip_flex" type="revolute">
    <parent link="ring_pip"/>
    <child link="ring_dip"/>
    <origin xyz="0 0.027 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.27" effort="1" velocity="1"/>
    <mimic joint="ring_pip_flex" multiplier="0.666667" offset="0"/>
  </joint>
  <link name="ring_tip">
  </link>
  <joint name="ring_tip_fixed" type="fixed">
    <parent link="ring_dip"/>
    <child link="ring_tip"/>
    <origin xyz="0 0.021 0" rpy="0 0 0"/>
  </joint>
  <link name="pinky_mcp_abd_link">
  </link>
  <joint name="pinky_mcp_abd" type="revolute">
    <parent link="palm"/>
    <child link="pinky_mcp_abd_link"/>
    <origin xyz="-0.032 0.038 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.35" upper="0.35" effort="1" velocity="1"/>
  </joint>
  <link name="pinky_mcp">
    <visual>
      <origin xyz="0 0.016 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0078 0.01984 0.00702"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00819 0.00819 0.0078"/></geometry>
    </visual>
  </link>
  <joint name="pinky_mcp_flex" type="revolute">
    <parent link="pinky_mcp_abd_link"/>
    <child link="pinky_mcp"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.35" upper="1.6" effort="1" velocity="1"/>
  </joint>
  <link name="pinky_pip">
    <visual>
      <origin xyz="0 0.0095 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.007176 0.01178 0.0064584"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0075348 0.0075348 0.007176"/></geometry>
    </visual>
  </link>
  <joint name="pinky_pip_flex" type="revolute">
    <parent link="pinky_mcp"/>
    <child link="pinky_pip"/>
    <origin xyz="0 0.032 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.9" effort="1" velocity="1"/>
  </joint>
  <link name="pinky_dip">
    <visual>
      <origin xyz="0 0.008075 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00663 0.010013 0.005967"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0069615 0.0069615 0.00663"/></geometry>
    </visual>
  </link>
  <joint name="pinky_dip_flex" type="revolute">
    <parent link="pinky_pip"/>
    <child link="pinky_dip"/>
    <origin xyz="0 0.019 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="0" upper="1.27" effort="1" velocity="1"/>
    <mimic joint="pinky_pip_flex" multiplier="0.666667" offset="0"/>
  </joint>
  <link name="pinky_tip">
  </link>
  <joint name="pinky_tip_fixed" type="fixed">
    <parent link="pinky_dip"/>
    <child link="pinky_tip"/>
    <origin xyz="0 0.019 0" rpy="0 0 0"/>
  </joint>
  <link name="thumb_cmc_abd_link">
  </link>
  <joint name="thumb_cmc_abd" type="revolute">
    <parent link="palm"/>
    <child link="thumb_cmc_abd_link"/>
    <origin xyz="0.026 -0.026 -0.006" rpy="0 -0.5 -0.75"/>
    <axis xyz="0 0 1"/>
    <limit lower="-0.5" upper="0.5" effort="1" velocity="1"/>
  </joint>
  <link name="thumb_cmc">
    <visual>
      <origin xyz="0 0.02 0.002" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.013 0.024 0.011"/></geometry>
    </visual>
  </link>
  <joint name="thumb_cmc_flex" type="revolute">
    <parent link="thumb_cmc_abd_link"/>
    <child link="thumb_cmc"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.3" upper="0.9" effort="1" velocity="1"/>
  </joint>
  <link name="thumb_mcp">
    <visual>
      <origin xyz="0 0.016 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0095 0.01984 0.00855"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.009975 0.009975 0.0095"/></geometry>
    </visual>
  </link>
  <joint name="thumb_mcp_flex" type="revolute">
    <parent link="thumb_cmc"/>
    <child link="thumb_mcp"/>
    <origin xyz="0 0.04 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.2" upper="1" effort="1" velocity="1"/>
  </joint>
  <link name="thumb_ip">
    <visual>
      <origin xyz="0 0.011475 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.0088 0.014229 0.00792"/></geometry>
    </visual>
    <visual>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <geometry><mesh filename="meshes/ellipsoid.obj" scale="0.00924 0.00924 0.0088"/></geometry>
    </visual>
  </link>
  <joint name="thumb_ip_flex" type="revolute">
    <parent link="thumb_mcp"/>
    <child link="thumb_ip"/>
    <origin xyz="0 0.032 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-0.2" upper="1.4" effort="1" velocity="1"/>
  </joint>
  <link name="thumb_tip">
  </link>
  <joint name="thumb_tip_fixed" type="fixed">
    <parent link="thumb_ip"/>
    <child link="thumb_tip"/>
    <origin xyz="0 0.027 0" rpy="0 0 0"/>
  </joint>
</robot>
