<?xml version="1.0"?>
<package format="3">
  <name>scara_description</name>
  <version>0.1.0</version>
  <description>A SCARA description checked out into a folder of another name.</description>
  <maintainer email="nobody@example.com">nobody</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
</package>
