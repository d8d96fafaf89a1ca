# Google Benchmark binaries. Each measures its peer (scikit-learn, LibTorch,
# PyTorch, h5py) in the same run and reports ratios and the physical floor.
function(plies_add_bench name)
  cmake_parse_arguments(A "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${A_SOURCES})
  plies_target_defaults(${name})
  target_link_libraries(${name} PRIVATE ${A_DEPS} benchmark::benchmark)
  target_compile_definitions(${name} PRIVATE PLIES_SOURCE_DIR="${PROJECT_SOURCE_DIR}" PLIES_BINARY_DIR="${PROJECT_BINARY_DIR}")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
endfunction()

plies_add_bench(bench_hdf5_read SOURCES bench_hdf5_read.cpp DEPS plies::core)
plies_add_bench(bench_classical_train SOURCES bench_classical_train.cpp DEPS plies::models)
plies_add_bench(bench_deep_train SOURCES bench_deep_train.cpp DEPS plies::train_deep)
plies_add_bench(bench_knn SOURCES bench_knn.cpp DEPS plies::train plies::datasets)
plies_add_bench(bench_simulate SOURCES bench_simulate.cpp DEPS plies::datasets)
plies_add_bench(bench_engine SOURCES bench_engine.cpp DEPS plies::train_deep plies::train plies::datasets)  # engine latency (issue 6)
plies_add_bench(bench_sweep SOURCES bench_sweep.cpp DEPS plies::sweep)
add_dependencies(bench_sweep plies)  # it simulates its data with the CLI
plies_add_bench(bench_cv SOURCES bench_cv.cpp DEPS plies::train plies::datasets)
plies_add_bench(bench_sensor_parse SOURCES bench_sensor_parse.cpp DEPS plies::sensor)  # serial packet parsing vs the Python driver (issue 18)
# The engine's soak (issue 20): a plain main (CLI11), no LibTorch, no Google Benchmark.
add_executable(bench_soak bench_soak.cpp)
plies_target_defaults(bench_soak)
target_link_libraries(bench_soak PRIVATE plies::infer plies::models plies::datasets plies::core CLI11::CLI11)
target_compile_definitions(bench_soak PRIVATE PLIES_DATA_DIR="${PLIES_DATA_DIR}")
set_target_properties(bench_soak PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
# The image baseline (issue 17): ResNet-18 training and inference vs PyTorch for Python
# (bench/resnet_peer.py); it simulates a camera set with the CLI for the recipe's epoch.
plies_add_bench(bench_resnet SOURCES bench_resnet.cpp DEPS plies::train_deep)
add_dependencies(bench_resnet plies)
