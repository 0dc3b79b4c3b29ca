# ROS 2 interface package for the haltere project's own messages.
# Build with colcon from a workspace that contains this directory:
#   colcon build --packages-select haltere_msgs
# (The Cargo.toml beside it is the Rust mirror crate; colcon builds only this
# CMake package.)
cmake_minimum_required(VERSION 3.16)
project(haltere_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/HaltereAfferents.msg"
  "msg/HaltereState.msg"
  "msg/HaltereRateCycle.msg"
  "msg/LockstepProgress.msg"
  "msg/NavCommand.msg"
  "msg/ControlDebug.msg"
  DEPENDENCIES std_msgs builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
