// Small helpers every test folder uses: a per-process temporary file path,
// the largest elementwise difference of two float arrays, and the message of
// the error a call throws.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <exception>
#include <filesystem>
#include <functional>
#include <string>

#include "src/error.hpp"

namespace plies::test {

// A sanitizer build (scripts/sanitize.sh) runs several times slower: it checks
// memory, threads and real-time safety, not time. Timing bounds hold elsewhere.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
inline constexpr bool kSanitized = true;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(realtime_sanitizer)
inline constexpr bool kSanitized = true;
#else
inline constexpr bool kSanitized = false;
#endif
#else
inline constexpr bool kSanitized = false;
#endif

// FOLDER/NAME under the temp directory, FOLDER made unique to this process
// (ctest runs test binaries in parallel) and created.
inline std::filesystem::path temp_file(const std::string& folder, const std::string& name) {
  auto d = std::filesystem::temp_directory_path() / (folder + "_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  return d / name;
}

inline float max_abs_diff(const float* a, const float* b, std::size_t n) {
  float m = 0;
  for (std::size_t i = 0; i < n; ++i) m = std::max(m, std::fabs(a[i] - b[i]));
  return m;
}

// What `f` throws: the message of plies' own errors (Error, UsageError);
// anything else (LibTorch's, std::bad_alloc) is marked, so a test that
// expects plies' message fails on it; "no error" when none.
inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  } catch (const UsageError& e) {
    return e.what();
  } catch (const std::exception& e) {
    return std::string("not a plies::Error: ") + e.what();
  }
  return "no error";
}

}  // namespace plies::test
