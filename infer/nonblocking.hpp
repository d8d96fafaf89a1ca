// PLIES_NONBLOCKING marks a function a 400 Hz control loop calls: it must not
// allocate, lock, or make a system call, however deep. Under clang >= 20 it is
// [[clang::nonblocking]], and a RealtimeSanitizer build (-DPLIES_SANITIZE=realtime,
// scripts/sanitize.sh) aborts on any such call made while one runs; elsewhere
// it is nothing. The allocation-counting tests (test_engine_alloc) check the
// same promise by another means.
#pragma once

#if defined(__clang__) && defined(__has_cpp_attribute)
#if __has_cpp_attribute(clang::nonblocking)
#define PLIES_NONBLOCKING [[clang::nonblocking]]
#endif
#endif
#ifndef PLIES_NONBLOCKING
#define PLIES_NONBLOCKING
#endif
