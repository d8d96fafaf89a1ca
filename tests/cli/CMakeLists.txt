# These tests run the real binary; build it first.
plies_add_test(test_cli_import_info SOURCES test_cli_import_info.cpp DEPS nlohmann_json::nlohmann_json)
add_dependencies(test_cli_import_info plies)
