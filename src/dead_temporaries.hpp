// Temporaries of killed writers. Every atomic writer in plies (src/atomic_file's
// AtomicOutput, infer's write_model_file, sensor's Recorder) writes
// ".NAME.tmp.PID" beside its target and renames it; a writer killed before
// the rename leaves that file, never read as data but a whole file's bytes.
// Header-only, so that infer/ (which may not link plies::core) shares it.
#pragma once

#include <signal.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <filesystem>
#include <string>

namespace plies {

// Removes ".NAME.tmp.PID" beside `target` whose PID is no longer running on
// this machine. Errors are ignored.
inline void remove_dead_temporaries(const std::string& target) {
  const std::filesystem::path p(target);
  if (p.filename().empty()) return;
  const auto dir = p.has_parent_path() ? p.parent_path() : std::filesystem::path(".");
  const std::string prefix = "." + p.filename().string() + ".tmp.";
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.size() <= prefix.size() || name.compare(0, prefix.size(), prefix) != 0) continue;
    const std::string digits = name.substr(prefix.size());
    if (digits.find_first_not_of("0123456789") != std::string::npos || digits.size() > 9) continue;
    const long pid = std::atol(digits.c_str());
    std::error_code rm;
    if (pid > 0 && pid != long(::getpid()) && ::kill(pid_t(pid), 0) != 0 && errno == ESRCH)
      std::filesystem::remove(entry.path(), rm);
  }
}

}  // namespace plies
