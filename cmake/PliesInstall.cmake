# `cmake --install` and `cpack -G DEB` (docs/install.md). Included by the root
# CMakeLists.txt after the folders, since it names their targets.
#
# What a controller project gets:
#   bin/plies, bin/plies-torch                  the CLI (plies execs plies-torch from its own folder)
#   lib/libplies_infer.a                        the engine (static: nothing to find at run time)
#   lib/libplies_infer_c.so                     the C API alone, shared: for ctypes, Julia, Rust (an FFI)
#   include/plies/infer/*.hpp, plies_infer.h    C++ and C API, as in the tree
#   include/plies/src/error.hpp                 plies::Error, which Engine::open throws
#   lib/cmake/plies/pliesConfig*.cmake          find_package(plies) -> plies::infer
#   lib/pkgconfig/plies-infer.pc                the C API for Makefiles and meson
#   share/plies/examples/controller.c           the C loop to copy
#
# Headers keep the tree's layout under include/plies, so the engine's own
# `#include "infer/classical.hpp"` resolve there. plies::infer puts both
# include/plies and include on the include path: users write
# <plies/infer/engine.hpp> (recommended, cannot clash) or "infer/engine.hpp"
# (as infer/examples/controller.c does).
include(GNUInstallDirs)
include(CMakePackageConfigHelpers)

set(PLIES_INSTALL_CMAKEDIR "${CMAKE_INSTALL_LIBDIR}/cmake/plies")

# plies::infer, not plies::plies_infer, for find_package users (the tree's alias is the same name).
set_target_properties(plies_infer PROPERTIES EXPORT_NAME infer)
install(TARGETS plies_infer EXPORT pliesTargets
  ARCHIVE DESTINATION ${CMAKE_INSTALL_LIBDIR}
  INCLUDES DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/plies ${CMAKE_INSTALL_INCLUDEDIR})
# Every header of infer/: engine.hpp pulls in classical, deep_model, model_file
# and stream_kernels; vote, realtime_loop and latency_json are for controllers.
file(GLOB _plies_infer_headers CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/infer/*.hpp" "${PROJECT_SOURCE_DIR}/infer/*.h")
# Not in pliesTargets: C and C++ projects link the static plies::infer; an FFI
# opens the .so by name (libplies_infer_c.so, the namelink, or its soname).
install(TARGETS plies_infer_c LIBRARY DESTINATION ${CMAKE_INSTALL_LIBDIR})
install(FILES ${_plies_infer_headers} DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/plies/infer)
install(FILES "${PROJECT_SOURCE_DIR}/src/error.hpp" DESTINATION ${CMAKE_INSTALL_INCLUDEDIR}/plies/src)
install(FILES "${PROJECT_SOURCE_DIR}/infer/examples/controller.c" DESTINATION ${CMAKE_INSTALL_DATADIR}/plies/examples)

# The CLI. plies hands every LibTorch command to the plies-torch in its own
# folder first (cli/main.cpp), so the pair works from bin/ wherever it lands.
install(TARGETS plies plies_torch RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})

install(EXPORT pliesTargets NAMESPACE plies:: DESTINATION ${PLIES_INSTALL_CMAKEDIR})
configure_package_config_file("${CMAKE_CURRENT_LIST_DIR}/pliesConfig.cmake.in"
  "${PROJECT_BINARY_DIR}/pliesConfig.cmake" INSTALL_DESTINATION ${PLIES_INSTALL_CMAKEDIR}
  PATH_VARS CMAKE_INSTALL_BINDIR)
# 0.x: a minor release may change the engine's API, so only the same minor matches.
write_basic_package_version_file("${PROJECT_BINARY_DIR}/pliesConfigVersion.cmake"
  VERSION ${PROJECT_VERSION} COMPATIBILITY SameMinorVersion)
install(FILES "${PROJECT_BINARY_DIR}/pliesConfig.cmake" "${PROJECT_BINARY_DIR}/pliesConfigVersion.cmake"
  DESTINATION ${PLIES_INSTALL_CMAKEDIR})

# pkg-config: relocatable (prefix from the .pc file's own folder), since
# `cmake --install --prefix DIR` and cpack put it elsewhere than configured.
file(RELATIVE_PATH _plies_pc_up "/p/${CMAKE_INSTALL_LIBDIR}/pkgconfig" "/p")
set(PLIES_PC_PREFIX "\${pcfiledir}/${_plies_pc_up}")
configure_file("${CMAKE_CURRENT_LIST_DIR}/plies-infer.pc.in" "${PROJECT_BINARY_DIR}/plies-infer.pc" @ONLY)
install(FILES "${PROJECT_BINARY_DIR}/plies-infer.pc" DESTINATION ${CMAKE_INSTALL_LIBDIR}/pkgconfig)

# ---- cpack -G DEB ------------------------------------------------------------
set(CPACK_PACKAGE_NAME plies)
set(CPACK_PACKAGE_VENDOR "plies")
set(CPACK_PACKAGE_CONTACT "plies maintainers <plies@localhost>")
set(CPACK_DEBIAN_PACKAGE_MAINTAINER "plies maintainers <plies@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "tactile cloth-layer classification: training CLI and real-time inference engine")
# The long description; CPack puts the summary line above it and indents it for control.
set(CPACK_PACKAGE_DESCRIPTION "plies trains classifiers on ReSkin magnetometer-skin readings (how many
cloth layers a gripper holds) and runs them one reading at a time without
allocation. This package holds the plies and plies-torch commands, the
static engine library libplies_infer.a with its C and C++ headers, a CMake
package (find_package(plies) gives plies::infer) and plies-infer.pc.")
set(CPACK_DEBIAN_PACKAGE_SECTION science)
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
# Run-time libraries of the executables (LibTorch, HDF5, OpenCV...) from dpkg-shlibdeps;
# the engine's headers need nlohmann-json's, and pliesConfig.cmake finds it.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "nlohmann-json3-dev (>= 3.10)")
set(CPACK_DEBIAN_PACKAGE_RECOMMENDS "libopenblas0-pthread")  # LibTorch falls back to the slow reference BLAS without it
if(PLIES_NATIVE)
  message(STATUS "plies: PLIES_NATIVE=ON: an installed or packaged build runs only on CPUs like this one "
                 "(configure with -DPLIES_NATIVE=OFF for a package to share)")
endif()
include(CPack)
