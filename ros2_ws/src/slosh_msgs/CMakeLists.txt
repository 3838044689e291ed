cmake_minimum_required(VERSION 3.16)
project(slosh_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/LiquidState.msg"
  "msg/ControllerStatus.msg"
  "msg/ConstraintReport.msg"
  "msg/TuneProgress.msg"
  "srv/ResetPlant.srv"
  "srv/TunePID.srv"
  "action/Tilt.action"
  "action/Pour.action"
  DEPENDENCIES std_msgs builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
