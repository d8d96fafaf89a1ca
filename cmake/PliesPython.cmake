# The Python module (python/): found here, before the folders are added,
# because the static plies libraries it links into a shared object must then
# be compiled position-independent.
#
# Debian's interpreter, not the first python3 on PATH: a pyenv shim there has
# neither NumPy nor the python3-dev headers this module is built against, and
# `import plies` must work from /usr/bin/python3.
if(NOT DEFINED Python3_EXECUTABLE AND EXISTS /usr/bin/python3)
  set(Python3_EXECUTABLE /usr/bin/python3 CACHE FILEPATH "The Python the plies module is built for")
endif()
find_package(Python3 COMPONENTS Interpreter Development.Module QUIET)
if(Python3_FOUND)
  find_package(pybind11 2.6 CONFIG QUIET)  # Debian pybind11-dev; finds Python through Python3_* above
endif()
set(_plies_python_default OFF)
# Not in a fuzz build: its sanitizer-instrumented module would not load into
# an uninstrumented python3.
if(Python3_FOUND AND pybind11_FOUND AND NOT PLIES_BUILD_FUZZ)
  set(_plies_python_default ON)
endif()
option(PLIES_BUILD_PYTHON "Build the Python module (python/): on when pybind11 and Python 3 dev are found"
       ${_plies_python_default})
if(PLIES_BUILD_PYTHON)
  if(NOT (Python3_FOUND AND pybind11_FOUND))
    message(FATAL_ERROR "PLIES_BUILD_PYTHON is ON but pybind11 (pybind11-dev) or Python 3 dev (python3-dev) is missing")
  endif()
  # The plies static libraries end up inside a shared object. Executables
  # are PIE already (Debian's GCC defaults to -pie), so this changes -fPIE to
  # -fPIC. -fPIC alone lets every global function be interposed, so GCC stops
  # inlining calls between them inside a file: bench_engine's GRU push got 6 %
  # slower. -fno-semantic-interposition gives that back (nothing in plies is
  # meant to be interposed); python/README.md has the figures.
  set(CMAKE_POSITION_INDEPENDENT_CODE ON)
  add_compile_options($<$<COMPILE_LANGUAGE:C,CXX>:-fno-semantic-interposition>)
  message(STATUS "plies: Python module for ${Python3_EXECUTABLE} (pybind11 ${pybind11_VERSION})")
endif()
