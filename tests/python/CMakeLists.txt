# The Python module's tests: pytest (Debian's python3-pytest) under Debian's
# python3, with PYTHONPATH at the built package. One setup test trains the
# models they share with the real CLI (make_models.py, a CTest fixture);
# each test file is then its own CTest entry.
add_executable(plies_py_engine_ref engine_ref.cpp)  # the C++ engine's outputs, for the bit-for-bit comparison
plies_target_defaults(plies_py_engine_ref)
target_link_libraries(plies_py_engine_ref PRIVATE plies::infer plies::core)
add_dependencies(plies_py_engine_ref plies plies_python)  # the tests drive the CLI and import the module

set(_fixture ${CMAKE_CURRENT_BINARY_DIR}/fixture)
set(_env
  PYTHONPATH=${PLIES_PYTHON_DIR}
  PLIES_BIN=${PROJECT_BINARY_DIR}/plies
  PLIES_DATA_DIR=${PLIES_DATA_DIR}
  PLIES_ENGINE_REF=$<TARGET_FILE:plies_py_engine_ref>
  PLIES_PY_FIXTURE=${_fixture}
  PLIES_NO_PROGRESS=1
  PYTHONDONTWRITEBYTECODE=1)  # no __pycache__ in the source tree

add_test(NAME python_fixture_models
         COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/make_models.py ${_fixture}
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(python_fixture_models PROPERTIES FIXTURES_SETUP plies_python_models ENVIRONMENT "${_env}")

foreach(t engine dataset errors train)
  add_test(NAME python_${t}
           COMMAND ${Python3_EXECUTABLE} -m pytest -q -p no:cacheprovider ${CMAKE_CURRENT_SOURCE_DIR}/test_${t}.py
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  set_tests_properties(python_${t} PROPERTIES FIXTURES_REQUIRED plies_python_models ENVIRONMENT "${_env}")
endforeach()

# bench/python_push.py runs end to end (a short run; figures are not checked:
# timings on this shared machine are not a test).
add_test(NAME python_bench_push_smoke
         COMMAND ${Python3_EXECUTABLE} ${PROJECT_SOURCE_DIR}/bench/python_push.py ${_fixture}/gru.plies
                 ${_fixture}/slip.h5 --episodes 1 --rounds 2
         WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
set_tests_properties(python_bench_push_smoke PROPERTIES FIXTURES_REQUIRED plies_python_models ENVIRONMENT "${_env}"
                     PASS_REGULAR_EXPRESSION "\"ratio_push\": [0-9.]+")
