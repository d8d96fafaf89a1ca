# infer: THE ENGINE. Links no LibTorch, HDF5 or OpenCV (a robot controller embeds it).
plies_add_library(infer
  SOURCES model_file.cpp deep_model.cpp classical.cpp knn_predictor.cpp knn_kernel.cpp svm_predictor.cpp logreg_predictor.cpp forest_predictor.cpp
  PUBLIC_DEPS nlohmann_json::nlohmann_json Threads::Threads)
# The kNN's double distances must round exactly like scikit-learn's: no FMA contraction.
set_source_files_properties(knn_predictor.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
# The SVM kernel sums must round exactly like libsvm's (built without FMA): no contraction.
set_source_files_properties(svm_predictor.cpp PROPERTIES COMPILE_OPTIONS "-ffp-contract=off")
# kNN tree: PCA axes. Build-only: Eigen is inside the .cpp files, so the installed plies::infer does not ask for it.
target_link_libraries(plies_infer PRIVATE $<BUILD_INTERFACE:Eigen3::Eigen>)
# The real-time engine (issue 6): streaming kernels, Engine, C API (plies_infer.h) and its C example.
target_sources(plies_infer PRIVATE stream_kernels.cpp engine.cpp c_api.cpp)
set_source_files_properties(c_api.cpp PROPERTIES COMPILE_DEFINITIONS PLIES_VERSION="${PROJECT_VERSION}")
add_executable(plies_controller_example examples/controller.c)
target_include_directories(plies_controller_example PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(plies_controller_example PRIVATE plies::infer m)
set_target_properties(plies_controller_example PROPERTIES LINKER_LANGUAGE CXX OUTPUT_NAME controller RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/examples)
# libplies_infer_c.so: the C API as a shared library, for what cannot link a
# static one (Python ctypes, Julia's ccall, Rust's libloading, LabVIEW). It
# holds the whole engine and exports only the plies_* functions
# (plies_infer_c.map), so the C++ inside cannot clash with a host's own.
# The static library's objects go into it, so they are built -fPIC: a change
# only where PLIES_BUILD_PYTHON is off, as the Python module needs the same
# (-fno-semantic-interposition keeps the speed: cmake/PliesPython.cmake).
set_target_properties(plies_infer PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(plies_infer PRIVATE -fno-semantic-interposition)
add_library(plies_infer_c SHARED c_api.cpp)
plies_target_defaults(plies_infer_c)
target_compile_options(plies_infer_c PRIVATE -fno-semantic-interposition)
target_link_libraries(plies_infer_c PRIVATE plies::infer)
target_link_options(plies_infer_c PRIVATE "-Wl,--version-script=${CMAKE_CURRENT_SOURCE_DIR}/plies_infer_c.map")
if(NOT PLIES_SANITIZE)  # a sanitizer's runtime symbols resolve in the host
  target_link_options(plies_infer_c PRIVATE -Wl,--no-undefined)
endif()
# 0.x: a minor release may change the API, so the soname carries the minor (libplies_infer_c.so.0.1).
set_target_properties(plies_infer_c PROPERTIES
  VERSION ${PROJECT_VERSION} SOVERSION ${PROJECT_VERSION_MAJOR}.${PROJECT_VERSION_MINOR}
  LINK_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/plies_infer_c.map")
