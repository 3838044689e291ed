<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>slosh_analysis</name>
  <version>0.1.0</version>
  <description>Recording (MCAP), phase metrics, figures and summary of slosh runs, and the seeded Monte Carlo study of disturbances and plant detuning.</description>
  <maintainer email="slosh@example.com">slosh maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>slosh_msgs</exec_depend>
  <exec_depend>slosh_model</exec_depend>
  <exec_depend>slosh_controller</exec_depend>
  <exec_depend>slosh_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- mcap, mcap-ros2-support and foxglove-sdk come from pip (requirements/), not rosdep. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
