<?xml version="1.0"?>
<!-- A small arm exercising every joint type sephyr's symbolic FK supports. -->
<robot name="test_arm">
  <link name="base"/>
  <link name="link1">
    <collision><origin xyz="0 0 0.15" rpy="0 0 0"/><geometry><cylinder radius="0.04" length="0.3"/></geometry></collision>
  </link>
  <link name="link2"/>
  <link name="link3">
    <collision><origin xyz="0.1 0 0" rpy="0 0 0"/><geometry><sphere radius="0.05"/></geometry></collision>
  </link>
  <link name="link4"/>
  <link name="tool"/>
  <joint name="j1" type="revolute">
    <parent link="base"/><child link="link1"/><origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" velocity="2" effort="10"/>
  </joint>
  <joint name="j2" type="continuous">
    <parent link="link1"/><child link="link2"/><origin xyz="0 0.05 0.3" rpy="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit velocity="2" effort="10"/>
  </joint>
  <joint name="j3" type="prismatic">
    <parent link="link2"/><child link="link3"/><origin xyz="0.2 0 0" rpy="0 0.2 0.1"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.3" velocity="1" effort="10"/>
  </joint>
  <joint name="j4" type="revolute">
    <parent link="link3"/><child link="link4"/><origin xyz="0.1 0 0.05" rpy="0 0 0"/><axis xyz="0.6 0 0.8"/>
    <limit lower="-2" upper="2" velocity="2" effort="10"/>
  </joint>
  <joint name="fixed_tool" type="fixed">
    <parent link="link4"/><child link="tool"/><origin xyz="0 0 0.12" rpy="0 0 0"/>
  </joint>
</robot>
