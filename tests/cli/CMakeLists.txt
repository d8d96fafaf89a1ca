# These tests run the real binary; build it first.
plies_add_test(test_cli_import_info SOURCES test_cli_import_info.cpp DEPS nlohmann_json::nlohmann_json)
add_dependencies(test_cli_import_info plies)
plies_add_test(test_cli_classical SOURCES test_cli_classical.cpp DEPS nlohmann_json::nlohmann_json)
add_dependencies(test_cli_classical plies)
plies_add_test(test_cli_sweep SOURCES test_cli_sweep.cpp DEPS nlohmann_json::nlohmann_json)
add_dependencies(test_cli_sweep plies)
plies_add_test(test_cli_sensor SOURCES test_cli_sensor.cpp DEPS plies::sensor plies::core nlohmann_json::nlohmann_json)
add_dependencies(test_cli_sensor plies)
# Issue 20: the bad-input table of docs/robustness.md, from the real binary's messages.
plies_add_test(test_cli_bad_inputs SOURCES test_cli_bad_inputs.cpp DEPS plies::core)
add_dependencies(test_cli_bad_inputs plies plies_torch)
