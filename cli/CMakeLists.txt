# Two binaries at the top of the build tree (./build/plies, ./build/plies-torch).
# LibTorch's static initialisers cost 0.5-4 s at every start, so `plies` links
# none: it runs the commands that never need it and hands the others to
# plies-torch, which has every command (cli/main.cpp).

# The commands both binaries run: no LibTorch behind them.
add_library(plies_cli_base OBJECT cmd_import.cpp cmd_info.cpp cmd_simulate.cpp cmd_plot.cpp cmd_run.cpp
                                   cmd_emulate.cpp cmd_record.cpp)  # the ReSkin board: emulated, recorded
plies_target_defaults(plies_cli_base)
target_link_libraries(plies_cli_base PUBLIC plies::datasets plies::plot plies::policy plies::sensor plies::core CLI11::CLI11
                                            nlohmann_json::nlohmann_json)

# cmd_trials.cpp is compiled into each binary: plies runs the tactile methods,
# plies-torch also the image methods (the ResNet-18, through plies::reproduce).
add_executable(plies main.cpp cmd_trials.cpp)
plies_target_defaults(plies)
target_compile_definitions(plies PRIVATE PLIES_CLI_WITH_TORCH=0
                                         PLIES_TORCH_BUILT_AT="${PROJECT_BINARY_DIR}/plies-torch")
target_link_libraries(plies PRIVATE plies_cli_base)

add_executable(plies_torch main.cpp cmd_trials.cpp
  cmd_cv.cpp cmd_train.cpp cmd_evaluate.cpp cmd_predict.cpp  # classical and deep models
  cmd_export.cpp                                             # TorchScript and native files
  cmd_sweep.cpp                                              # ablation sweeps (MPI)
  cmd_reproduce.cpp)                                         # the main job (the pipeline: reproduce/)
plies_target_defaults(plies_torch)
target_compile_definitions(plies_torch PRIVATE PLIES_CLI_WITH_TORCH=1)
target_link_libraries(plies_torch PRIVATE plies_cli_base plies::train plies::train_deep plies::sweep plies::reproduce)

set_target_properties(plies plies_torch PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
set_target_properties(plies_torch PROPERTIES OUTPUT_NAME plies-torch)
add_dependencies(plies plies_torch)  # building plies builds the binary it hands off to
