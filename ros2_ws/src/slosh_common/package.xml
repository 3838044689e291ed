<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>slosh_common</name>
  <version>0.1.0</version>
  <description>Node plumbing shared by the slosh nodes (parameter spec tables, QoS profiles, the node main loop, the serialized forms of the 1 kHz messages) and the runtime for running them: process supervision (process groups, ROS domain IDs, Fast DDS clean-up), the orchestrator's ROS session, the lifecycle client, readiness and the one poll-until helper.</description>
  <maintainer email="slosh@example.com">slosh maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>domain_coordinator</exec_depend>
  <exec_depend>slosh_model</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
