plies_add_test(test_core SOURCES test_dataset_store.cpp test_csv.cpp DEPS plies::core HDF5::HDF5)
plies_add_test(test_plot SOURCES test_plot.cpp DEPS plies::plot)
plies_add_test(test_metrics_splits SOURCES test_metrics.cpp test_splits.cpp DEPS plies::core)
