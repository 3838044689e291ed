<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>slosh_bringup</name>
  <version>0.1.0</version>
  <description>The pour: starts the slosh nodes, tunes, tilts forward and back, records and gives the verdict (slosh-pour), without ROS launch.</description>
  <maintainer email="slosh@example.com">slosh maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>slosh_msgs</exec_depend>
  <exec_depend>slosh_common</exec_depend>
  <exec_depend>slosh_model</exec_depend>
  <exec_depend>slosh_plant_sim</exec_depend>
  <exec_depend>slosh_controller</exec_depend>
  <exec_depend>slosh_tuner</exec_depend>
  <exec_depend>slosh_analysis</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>slosh_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
