# The real recordings that travel with the tree: data/NAME.tar.xz, each holding
# the folder NAME/, unpacked at configure time into ${PLIES_DATA_DIR}/NAME/
# (see data/README.md). An archive newer than its stamp, or a missing folder,
# is unpacked again from scratch; editing an archive re-runs CMake.

set(PLIES_DATA_DIR "${PROJECT_BINARY_DIR}/data")

function(plies_unpack_data name)
  set(archive "${PROJECT_SOURCE_DIR}/data/${name}.tar.xz")
  set(folder "${PLIES_DATA_DIR}/${name}")
  set(stamp "${PLIES_DATA_DIR}/.${name}.stamp")
  if(NOT EXISTS "${archive}")
    message(FATAL_ERROR "plies: ${archive} is missing (the real recordings ship in data/; see data/README.md)")
  endif()
  set_property(DIRECTORY "${PROJECT_SOURCE_DIR}" APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${archive}")
  if(NOT EXISTS "${stamp}" OR NOT IS_DIRECTORY "${folder}" OR "${archive}" IS_NEWER_THAN "${stamp}")
    message(STATUS "plies: unpacking data/${name}.tar.xz into ${folder}")
    file(REMOVE_RECURSE "${folder}")
    file(REMOVE "${stamp}")
    file(ARCHIVE_EXTRACT INPUT "${archive}" DESTINATION "${PLIES_DATA_DIR}")
    if(NOT IS_DIRECTORY "${folder}")
      message(FATAL_ERROR "plies: ${archive} does not hold the folder ${name}/")
    endif()
    file(TOUCH "${stamp}")
  endif()
endfunction()

plies_unpack_data(eflesh)
plies_unpack_data(japanese-vowels)
