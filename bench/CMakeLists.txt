# Google Benchmark binaries. Each measures its peer (scikit-learn, LibTorch,
# PyTorch, h5py) in the same run and reports ratios and the physical floor.
function(plies_add_bench name)
  cmake_parse_arguments(A "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${A_SOURCES})
  plies_target_defaults(${name})
  target_link_libraries(${name} PRIVATE ${A_DEPS} benchmark::benchmark)
  target_compile_definitions(${name} PRIVATE PLIES_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bench)
endfunction()

plies_add_bench(bench_hdf5_read SOURCES bench_hdf5_read.cpp DEPS plies::core)
