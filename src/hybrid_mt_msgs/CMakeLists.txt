cmake_minimum_required(VERSION 3.16)
project(hybrid_mt_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TaskVector.msg"
  "msg/TaskSpaceReference.msg"
  "msg/MotionCommand.msg"
  "msg/AxisCommand.msg"
  "msg/GainSet.msg"
  "msg/ControllerState.msg"
  "msg/PathResult.msg"
  "msg/LevelResult.msg"
  "srv/AllocateMotion.srv"
  "action/TuneGains.action"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
