<?xml version="1.0"?>
<!-- Lets Drake's PackageMap resolve package://drake_cito/... to this folder. -->
<package format="2">
  <name>drake_cito</name>
  <version>0.1.0</version>
  <description>Model files of drake_cito: the Sawyer arm, the cube and the table.</description>
  <maintainer email="drake-cito@example.invalid">drake_cito developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
