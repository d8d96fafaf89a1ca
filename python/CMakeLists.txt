# python/: the `plies` Python package, a thin pybind11 adapter over the
# engine, the dataset store and the trainers (docs/python.md).
#
# Two extension modules so that `import plies` stays fast: _engine (infer +
# the HDF5 store, no LibTorch) loads at import; _train (cv and train, which
# link LibTorch, whose static initialisers cost 0.5-4 s) loads on the first
# plies.cv / plies.train (plies/__init__.py). The package is assembled in
# ${PROJECT_BINARY_DIR}/python: PYTHONPATH=build/python python3 -c 'import plies'.
set(PLIES_PYTHON_DIR ${PROJECT_BINARY_DIR}/python CACHE INTERNAL "")
set(_pkg ${PLIES_PYTHON_DIR}/plies)
configure_file(plies/__init__.py ${_pkg}/__init__.py COPYONLY)

pybind11_add_module(plies_py_engine MODULE engine_module.cpp)
plies_target_defaults(plies_py_engine)
target_link_libraries(plies_py_engine PRIVATE plies::infer plies::core)
set_target_properties(plies_py_engine PROPERTIES OUTPUT_NAME _engine LIBRARY_OUTPUT_DIRECTORY ${_pkg})

pybind11_add_module(plies_py_train MODULE train_module.cpp)
plies_target_defaults(plies_py_train)
target_link_libraries(plies_py_train PRIVATE plies::train plies::train_deep plies::core)
set_target_properties(plies_py_train PROPERTIES OUTPUT_NAME _train LIBRARY_OUTPUT_DIRECTORY ${_pkg})

add_custom_target(plies_python ALL DEPENDS plies_py_engine plies_py_train)
