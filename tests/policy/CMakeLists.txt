# The grasp policies, the trial world, trial scoring and `plies trials` (issue 8).
plies_add_test(test_policy SOURCES test_policy.cpp DEPS plies::policy plies::train plies::datasets plies::core)
plies_test_runs_cli(test_policy)  # its CLI tests run the binary
