// Where a command reads a whole file (a model, a dataset), the path must name
// a regular file. Checked before it is opened: a directory's size reads as
// 2^63 (an allocation of that fails as std::bad_alloc), and opening a FIFO
// blocks until someone writes to it.
#pragma once

#include <filesystem>
#include <string>

#include "src/error.hpp"

namespace plies {

// Throws Error "PATH: no such file" / "PATH: is a directory, not WHAT" /
// "PATH: not a regular file (a FIFO, socket or device), not WHAT" /
// "PATH: cannot read it (REASON)" when the path cannot be followed (a symlink
// loop, a folder without search permission: "no such file" would mislead).
inline void require_regular_file(const std::string& path, const std::string& what) {
  namespace fs = std::filesystem;
  std::error_code ec;
  const auto st = fs::status(path, ec);
  if (st.type() == fs::file_type::regular) return;
  if (ec && ec != std::errc::no_such_file_or_directory && ec != std::errc::not_a_directory)
    throw Error(path + ": cannot read it (" + ec.message() + ")");
  if (st.type() == fs::file_type::not_found || st.type() == fs::file_type::none || ec)
    throw Error(path + ": no such file");
  if (st.type() == fs::file_type::directory) throw Error(path + ": is a directory, not " + what);
  throw Error(path + ": not a regular file (a FIFO, socket or device), not " + what);
}

}  // namespace plies
