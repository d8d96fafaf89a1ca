plies_add_test(test_importers SOURCES test_importers.cpp DEPS plies::datasets)
# The simulator; its CLI tests run the real binary, so build it first.
plies_add_test(test_simulator SOURCES test_simulator.cpp DEPS plies::datasets)
plies_test_runs_cli(test_simulator)
plies_add_test(test_sequences SOURCES test_sequences.cpp DEPS plies::datasets)
# The simulated webcam (datasets/camera.hpp).
plies_add_test(test_camera SOURCES test_camera.cpp DEPS plies::datasets)
