# A controller project outside the plies tree, as a user writes one: it sees
# plies only through find_package(plies) against an installed prefix
# (tests/install/install_test.sh passes -DCMAKE_PREFIX_PATH=PREFIX).
cmake_minimum_required(VERSION 3.16)
project(plies_consumer LANGUAGES C CXX)

find_package(plies 0.1 REQUIRED)

# The C example of the plies tree, built against the installed C API.
if(NOT PLIES_CONTROLLER_C)
  message(FATAL_ERROR "set PLIES_CONTROLLER_C to infer/examples/controller.c")
endif()
add_executable(controller ${PLIES_CONTROLLER_C})
# The engine is C++ inside; with CXX enabled above, CMake links the C program
# with the C++ driver by itself (docs/install.md).
target_link_libraries(controller PRIVATE plies::infer m)

# A C++ program over plies::Engine and plies::Vote. C++17: what the installed
# headers promise (the ROS 1 node is built as C++17 too).
add_executable(engine_check engine_check.cpp)
target_link_libraries(engine_check PRIVATE plies::infer)
set_target_properties(engine_check PROPERTIES CXX_STANDARD 17 CXX_STANDARD_REQUIRED ON)
