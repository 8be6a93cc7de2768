<?xml version="1.0"?>
<package format="2"><name>remote_meshes</name><version>1.0.0</version>
  <description>Meshes found through ROS_PACKAGE_PATH only.</description>
  <maintainer email="nobody@example.com">nobody</maintainer><license>MIT</license></package>
