<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>slosh_testing</name>
  <version>0.1.0</version>
  <description>Process supervision for the slosh nodes (process groups, ROS domain IDs, Fast DDS clean-up, readiness) and the pytest plugin with the launch/ros_node/wait_for fixtures.</description>
  <maintainer email="slosh@example.com">slosh maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>slosh_common</exec_depend>
  <exec_depend>domain_coordinator</exec_depend>
  <exec_depend>python3-pytest</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
