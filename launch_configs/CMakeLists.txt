# ROS 2 package haltere_bringup: installs this folder's launch and params files
# and the Foxglove layout to share/haltere_bringup/ (docs/ros_workspace.md).
# Nothing is compiled, so no language is enabled: configuring takes a few
# seconds.
cmake_minimum_required(VERSION 3.16)
project(haltere_bringup NONE)

find_package(ament_cmake_core REQUIRED)

file(GLOB graph_files LIST_DIRECTORIES false "${CMAKE_CURRENT_SOURCE_DIR}/*.yaml")
install(FILES ${graph_files} DESTINATION share/${PROJECT_NAME})
install(
  DIRECTORY foxglove launch params presets scenarios security species
  DESTINATION share/${PROJECT_NAME}
)

ament_package()
