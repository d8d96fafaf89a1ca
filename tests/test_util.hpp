// Small helpers every test folder uses: a per-process temporary file path and
// the largest elementwise difference of two float arrays.
#pragma once

#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <filesystem>
#include <string>

namespace plies::test {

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

}  // namespace plies::test
