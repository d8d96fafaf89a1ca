
plies_add_test(test_model_file SOURCES test_model_file.cpp DEPS plies::infer)
# Issue 20: every single-bit flip of knn, logreg, svm, forest, LSTM and CNN+LSTM files is "damaged".
plies_add_test(test_model_file_damage SOURCES test_model_file_damage.cpp DEPS plies::infer plies::models plies::core)
# The engine (issue 6): kernels, streaming, C API, vote (no LibTorch); allocation counting; LibTorch parity.
plies_add_test(test_engine SOURCES test_engine.cpp DEPS plies::infer plies::models plies::core)
plies_test_runs_cli(test_engine)  # its PliesRun test runs the binary
# It replaces malloc itself, which no sanitizer's runtime allows; the RTSan build checks the same promise.
if(PLIES_SANITIZE STREQUAL "")
  plies_add_test(test_engine_alloc SOURCES test_engine_alloc.cpp DEPS plies::infer plies::models plies::core)
endif()
plies_add_test(test_engine_parity SOURCES test_engine_parity.cpp DEPS plies::infer plies::train_deep)
