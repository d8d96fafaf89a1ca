# Sanitizer builds (issue 20; docs/robustness.md says what runs where).
#   -DPLIES_SANITIZE=address   AddressSanitizer + UndefinedBehaviorSanitizer (gcc or clang);
#                              UB aborts (-fno-sanitize-recover), so a test fails on the first one
#   -DPLIES_SANITIZE=thread    ThreadSanitizer (gcc or clang)
#   -DPLIES_SANITIZE=realtime  RealtimeSanitizer (clang >= 20, Debian's clang-22): every function
#                              marked PLIES_NONBLOCKING (infer/nonblocking.hpp: the engine's push and
#                              reset, the vote helper, their C API) aborts on an allocation, a lock
#                              or a system call made inside it, however deep
# Everything the build compiles is instrumented; LibTorch, HDF5 and libstdc++ are
# Debian's (not instrumented), so ASan and TSan see plies' own memory and threads.
# scripts/sanitize.sh configures, builds and runs each in its own folder.
set(PLIES_SANITIZE "" CACHE STRING "Sanitizer build: address (ASan+UBSan), thread (TSan) or realtime (RTSan, clang >= 20)")
set_property(CACHE PLIES_SANITIZE PROPERTY STRINGS "" address thread realtime)

if(PLIES_SANITIZE STREQUAL "")
  return()
elseif(PLIES_SANITIZE STREQUAL "address")
  set(_plies_sanitize_flags -fsanitize=address,undefined -fno-sanitize-recover=undefined)
elseif(PLIES_SANITIZE STREQUAL "thread")
  set(_plies_sanitize_flags -fsanitize=thread)
elseif(PLIES_SANITIZE STREQUAL "realtime")
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang" OR CMAKE_CXX_COMPILER_VERSION VERSION_LESS 20)
    message(FATAL_ERROR "PLIES_SANITIZE=realtime needs clang >= 20 (apt install clang-22 libclang-rt-22-dev; "
                        "configure with CC=clang-22 CXX=clang++-22); this is ${CMAKE_CXX_COMPILER_ID} ${CMAKE_CXX_COMPILER_VERSION}")
  endif()
  set(_plies_sanitize_flags -fsanitize=realtime)
else()
  message(FATAL_ERROR "PLIES_SANITIZE=${PLIES_SANITIZE}: expected address, thread or realtime")
endif()
if(PLIES_BUILD_FUZZ)
  message(FATAL_ERROR "PLIES_SANITIZE and PLIES_BUILD_FUZZ are separate builds (the fuzz build has ASan+UBSan already)")
endif()
add_compile_options(${_plies_sanitize_flags} -fno-omit-frame-pointer)
add_link_options(${_plies_sanitize_flags})
message(STATUS "plies: sanitizer build (${PLIES_SANITIZE}): ${_plies_sanitize_flags}")
