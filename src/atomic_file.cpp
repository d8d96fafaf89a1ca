#include "src/atomic_file.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>

#include "src/error.hpp"

namespace plies {

AtomicOutput::AtomicOutput(std::string target) : target_(std::move(target)) {
  const std::filesystem::path p(target_);
  if (p.filename().empty()) throw Error(target_ + ": output path names a directory, expected a file");
  const auto dir = p.has_parent_path() ? p.parent_path() : std::filesystem::path(".");
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec))
    throw Error(target_ + ": output directory '" + dir.string() + "' does not exist");
  // pid makes concurrent writers to the same target not collide on the temporary.
  temp_ = (dir / ("." + p.filename().string() + ".tmp." + std::to_string(::getpid()))).string();
}

AtomicOutput::~AtomicOutput() {
  if (!committed_) std::remove(temp_.c_str());
}

void AtomicOutput::commit() {
  const int fd = ::open(temp_.c_str(), O_RDONLY);
  if (fd < 0) throw Error(target_ + ": temporary file vanished before commit: " + std::strerror(errno));
  ::fsync(fd);
  ::close(fd);
  if (std::rename(temp_.c_str(), target_.c_str()) != 0)
    throw Error(target_ + ": cannot rename temporary into place: " + std::strerror(errno));
  committed_ = true;
}

void write_text_atomic(const std::string& path, const std::string& text) {
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path(), std::ios::trunc | std::ios::binary);
    f << text;
    if (!f.flush()) throw Error(path + ": write failed");
  }
  out.commit();
}

}  // namespace plies
