# libFuzzer targets (PLIES_BUILD_FUZZ, clang only; the root CMakeLists adds
# ASan + UBSan + coverage to every target of such a build). Each links the
# library plies itself runs, so what is fuzzed is what is shipped.
# fuzz/run.sh builds and runs them; docs/robustness.md has the figures.
function(plies_add_fuzzer name)
  cmake_parse_arguments(A "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${A_SOURCES})
  plies_target_defaults(${name})
  target_link_libraries(${name} PRIVATE ${A_DEPS})
  target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  set_target_properties(${name} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
endfunction()

plies_add_fuzzer(fuzz_model_file SOURCES fuzz_model_file.cpp DEPS plies::infer)
plies_add_fuzzer(fuzz_hdf5 SOURCES fuzz_hdf5.cpp DEPS plies::core)
plies_add_fuzzer(fuzz_csv SOURCES fuzz_csv.cpp DEPS plies::datasets)
plies_add_fuzzer(fuzz_spec SOURCES fuzz_spec.cpp DEPS plies::train_deep)
plies_add_fuzzer(fuzz_sweep SOURCES fuzz_sweep.cpp DEPS plies::sweep)
# The parser alone (sensor/'s reader and emulator are not on its path).
plies_add_fuzzer(fuzz_packet SOURCES fuzz_packet.cpp ${PROJECT_SOURCE_DIR}/sensor/packet_parser.cpp DEPS plies::core)
# The PyTorch weights reader of the image baseline (models/resnet18.cpp).
plies_add_fuzzer(fuzz_torch_weights SOURCES fuzz_torch_weights.cpp DEPS plies::resnet18)
# LibTorch 1.13's headers do not compile with clang 14 as C++20 (c10::IValue,
# incomplete, in a constexpr std::vector); the libraries and the harness whose
# sources include them build as C++17 in a fuzz build (they need nothing newer).
set_target_properties(plies_deep_net plies_train_deep plies_resnet18 fuzz_torch_weights PROPERTIES CXX_STANDARD 17)
# The seed corpus of fuzz_model_file (fuzz/corpus/model_file), from plies' own writers.
add_executable(make_model_seeds make_model_seeds.cpp)
plies_target_defaults(make_model_seeds)
target_link_libraries(make_model_seeds PRIVATE plies::models plies::infer plies::core)
set_target_properties(make_model_seeds PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/fuzz)
