<?xml version="1.0"?>
<!--
  Rethink Robotics Sawyer, right arm only, written for drake_cito.

  Kinematics (joint origins and axes), joint and torque limits, link masses
  and inertias are Rethink's published numbers for the Sawyer. Geometry is
  primitive only:
    * visual: cylinders and spheres roughly the size of each link;
    * collision: spheres only, on the links that can reach the cube or the
      table (right_l3 ... right_hand). Drake's AutoDiffXd contact queries
      support only pairs that involve a sphere, so nothing else collides.
  The base, right_l0 ... right_l2 carry no collision geometry: they stay far
  from the cube and the table in this task.

  The end effector is a plate (a cylinder 0.07 m across and 0.03 m thick,
  visual only) on right_hand; its collision model is seven spheres whose
  fronts lie on the plate's front face, 0.035 m along right_hand's +z.

  Units: metres, kilograms, kilogram square metres, radians, newton metres.
-->
<robot name="sawyer">
  <material name="sawyer_red"><color rgba="0.55 0.08 0.08 1"/></material>
  <material name="dark_gray"><color rgba="0.2 0.2 0.2 1"/></material>
  <material name="plate_gray"><color rgba="0.25 0.25 0.28 1"/></material>

  <link name="right_arm_base_link">
    <inertial>
      <origin xyz="-0.0006241 -2.8025e-05 0.065404" rpy="0 0 0"/>
      <mass value="2.0687"/>
      <inertia ixx="0.0067599" ixy="-4.2024e-05" ixz="-6.1904e-07" iyy="0.0067877" iyz="1.5888e-05" izz="0.0074031"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.04" rpy="0 0 0"/>
      <geometry><cylinder radius="0.08" length="0.08"/></geometry>
      <material name="dark_gray"/>
    </visual>
  </link>

  <link name="right_l0">
    <inertial>
      <origin xyz="0.024366 0.010969 0.14363" rpy="0 0 0"/>
      <mass value="5.3213"/>
      <inertia ixx="0.053314" ixy="0.0047093" ixz="0.011734" iyy="0.057902" iyz="0.0080179" izz="0.023659"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.12" rpy="0 0 0"/>
      <geometry><cylinder radius="0.075" length="0.24"/></geometry>
      <material name="sawyer_red"/>
    </visual>
    <visual>
      <origin xyz="0.08 0 0.23" rpy="0 0 0"/>
      <geometry><sphere radius="0.07"/></geometry>
      <material name="sawyer_red"/>
    </visual>
  </link>
  <joint name="right_j0" type="revolute">
    <parent link="right_arm_base_link"/>
    <child link="right_l0"/>
    <origin xyz="0 0 0.08" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0503" upper="3.0503" effort="80" velocity="1.74"/>
  </joint>

  <!-- The head does not move in this task; it is welded to right_l0. -->
  <link name="head">
    <inertial>
      <origin xyz="0.0053207 -2.6549e-05 0.1021" rpy="0 0 0"/>
      <mass value="1.5795"/>
      <inertia ixx="0.011833" ixy="-4.4669e-06" ixz="4.9425e-05" iyy="0.0082709" iyz="4.2124e-07" izz="0.0049661"/>
    </inertial>
    <visual>
      <origin xyz="0.03 0 0.1" rpy="0 1.5708 0"/>
      <geometry><box size="0.14 0.24 0.02"/></geometry>
      <material name="dark_gray"/>
    </visual>
  </link>
  <joint name="head_pan" type="fixed">
    <parent link="right_l0"/>
    <child link="head"/>
    <origin xyz="0 0 0.2965" rpy="0 0 0"/>
  </joint>

  <link name="right_l1">
    <inertial>
      <origin xyz="-0.0030849 -0.026811 0.092521" rpy="0 0 0"/>
      <mass value="4.505"/>
      <inertia ixx="0.022398" ixy="-0.00023986" ixz="-0.00029362" iyy="0.014613" iyz="-0.0060875" izz="0.017295"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.06" rpy="0 0 0"/>
      <geometry><cylinder radius="0.07" length="0.14"/></geometry>
      <material name="sawyer_red"/>
    </visual>
    <visual>
      <origin xyz="0 -0.07 0.1425" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.065" length="0.14"/></geometry>
      <material name="sawyer_red"/>
    </visual>
  </link>
  <joint name="right_j1" type="revolute">
    <parent link="right_l0"/>
    <child link="right_l1"/>
    <origin xyz="0.081 0.05 0.237" rpy="-1.57079632679 1.57079632679 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.8095" upper="2.2736" effort="80" velocity="1.328"/>
  </joint>

  <link name="right_l2">
    <inertial>
      <origin xyz="-0.00016044 -0.014967 0.13582" rpy="0 0 0"/>
      <mass value="1.745"/>
      <inertia ixx="0.025506" ixy="4.4101e-06" ixz="1.4955e-05" iyy="0.0253" iyz="-0.0033204" izz="0.0034179"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.13" rpy="0 0 0"/>
      <geometry><cylinder radius="0.06" length="0.26"/></geometry>
      <material name="sawyer_red"/>
    </visual>
  </link>
  <joint name="right_j2" type="revolute">
    <parent link="right_l1"/>
    <child link="right_l2"/>
    <origin xyz="0 -0.14 0.1425" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0426" upper="3.0426" effort="40" velocity="1.957"/>
  </joint>

  <link name="right_l3">
    <inertial>
      <origin xyz="-0.0048135 -0.0281 -0.084154" rpy="0 0 0"/>
      <mass value="2.5097"/>
      <inertia ixx="0.01016" ixy="-9.7452e-06" ixz="0.00026624" iyy="0.0065685" iyz="0.0030316" izz="0.0069078"/>
    </inertial>
    <visual>
      <origin xyz="0 -0.01 -0.12" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="sawyer_red"/>
    </visual>
    <visual>
      <origin xyz="0 -0.0625 -0.1265" rpy="1.5708 0 0"/>
      <geometry><cylinder radius="0.055" length="0.125"/></geometry>
      <material name="sawyer_red"/>
    </visual>
    <collision>
      <origin xyz="0 -0.01 -0.12" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="right_j3" type="revolute">
    <parent link="right_l2"/>
    <child link="right_l3"/>
    <origin xyz="0 -0.042 0.26" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.0439" upper="3.0439" effort="40" velocity="1.957"/>
  </joint>

  <link name="right_l4">
    <inertial>
      <origin xyz="-0.0018844 0.0069001 0.1341" rpy="0 0 0"/>
      <mass value="1.1136"/>
      <inertia ixx="0.013557" ixy="1.8109e-05" ixz="0.00013523" iyy="0.013555" iyz="0.0010561" izz="0.0013658"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <geometry><cylinder radius="0.045" length="0.30"/></geometry>
      <material name="sawyer_red"/>
    </visual>
    <visual>
      <origin xyz="0 0.01 0.26" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="sawyer_red"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0 0.11" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
    <collision>
      <origin xyz="0 0.01 0.26" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="right_j4" type="revolute">
    <parent link="right_l3"/>
    <child link="right_l4"/>
    <origin xyz="0 -0.125 -0.1265" rpy="1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9761" upper="2.9761" effort="9" velocity="3.485"/>
  </joint>

  <link name="right_l5">
    <inertial>
      <origin xyz="0.0061133 -0.023697 0.076416" rpy="0 0 0"/>
      <mass value="1.5625"/>
      <inertia ixx="0.0047328" ixy="0.00011526" ixz="4.6269e-05" iyy="0.0029676" iyz="-0.0011557" izz="0.0031762"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
      <material name="sawyer_red"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.1" rpy="0 0 0"/>
      <geometry><sphere radius="0.06"/></geometry>
    </collision>
  </link>
  <joint name="right_j5" type="revolute">
    <parent link="right_l4"/>
    <child link="right_l5"/>
    <origin xyz="0 0.031 0.275" rpy="-1.57079632679 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-2.9761" upper="2.9761" effort="9" velocity="3.485"/>
  </joint>

  <link name="right_l6">
    <inertial>
      <origin xyz="-8.0726e-06 0.0085838 -0.0049566" rpy="0 0 0"/>
      <mass value="0.3292"/>
      <inertia ixx="0.00031105" ixy="1.4771e-06" ixz="-3.7074e-07" iyy="0.00021549" iyz="-8.4533e-06" izz="0.00035976"/>
    </inertial>
    <visual>
      <origin xyz="0 0.015 -0.01" rpy="0 0 0"/>
      <geometry><cylinder radius="0.05" length="0.05"/></geometry>
      <material name="sawyer_red"/>
    </visual>
    <collision>
      <origin xyz="0 0.015 -0.01" rpy="0 0 0"/>
      <geometry><sphere radius="0.045"/></geometry>
    </collision>
  </link>
  <joint name="right_j6" type="revolute">
    <parent link="right_l5"/>
    <child link="right_l6"/>
    <origin xyz="0 -0.11 0.1053" rpy="-1.57079632679 -0.17453 3.1416"/>
    <axis xyz="0 0 1"/>
    <limit lower="-4.7124" upper="4.7124" effort="9" velocity="4.545"/>
  </joint>

  <!-- The tool flange with the end-effector plate. The plate's mass (0.1 kg)
       is drake_cito's choice: a small aluminium disc. -->
  <link name="right_hand">
    <inertial>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="3.8e-05" ixy="0" ixz="0" iyy="3.8e-05" iyz="0" izz="6.1e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><cylinder radius="0.035" length="0.03"/></geometry>
      <material name="plate_gray"/>
    </visual>
    <collision>
      <origin xyz="0 0 0.02" rpy="0 0 0"/>
      <geometry><sphere radius="0.015"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.025 0 0.025" rpy="0 0 0"/>
      <geometry><sphere radius="0.01"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0125 0.021651 0.025" rpy="0 0 0"/>
      <geometry><sphere radius="0.01"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.0125 0.021651 0.025" rpy="0 0 0"/>
      <geometry><sphere radius="0.01"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.025 0 0.025" rpy="0 0 0"/>
      <geometry><sphere radius="0.01"/></geometry>
    </collision>
    <collision>
      <origin xyz="-0.0125 -0.021651 0.025" rpy="0 0 0"/>
      <geometry><sphere radius="0.01"/></geometry>
    </collision>
    <collision>
      <origin xyz="0.0125 -0.021651 0.025" rpy="0 0 0"/>
      <geometry><sphere radius="0.01"/></geometry>
    </collision>
  </link>
  <joint name="right_hand" type="fixed">
    <parent link="right_l6"/>
    <child link="right_hand"/>
    <origin xyz="0 0 0.0245" rpy="0 0 1.570796"/>
  </joint>
</robot>
