// The temporaries of atomic writers. Every atomic writer in plies
// (src/atomic_file's AtomicOutput, infer's write_model_file, sensor's
// Recorder) writes ".NAME.tmp.PID" beside its target and renames it; a writer
// killed before the rename leaves that file, never read as data but a whole
// file's bytes. Here: where the rename may go (output_target), the live
// temporaries a signal removes, and the dead ones the next writer removes.
// Header-only, so that infer/ (which may not link plies::core) shares it.
#pragma once

#include <signal.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>

#include "src/error.hpp"

namespace plies {

// The path an atomic writer renames onto. A symlink is written through (the
// link stays, its file gets the new bytes); anything else that exists and is
// not a regular file (a FIFO, a device, a link to one: `-o /dev/stdout`)
// would be replaced by the rename, so it is refused.
inline std::string output_target(const std::string& path) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const auto link = fs::symlink_status(path, ec);
  if (ec || link.type() == fs::file_type::not_found) return path;
  const auto st = fs::status(path, ec);
  if (link.type() == fs::file_type::symlink && st.type() == fs::file_type::not_found) {
    fs::path to = fs::read_symlink(path, ec);  // a dangling link: write the file it names
    if (ec) return path;
    if (to.is_relative()) to = fs::path(path).parent_path() / to;
    return to.string();
  }
  if (st.type() != fs::file_type::regular)
    throw Error(path + ": exists and is not a regular file (a " +
                (st.type() == fs::file_type::directory ? std::string("directory") : "FIFO, socket or device") +
                "); plies writes an output whole and renames it into place: give a file path");
  if (link.type() == fs::file_type::symlink) {
    const auto to = fs::canonical(path, ec);
    if (!ec) return to.string();
  }
  return path;
}

// The folder an output at `target` is written in. Throws Error when `target`
// names a folder or its folder does not exist (found before any work by
// check_outputs_spare_inputs, and again by the writer).
inline std::filesystem::path output_folder(const std::string& target) {
  const std::filesystem::path p(target);
  if (p.filename().empty()) throw Error(target + ": output path names a directory, expected a file");
  const auto dir = p.has_parent_path() ? p.parent_path() : std::filesystem::path(".");
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec))
    throw Error(target + ": output directory '" + dir.string() + "' does not exist");
  return dir;
}
// The temporary an atomic writer of `target` (already through output_target)
// writes: ".NAME.tmp.PID" in the target's own folder, so that the rename
// stays within one file system; the pid keeps concurrent writers of one
// target apart. Throws as output_folder, or when NAME is too long for it.
inline std::string temporary_beside(const std::string& target) {
  const auto dir = output_folder(target);
  const std::string file = std::filesystem::path(target).filename().string();
  const std::string name = "." + file + ".tmp." + std::to_string(::getpid());
  const std::size_t extra = name.size() - file.size();
  if (name.size() > 255)  // NAME_MAX of every Linux file system
    throw Error(target + ": a file name of " + std::to_string(file.size()) + " characters leaves no room for the " +
                std::to_string(extra) + " more of the temporary plies writes first; give a name of at most " +
                std::to_string(255 - extra));
  return (dir / name).string();
}

// The temporaries being written now, so that SIGINT, SIGTERM or SIGHUP (a
// user's Ctrl-C, a scheduler's kill) removes them before the process dies:
// a fixed table, filled and read without allocating, the handler only
// unlink(2)s. Writers call register_temporary / release_temporary (through
// LiveTemporary); the CLI calls remove_temporaries_on_interrupt() at start.
namespace detail {
inline constexpr int kLiveSlots = 64;
struct LiveSlot {
  std::atomic<int> state{0};  // 0 free, 1 being filled, 2 live
  char path[4096];
};
inline LiveSlot g_live[kLiveSlots];
inline void on_interrupt(int sig) {
  for (auto& s : g_live)
    if (s.state.load() == 2) ::unlink(s.path);
  ::signal(sig, SIG_DFL);
  ::raise(sig);
}
}  // namespace detail

// A slot for `path` (-1 if the table is full or the path too long: then only
// the next writer's remove_dead_temporaries clears it).
inline int register_temporary(const std::string& path) noexcept {
  if (path.size() >= sizeof(detail::LiveSlot::path)) return -1;
  for (int i = 0; i < detail::kLiveSlots; ++i) {
    int free = 0;
    auto& s = detail::g_live[i];
    if (!s.state.compare_exchange_strong(free, 1)) continue;
    std::memcpy(s.path, path.c_str(), path.size() + 1);
    s.state.store(2);
    return i;
  }
  return -1;
}
inline void release_temporary(int slot) noexcept {
  if (slot >= 0 && slot < detail::kLiveSlots) detail::g_live[slot].state.store(0);
}
struct LiveTemporary {
  int slot;
  explicit LiveTemporary(const std::string& path) : slot(register_temporary(path)) {}
  ~LiveTemporary() { release_temporary(slot); }
  LiveTemporary(const LiveTemporary&) = delete;
  LiveTemporary& operator=(const LiveTemporary&) = delete;
};

// Installs the handler for SIGINT, SIGTERM and SIGHUP where they are still at
// their default action (a command with its own handler stops gracefully and
// its writers' destructors remove their temporaries).
inline void remove_temporaries_on_interrupt() {
  for (int sig : {SIGINT, SIGTERM, SIGHUP}) {
    struct sigaction now {};
    if (::sigaction(sig, nullptr, &now) != 0 || now.sa_handler != SIG_DFL) continue;
    struct sigaction sa {};
    sa.sa_handler = detail::on_interrupt;
    sigemptyset(&sa.sa_mask);
    ::sigaction(sig, &sa, nullptr);
  }
}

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
