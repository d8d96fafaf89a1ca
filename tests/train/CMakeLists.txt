
plies_add_test(test_deep SOURCES test_deep.cpp DEPS plies::train_deep)
plies_add_test(test_sweep SOURCES test_sweep.cpp DEPS plies::sweep)
plies_add_test(test_cv SOURCES test_cv.cpp DEPS plies::train)
