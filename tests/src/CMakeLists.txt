plies_add_test(test_core SOURCES test_dataset_store.cpp test_csv.cpp DEPS plies::core HDF5::HDF5)
