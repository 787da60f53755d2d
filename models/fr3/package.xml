<?xml version="1.0"?>
<package format="3">
  <name>stackitup_fr3</name>
  <version>0.1.0</version>
  <description>Franka Research 3 arm and Franka Hand for Drake, primitive collision and visual geometry.</description>
  <maintainer email="stackitup@example.invalid">stackitup-drake</maintainer>
  <license>Apache-2.0</license>
</package>
