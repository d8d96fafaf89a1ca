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
# Every benchmark binary's --help says what it measures (its name first,
# then Google Benchmark's flags), and an unknown flag is a usage error, exit 2.
foreach(bench bench_classical_train bench_cv bench_deep_train bench_engine bench_hdf5_read bench_knn
        bench_resnet bench_sensor_parse bench_simulate bench_sweep)
  if(TARGET ${bench})
    add_test(NAME bench.usage.${bench}
             COMMAND bash -c "\"$0\" --help | grep -q '^${bench}' && \"$0\" --benchmark_filter=x --no-such-flag >/dev/null 2>&1; test $? -eq 2"
                     $<TARGET_FILE:${bench}>)
    set_tests_properties(bench.usage.${bench} PROPERTIES TIMEOUT 60 LABELS bench)
  endif()
endforeach()
