add_executable(plies main.cpp cmd_import.cpp cmd_info.cpp)
plies_target_defaults(plies)
target_link_libraries(plies PRIVATE plies::datasets plies::core CLI11::CLI11 nlohmann_json::nlohmann_json)
# Put the binary at the top of the build tree: ./build/plies
set_target_properties(plies PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR})
