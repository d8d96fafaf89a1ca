# The grasp policies, the trial world, trial scoring and `plies trials` (issue 8).
plies_add_test(test_policy SOURCES test_policy.cpp DEPS plies::policy plies::train plies::datasets plies::core)
add_dependencies(test_policy plies)  # its CLI tests run the binary
