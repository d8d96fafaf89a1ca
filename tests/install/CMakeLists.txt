# cmake --install into a temporary prefix, then a separate project builds
# against it with find_package(plies) and pkg-config (install_test.sh).
add_test(NAME install.find_package_pkg_config
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/install_test.sh ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR} ${PLIES_DATA_DIR})
set_tests_properties(install.find_package_pkg_config PROPERTIES TIMEOUT 600 LABELS install)
set_tests_properties(install.find_package_pkg_config PROPERTIES ENVIRONMENT "PLIES_CMAKE=${CMAKE_COMMAND}")
