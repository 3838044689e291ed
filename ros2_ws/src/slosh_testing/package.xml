<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>slosh_testing</name>
  <version>0.1.0</version>
  <description>Test-only code of slosh: the pytest plugin with the launch/ros_node/wait_for fixtures (built on slosh_common's process supervision), spin helpers for a test's own executor, a test's record of a 1 kHz topic, a Foxglove client and numba's kernel cache check.</description>
  <maintainer email="slosh@example.com">slosh maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>slosh_common</exec_depend>
  <exec_depend>python3-pytest</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
