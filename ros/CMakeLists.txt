# ros/: the ROS 1 classifier node (docs/ros.md). A thin adapter over plies::infer.
# Debian's ROS 1 (libroscpp-dev, libstd-msgs-dev) installs pkg-config files;
# its CMake configs are catkin's, which want a catkin workspace around them.
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(PLIES_ROSCPP QUIET IMPORTED_TARGET roscpp std_msgs)
endif()
# Without roscpp and no choice made, leave the option undefined, so a later
# configure after `apt install libroscpp-dev` turns the node on by itself.
if(NOT PLIES_ROSCPP_FOUND AND NOT DEFINED CACHE{PLIES_BUILD_ROS})
  message(STATUS "plies: ROS 1 node not built: roscpp/std_msgs not found (apt install libroscpp-dev libstd-msgs-dev)")
  return()
endif()
option(PLIES_BUILD_ROS "Build the ROS 1 classifier node (ros/): on when roscpp is found" ON)
if(NOT PLIES_BUILD_ROS)
  message(STATUS "plies: ROS 1 node not built (PLIES_BUILD_ROS=OFF)")
  return()
endif()
if(NOT PLIES_ROSCPP_FOUND)
  message(FATAL_ERROR "PLIES_BUILD_ROS is ON but roscpp or std_msgs is missing (apt install libroscpp-dev libstd-msgs-dev)")
endif()
message(STATUS "plies: ROS 1 node (roscpp ${PLIES_ROSCPP_roscpp_VERSION})")

add_executable(plies_classifier_node classifier_node.cpp)
plies_target_defaults(plies_classifier_node)
target_link_libraries(plies_classifier_node PRIVATE plies::infer PkgConfig::PLIES_ROSCPP)
set_target_properties(plies_classifier_node PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/ros)
# C++17, not the project's 20: the generated ROS 1 message headers use
# std::allocator<void>::rebind, which C++20 removed. The engine's headers are C++17.
set_target_properties(plies_classifier_node PROPERTIES CXX_STANDARD 17)
