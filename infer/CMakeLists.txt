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
