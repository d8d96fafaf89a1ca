# The reproduce library (report tables, verdicts, options) and `plies reproduce` end to end.
plies_add_test(test_reproduce SOURCES test_reproduce.cpp DEPS plies::reproduce plies::core)
plies_test_runs_cli(test_reproduce)  # its end-to-end case runs the binary
