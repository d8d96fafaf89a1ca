# These tests run the real binary; build it first.
plies_add_test(test_cli_import_info SOURCES test_cli_import_info.cpp DEPS nlohmann_json::nlohmann_json)
add_dependencies(test_cli_import_info plies)
plies_add_test(test_cli_classical SOURCES test_cli_classical.cpp DEPS plies::core nlohmann_json::nlohmann_json)
add_dependencies(test_cli_classical plies plies_torch)
plies_add_test(test_cli_sweep SOURCES test_cli_sweep.cpp DEPS nlohmann_json::nlohmann_json)
add_dependencies(test_cli_sweep plies)
# The simulated webcam and camera frames (issue 17): simulate --camera, h5py, plot frames, import --frames.
plies_add_test(test_cli_camera SOURCES test_cli_camera.cpp DEPS plies::datasets plies::core opencv_core opencv_imgcodecs)
add_dependencies(test_cli_camera plies)
plies_add_test(test_cli_sensor SOURCES test_cli_sensor.cpp DEPS plies::sensor plies::core nlohmann_json::nlohmann_json)
add_dependencies(test_cli_sensor plies)
# Issue 20: the bad-input table of docs/robustness.md, from the real binary's messages.
plies_add_test(test_cli_bad_inputs SOURCES test_cli_bad_inputs.cpp DEPS plies::core)
add_dependencies(test_cli_bad_inputs plies plies_torch)
# Issue 20, "no data lost": every writer killed with SIGKILL (the shim kills at a chosen file operation).
add_library(plies_kill_shim MODULE kill_shim.cpp)
target_link_libraries(plies_kill_shim PRIVATE ${CMAKE_DL_LIBS})
# Preloaded into the binary under test: never instrumented (a sanitizer build's flags are directory-wide).
set_target_properties(plies_kill_shim PROPERTIES COMPILE_OPTIONS "" LINK_OPTIONS "")
plies_add_test(test_cli_kill SOURCES test_cli_kill.cpp DEPS plies::core plies::infer nlohmann_json::nlohmann_json)
target_compile_definitions(test_cli_kill PRIVATE PLIES_KILL_SHIM="$<TARGET_FILE:plies_kill_shim>")
add_dependencies(test_cli_kill plies plies_torch plies_kill_shim)
