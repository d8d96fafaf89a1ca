cmake_minimum_required(VERSION 3.25)
project(plies VERSION 0.1.0 LANGUAGES C CXX)

# ---- options (all PLIES_-prefixed) ------------------------------------------
option(PLIES_BUILD_TESTS "Build the GoogleTest suite" ON)
option(PLIES_BUILD_BENCH "Build the Google Benchmark binaries" ON)
option(PLIES_NATIVE "Compile for this machine's CPU (-march=native)" ON)
option(PLIES_BUILD_FUZZ "Build the libFuzzer targets in fuzz/ (clang only; docs/robustness.md)" OFF)

if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)

find_program(PLIES_CCACHE ccache)
if(PLIES_CCACHE)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${PLIES_CCACHE})
  set(CMAKE_C_COMPILER_LAUNCHER ${PLIES_CCACHE})
endif()

list(APPEND CMAKE_MODULE_PATH ${CMAKE_CURRENT_SOURCE_DIR}/cmake)
include(PliesHelpers)
include(PliesSanitize)   # PLIES_SANITIZE=address|thread|realtime (scripts/sanitize.sh)
include(PliesData)   # data/*.tar.xz -> ${PLIES_DATA_DIR} (build/data)

# ---- dependencies: one find_package each, all from Debian packages ---------
find_package(Threads REQUIRED)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(HDF5 REQUIRED COMPONENTS C)
find_package(CLI11 2.1 REQUIRED CONFIG)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs)
find_package(PNG REQUIRED)  # frames on import: libpng's own reasons, in plies' one-line error
# LibTorch (Debian libtorch-dev): deep models only; its headers stay in a few
# translation units (models/deep_net.cpp, train/deep_trainer.cpp,
# train/torchscript_export.cpp, the deep tests and benchmarks).
find_package(Torch REQUIRED)
# Python bindings (python/, PLIES_BUILD_PYTHON): before the folders, which it makes -fPIC.
include(PliesPython)

# A fuzz build instruments everything it compiles (coverage for libFuzzer,
# ASan, UBSan that aborts), so a bug deep in a library the reader calls is
# found too. fuzz/run.sh configures it in its own build folder.
if(PLIES_BUILD_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "PLIES_BUILD_FUZZ needs clang's libFuzzer: configure with CC=clang CXX=clang++")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -gline-tables-only)
  add_link_options(-fsanitize=address,undefined)
endif()

# ---- the folders, in dependency order (DESIGN.md's table) -------------------
add_subdirectory(src)
add_subdirectory(datasets)
add_subdirectory(models)
add_subdirectory(train)
add_subdirectory(infer)
add_subdirectory(policy)
add_subdirectory(sensor)   # the ReSkin serial reader, board emulator, recorder
add_subdirectory(reproduce)  # plies reproduce's pipeline: every table of the reference work
add_subdirectory(cli)
if(PLIES_BUILD_PYTHON)
  add_subdirectory(python)
endif()
add_subdirectory(ros)    # the ROS 1 node; PLIES_BUILD_ROS, on where roscpp is installed (docs/ros.md)
include(PliesInstall)    # cmake --install, find_package(plies), plies-infer.pc, cpack -G DEB (docs/install.md)
if(PLIES_BUILD_BENCH)
  find_package(benchmark REQUIRED)
  add_subdirectory(bench)
endif()
if(PLIES_BUILD_FUZZ)
  add_subdirectory(fuzz)
endif()
if(PLIES_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
