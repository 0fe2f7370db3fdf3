<?xml version="1.0"?>
<package format="2">
  <name>fusion_systems</name>
  <version>0.1.0</version>
  <description>Models authored for fusion_systems: hand-arm, table, objects.</description>
  <maintainer email="maintainers@fusion-systems.invalid">fusion_systems</maintainer>
  <license>Apache-2.0</license>
</package>
