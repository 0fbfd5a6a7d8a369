<?xml version="1.0"?>
<!--
  The table, written for drake_cito: a box 0.9 m x 0.8 m, 0.05 m thick.
  Its frame is at the centre of its top face; the scene welds that frame to
  the world. The same box is its visual and its collision geometry
  (box-sphere pairs work under Drake's AutoDiffXd).
-->
<robot name="table">
  <material name="table_gray"><color rgba="0.6 0.6 0.62 1"/></material>
  <link name="table_top">
    <visual>
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><box size="0.9 0.8 0.05"/></geometry>
      <material name="table_gray"/>
    </visual>
    <collision name="table_box">
      <origin xyz="0 0 -0.025" rpy="0 0 0"/>
      <geometry><box size="0.9 0.8 0.05"/></geometry>
    </collision>
  </link>
</robot>
