# Tests mirror the source tree: tests/<folder> tests <folder>/.
add_subdirectory(src)
add_subdirectory(datasets)
add_subdirectory(models)
add_subdirectory(infer)
add_subdirectory(train)
add_subdirectory(cli)
add_subdirectory(policy)
add_subdirectory(reproduce)
if(PLIES_SANITIZE STREQUAL "")
  add_subdirectory(install)  # cmake --install + find_package(plies) + pkg-config, from a separate project
endif()
if(TARGET plies_classifier_node)
  add_subdirectory(ros)    # the ROS 1 node against a real roscore
endif()
add_subdirectory(sensor)
if(PLIES_BUILD_PYTHON)
  add_subdirectory(python)  # the pytest suite of python/
endif()
if(TARGET bench_soak)
  # The soak (bench/bench_soak.cpp, docs/robustness.md) stays runnable: a few
  # seconds of every model kind at 400 Hz; it exits 1 on any allocation in push or reset.
  add_test(NAME bench.soak_smoke COMMAND bench_soak --minutes 0.05)
  set_tests_properties(bench.soak_smoke PROPERTIES TIMEOUT 120 LABELS bench)
endif()
