add_executable(plies main.cpp cmd_import.cpp cmd_info.cpp)
plies_target_defaults(plies)
target_link_libraries(plies PRIVATE plies::datasets plies::core CLI11::CLI11 nlohmann_json::nlohmann_json)
# Put the binary at the top of the build tree: ./build/plies
set_target_properties(plies PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
# Classical models: cv, train, evaluate, predict (issue 4 part A).
target_sources(plies PRIVATE cmd_cv.cpp cmd_train.cpp cmd_evaluate.cpp cmd_predict.cpp)
target_link_libraries(plies PRIVATE plies::train plies::plot)
target_sources(plies PRIVATE cmd_simulate.cpp cmd_plot.cpp)  # simulator + plots (issue 3)
target_sources(plies PRIVATE cmd_export.cpp)  # deep models (issue 5)
target_link_libraries(plies PRIVATE plies::train_deep)
target_sources(plies PRIVATE cmd_sweep.cpp)  # ablation sweeps (issue 7)
target_link_libraries(plies PRIVATE plies::sweep)
target_sources(plies PRIVATE cmd_run.cpp)  # the 400 Hz engine loop (issue 6)
target_sources(plies PRIVATE cmd_trials.cpp)  # grasp-policy trials (issue 8)
target_link_libraries(plies PRIVATE plies::policy)
target_sources(plies PRIVATE cmd_reproduce.cpp)  # the main job: every table of the reference work
