# The grasp policies, the trial world, trial scoring and `plies trials` (issue 8).
plies_add_test(test_policy SOURCES test_policy.cpp DEPS plies::policy plies::train plies::datasets plies::core)
plies_test_runs_cli(test_policy)  # its CLI tests run the binary
# The image policies and the trial world's webcam, with a small real frame
# classifier of its own (no LibTorch: policy/ reads frames through an interface).
plies_add_test(test_image_policy SOURCES test_image_policy.cpp DEPS plies::policy plies::datasets plies::core)
