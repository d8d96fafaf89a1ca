# Shared CMake helpers for plies targets.

# Warnings and CPU flags for a plies target (target-scoped, never global).
function(plies_target_defaults target)
  target_compile_options(${target} PRIVATE -Wall -Wextra -Wno-unused-parameter)
  # GCC 12 reports -Wrestrict inside libstdc++ for `"literal" + std::string&&`
  # at -O2 and above, a false positive (GCC bug 105329, fixed in GCC 13).
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU" AND CMAKE_CXX_COMPILER_VERSION VERSION_LESS 13)
    target_compile_options(${target} PRIVATE -Wno-restrict)
  endif()
  if(PLIES_NATIVE)
    target_compile_options(${target} PRIVATE -march=native)
  endif()
  target_include_directories(${target} PUBLIC $<BUILD_INTERFACE:${PROJECT_SOURCE_DIR}>)
endfunction()

# plies_add_library(NAME ALIAS SOURCES... [DEPS ...])
#   add_library(plies_NAME) with alias plies::NAME.
function(plies_add_library name)
  cmake_parse_arguments(A "" "" "SOURCES;PUBLIC_DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(plies_${name} STATIC ${A_SOURCES})
  add_library(plies::${name} ALIAS plies_${name})
  plies_target_defaults(plies_${name})
  target_link_libraries(plies_${name} PUBLIC ${A_PUBLIC_DEPS} PRIVATE ${A_PRIVATE_DEPS})
endfunction()

# plies_add_test(NAME SOURCES... [DEPS ...]): one GoogleTest binary, registered
# with CTest. Tests run from the source root; the real recordings are under
# PLIES_DATA_DIR (the build folder's data/, unpacked by cmake/PliesData.cmake).
function(plies_add_test name)
  cmake_parse_arguments(A "" "" "SOURCES;DEPS" ${ARGN})
  # Every test binary removes its plies_*_<pid> temp files at exit (an
  # object library: a static one would drop the unreferenced object).
  if(NOT TARGET plies_test_cleanup)
    add_library(plies_test_cleanup OBJECT ${PROJECT_SOURCE_DIR}/tests/temp_cleanup.cpp)
    plies_target_defaults(plies_test_cleanup)
  endif()
  add_executable(${name} ${A_SOURCES} $<TARGET_OBJECTS:plies_test_cleanup>)
  plies_target_defaults(${name})
  target_link_libraries(${name} PRIVATE ${A_DEPS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    PLIES_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    PLIES_DATA_DIR="${PLIES_DATA_DIR}"
    PLIES_BINARY_DIR="${PROJECT_BINARY_DIR}")
  include(GoogleTest)
  gtest_discover_tests(${name} WORKING_DIRECTORY ${PROJECT_SOURCE_DIR} DISCOVERY_TIMEOUT 60)
endfunction()

# plies_test_runs_cli(TEST): TEST has cases that run the plies binary, so it is
# built first. The thread and realtime sanitizer builds (scripts/sanitize.sh)
# build no CLI (it would instrument every LibTorch file for nothing) and skip
# those cases by name.
function(plies_test_runs_cli name)
  if(NOT PLIES_SANITIZE MATCHES "^(thread|realtime)$")
    add_dependencies(${name} plies)
  endif()
endfunction()
