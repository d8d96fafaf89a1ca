// Shared by the fuzz targets: the input as a file (the readers under test
// take paths, as plies does), and the rule every target checks: a bad input
// is a plies::Error or plies::UsageError, never a crash, a hang or another
// exception (libFuzzer reports an escaping exception as a crash).
#pragma once

#include <unistd.h>

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <string>

#include "src/error.hpp"

namespace plies::fuzz {

// A directory of this process's own under $TMPDIR (or /tmp).
inline const std::filesystem::path& work_dir() {
  static const std::filesystem::path d = [] {
    auto p = std::filesystem::temp_directory_path() / ("plies_fuzz_" + std::to_string(::getpid()));
    std::filesystem::create_directories(p);
    return p;
  }();
  return d;
}

inline void write_file(const std::filesystem::path& p, const uint8_t* data, std::size_t n) {
  FILE* f = std::fopen(p.c_str(), "wb");
  if (!f) std::abort();  // the harness's own failure, not the target's
  if (n && std::fwrite(data, 1, n, f) != n) std::abort();
  std::fclose(f);
}

// Runs f(); the two plies error types are the expected outcome of bad input.
template <class F>
void expect_plies_error(F&& f) {
  try {
    f();
  } catch (const plies::Error&) {
  } catch (const plies::UsageError&) {
  }
}

}  // namespace plies::fuzz
