<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>slosh_controller</name>
  <version>0.1.0</version>
  <description>Sloshing controller: partial inverse dynamics plus PID on the tank angle, with the Tilt action.</description>
  <maintainer email="slosh@example.com">slosh maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>slosh_msgs</exec_depend>
  <exec_depend>slosh_model</exec_depend>
  <exec_depend>slosh_common</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>slosh_testing</test_depend>
  <test_depend>slosh_plant_sim</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
