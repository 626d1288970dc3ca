<?xml version='1.0' encoding='UTF-8'?>
<robot name="dual_baxter">
  <link name="world"/>
  <link name="a_base">
    <visual name="a_base_plate">
      <geometry>
        <cylinder radius="0.07" length="0.02"/>
      </geometry>
      <origin xyz="0.0 0.0 -0.01" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
  </link>
  <link name="a_link1">
    <visual name="a_link1_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
    <visual name="a_link1_d">
      <geometry>
        <cylinder radius="0.022" length="0.27"/>
      </geometry>
      <origin xyz="0.0 0.0 0.135" rpy="0.0 -0.0 0.0"/>
      <material name="a_colour"/>
    </visual>
    <visual name="a_link1_a">
      <geometry>
        <cylinder radius="0.022" length="0.069"/>
      </geometry>
      <origin xyz="0.0345 0.0 0.27" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="a_colour"/>
    </visual>
  </link>
  <link name="a_link2">
    <visual name="a_link2_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
  </link>
  <link name="a_link3">
    <visual name="a_link3_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
    <visual name="a_link3_d">
      <geometry>
        <cylinder radius="0.022" length="0.364"/>
      </geometry>
      <origin xyz="0.0 0.0 0.182" rpy="0.0 -0.0 0.0"/>
      <material name="a_colour"/>
    </visual>
    <visual name="a_link3_a">
      <geometry>
        <cylinder radius="0.022" length="0.069"/>
      </geometry>
      <origin xyz="0.0345 0.0 0.364" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="a_colour"/>
    </visual>
  </link>
  <link name="a_link4">
    <visual name="a_link4_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
  </link>
  <link name="a_link5">
    <visual name="a_link5_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
    <visual name="a_link5_d">
      <geometry>
        <cylinder radius="0.022" length="0.374"/>
      </geometry>
      <origin xyz="0.0 0.0 0.187" rpy="0.0 -0.0 0.0"/>
      <material name="a_colour"/>
    </visual>
    <visual name="a_link5_a">
      <geometry>
        <cylinder radius="0.022" length="0.01"/>
      </geometry>
      <origin xyz="0.005 0.0 0.374" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="a_colour"/>
    </visual>
  </link>
  <link name="a_link6">
    <visual name="a_link6_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
  </link>
  <link name="a_link7">
    <visual name="a_link7_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
    <visual name="a_link7_d">
      <geometry>
        <cylinder radius="0.022" length="0.28"/>
      </geometry>
      <origin xyz="0.0 0.0 0.14" rpy="0.0 -0.0 0.0"/>
      <material name="a_colour"/>
    </visual>
  </link>
  <link name="a_ee">
    <visual name="a_ee_tip">
      <geometry>
        <sphere radius="0.025"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="a_colour"/>
    </visual>
  </link>
  <link name="b_base">
    <visual name="b_base_plate">
      <geometry>
        <cylinder radius="0.07" length="0.02"/>
      </geometry>
      <origin xyz="0.0 0.0 -0.01" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
  </link>
  <link name="b_link1">
    <visual name="b_link1_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
    <visual name="b_link1_d">
      <geometry>
        <cylinder radius="0.022" length="0.27"/>
      </geometry>
      <origin xyz="0.0 0.0 0.135" rpy="0.0 -0.0 0.0"/>
      <material name="b_colour"/>
    </visual>
    <visual name="b_link1_a">
      <geometry>
        <cylinder radius="0.022" length="0.069"/>
      </geometry>
      <origin xyz="0.0345 0.0 0.27" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="b_colour"/>
    </visual>
  </link>
  <link name="b_link2">
    <visual name="b_link2_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
  </link>
  <link name="b_link3">
    <visual name="b_link3_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
    <visual name="b_link3_d">
      <geometry>
        <cylinder radius="0.022" length="0.364"/>
      </geometry>
      <origin xyz="0.0 0.0 0.182" rpy="0.0 -0.0 0.0"/>
      <material name="b_colour"/>
    </visual>
    <visual name="b_link3_a">
      <geometry>
        <cylinder radius="0.022" length="0.069"/>
      </geometry>
      <origin xyz="0.0345 0.0 0.364" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="b_colour"/>
    </visual>
  </link>
  <link name="b_link4">
    <visual name="b_link4_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
  </link>
  <link name="b_link5">
    <visual name="b_link5_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
    <visual name="b_link5_d">
      <geometry>
        <cylinder radius="0.022" length="0.374"/>
      </geometry>
      <origin xyz="0.0 0.0 0.187" rpy="0.0 -0.0 0.0"/>
      <material name="b_colour"/>
    </visual>
    <visual name="b_link5_a">
      <geometry>
        <cylinder radius="0.022" length="0.01"/>
      </geometry>
      <origin xyz="0.005 0.0 0.374" rpy="-0.0 1.5707963267948966 0.0"/>
      <material name="b_colour"/>
    </visual>
  </link>
  <link name="b_link6">
    <visual name="b_link6_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
  </link>
  <link name="b_link7">
    <visual name="b_link7_joint">
      <geometry>
        <sphere radius="0.035"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="joint"/>
    </visual>
    <visual name="b_link7_d">
      <geometry>
        <cylinder radius="0.022" length="0.28"/>
      </geometry>
      <origin xyz="0.0 0.0 0.14" rpy="0.0 -0.0 0.0"/>
      <material name="b_colour"/>
    </visual>
  </link>
  <link name="b_ee">
    <visual name="b_ee_tip">
      <geometry>
        <sphere radius="0.025"/>
      </geometry>
      <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
      <material name="b_colour"/>
    </visual>
  </link>
  <joint name="a_base_joint" type="fixed">
    <parent link="world"/>
    <child link="a_base"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="a_joint1" type="revolute">
    <parent link="a_base"/>
    <child link="a_link1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="50.0" velocity="1.5" lower="-1.70167993878" upper="1.70167993878"/>
  </joint>
  <joint name="a_joint2" type="revolute">
    <parent link="a_link1"/>
    <child link="a_link2"/>
    <origin xyz="0.069 0.0 0.27" rpy="-1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="50.0" velocity="1.5" lower="-0.5762036732051032" upper="2.6177963267948963"/>
  </joint>
  <joint name="a_joint3" type="revolute">
    <parent link="a_link2"/>
    <child link="a_link3"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="50.0" velocity="1.5" lower="-3.05417993878" upper="3.05417993878"/>
  </joint>
  <joint name="a_joint4" type="revolute">
    <parent link="a_link3"/>
    <child link="a_link4"/>
    <origin xyz="0.069 0.0 0.364" rpy="-1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="50.0" velocity="1.5" lower="-0.05" upper="2.618"/>
  </joint>
  <joint name="a_joint5" type="revolute">
    <parent link="a_link4"/>
    <child link="a_link5"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="15.0" velocity="4.0" lower="-3.059" upper="3.059"/>
  </joint>
  <joint name="a_joint6" type="revolute">
    <parent link="a_link5"/>
    <child link="a_link6"/>
    <origin xyz="0.01 0.0 0.374" rpy="-1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="15.0" velocity="4.0" lower="-1.57079632679" upper="2.094"/>
  </joint>
  <joint name="a_joint7" type="revolute">
    <parent link="a_link6"/>
    <child link="a_link7"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="15.0" velocity="4.0" lower="-3.059" upper="3.059"/>
  </joint>
  <joint name="a_ee_joint" type="fixed">
    <parent link="a_link7"/>
    <child link="a_ee"/>
    <origin xyz="0.0 0.0 0.28" rpy="0.0 -0.0 0.0"/>
  </joint>
  <joint name="b_base_joint" type="fixed">
    <parent link="world"/>
    <child link="b_base"/>
    <origin xyz="0.0 0.5 0.0" rpy="0.0 0.0 0.0"/>
  </joint>
  <joint name="b_joint1" type="revolute">
    <parent link="b_base"/>
    <child link="b_link1"/>
    <origin xyz="0.0 0.0 0.0" rpy="0.0 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="50.0" velocity="1.5" lower="-1.70167993878" upper="1.70167993878"/>
  </joint>
  <joint name="b_joint2" type="revolute">
    <parent link="b_link1"/>
    <child link="b_link2"/>
    <origin xyz="0.069 0.0 0.27" rpy="-1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="50.0" velocity="1.5" lower="-0.5762036732051032" upper="2.6177963267948963"/>
  </joint>
  <joint name="b_joint3" type="revolute">
    <parent link="b_link2"/>
    <child link="b_link3"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="50.0" velocity="1.5" lower="-3.05417993878" upper="3.05417993878"/>
  </joint>
  <joint name="b_joint4" type="revolute">
    <parent link="b_link3"/>
    <child link="b_link4"/>
    <origin xyz="0.069 0.0 0.364" rpy="-1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="50.0" velocity="1.5" lower="-0.05" upper="2.618"/>
  </joint>
  <joint name="b_joint5" type="revolute">
    <parent link="b_link4"/>
    <child link="b_link5"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="15.0" velocity="4.0" lower="-3.059" upper="3.059"/>
  </joint>
  <joint name="b_joint6" type="revolute">
    <parent link="b_link5"/>
    <child link="b_link6"/>
    <origin xyz="0.01 0.0 0.374" rpy="-1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="15.0" velocity="4.0" lower="-1.57079632679" upper="2.094"/>
  </joint>
  <joint name="b_joint7" type="revolute">
    <parent link="b_link6"/>
    <child link="b_link7"/>
    <origin xyz="0.0 0.0 0.0" rpy="1.5707963267948966 -0.0 0.0"/>
    <axis xyz="0.0 0.0 1.0"/>
    <limit effort="15.0" velocity="4.0" lower="-3.059" upper="3.059"/>
  </joint>
  <joint name="b_ee_joint" type="fixed">
    <parent link="b_link7"/>
    <child link="b_ee"/>
    <origin xyz="0.0 0.0 0.28" rpy="0.0 -0.0 0.0"/>
  </joint>
  <material name="joint">
    <color rgba="0.35 0.35 0.38 1.0"/>
  </material>
  <material name="a_colour">
    <color rgba="0.16 0.42 0.78 1.0"/>
  </material>
  <material name="b_colour">
    <color rgba="0.9 0.47 0.13 1.0"/>
  </material>
</robot>
