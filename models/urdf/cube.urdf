<?xml version="1.0"?>
<!--
  The pushed cube, written for drake_cito. Its frame is at its centre, axes
  along its edges.

  Edge 0.10 m, mass 0.10 kg (a light plastic box), uniform density:
  I = m a^2 / 6 = 1.6667e-4 kg m^2 about each axis.

  Collision model, chosen for Drake's AutoDiffXd contact queries (which only
  support pairs that involve a sphere):
    * cube_box: the cube itself, touched by the robot's spheres;
    * eight corner spheres, radius 5 mm, inset so that each sphere is tangent
      to the three faces of its corner; they carry the cube on the table.
  The scene filters cube_box against the table, so the cube touches the
  table only through its corner spheres.
-->
<robot name="cube">
  <material name="cube_orange"><color rgba="0.95 0.55 0.1 1"/></material>
  <link name="cube">
    <inertial>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <mass value="0.1"/>
      <inertia ixx="1.6667e-04" ixy="0" ixz="0" iyy="1.6667e-04" iyz="0" izz="1.6667e-04"/>
    </inertial>
    <visual>
      <geometry><box size="0.1 0.1 0.1"/></geometry>
      <material name="cube_orange"/>
    </visual>
    <collision name="cube_box">
      <geometry><box size="0.1 0.1 0.1"/></geometry>
    </collision>
    <collision name="corner_mmm"><origin xyz="-0.045 -0.045 -0.045"/><geometry><sphere radius="0.005"/></geometry></collision>
    <collision name="corner_pmm"><origin xyz="0.045 -0.045 -0.045"/><geometry><sphere radius="0.005"/></geometry></collision>
    <collision name="corner_mpm"><origin xyz="-0.045 0.045 -0.045"/><geometry><sphere radius="0.005"/></geometry></collision>
    <collision name="corner_ppm"><origin xyz="0.045 0.045 -0.045"/><geometry><sphere radius="0.005"/></geometry></collision>
    <collision name="corner_mmp"><origin xyz="-0.045 -0.045 0.045"/><geometry><sphere radius="0.005"/></geometry></collision>
    <collision name="corner_pmp"><origin xyz="0.045 -0.045 0.045"/><geometry><sphere radius="0.005"/></geometry></collision>
    <collision name="corner_mpp"><origin xyz="-0.045 0.045 0.045"/><geometry><sphere radius="0.005"/></geometry></collision>
    <collision name="corner_ppp"><origin xyz="0.045 0.045 0.045"/><geometry><sphere radius="0.005"/></geometry></collision>
  </link>
</robot>
