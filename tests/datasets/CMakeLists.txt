plies_add_test(test_importers SOURCES test_importers.cpp DEPS plies::datasets)
