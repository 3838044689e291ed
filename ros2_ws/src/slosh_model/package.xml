<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>slosh_model</name>
  <version>0.1.0</version>
  <description>Physics and math of the slosh project: tank-liquid pendulum model, partial inverse dynamics, closed-loop simulation, constraint checks and PID tuning. Pure Python, no ROS.</description>
  <maintainer email="slosh@example.com">slosh maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- slosh-model from-urdf and the Pinocchio reference tests (pip: pin). -->
  <exec_depend>pinocchio</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>example-robot-data</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
