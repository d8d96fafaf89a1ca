
plies_add_test(test_model_file SOURCES test_model_file.cpp DEPS plies::infer)
# Issue 20: every single-bit flip of knn, logreg, svm, forest, LSTM and CNN+LSTM files is "damaged".
plies_add_test(test_model_file_damage SOURCES test_model_file_damage.cpp DEPS plies::infer plies::models plies::core)
# The engine (issue 6): kernels, streaming, C API, vote (no LibTorch); allocation counting; LibTorch parity.
plies_add_test(test_engine SOURCES test_engine.cpp DEPS plies::infer plies::models plies::core)
add_dependencies(test_engine plies)  # its PliesRun test runs the binary
plies_add_test(test_engine_alloc SOURCES test_engine_alloc.cpp DEPS plies::infer plies::models plies::core)
plies_add_test(test_engine_parity SOURCES test_engine_parity.cpp DEPS plies::infer plies::train_deep)
