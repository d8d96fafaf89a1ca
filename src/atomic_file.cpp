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
  if (target_.empty()) throw UsageError("the output path is empty");
  target_ = output_target(target_);
  temp_ = temporary_beside(target_);
  remove_dead_temporaries(target_);
  live_ = register_temporary(temp_);
}

AtomicOutput::~AtomicOutput() {
  if (!committed_) std::remove(temp_.c_str());
  release_temporary(live_);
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

void check_outputs_spare_inputs(const std::vector<NamedPath>& outputs, const std::vector<std::string>& inputs,
                                bool folders_exist) {
  const auto same_file = [](const std::string& a, const std::string& b) {
    // equivalent() needs both files to exist; two new outputs compare by path.
    std::error_code ec, ea, eb;
    if (a == b || std::filesystem::equivalent(a, b, ec)) return true;
    const auto ca = std::filesystem::weakly_canonical(a, ea), cb = std::filesystem::weakly_canonical(b, eb);
    return !ea && !eb && ca == cb;
  };
  for (std::size_t i = 0; i < outputs.size(); ++i) {
    const auto& out = outputs[i];
    if (out.path.empty()) continue;
    try {
      output_target(out.path);
    } catch (const Error& e) {
      throw UsageError(out.option + " " + e.what());
    }
    if (folders_exist) try {
        temporary_beside(out.path);  // the folder exists, and the name leaves room for the temporary
      } catch (const Error& e) {
        throw Error(std::string(e.what()) + " (" + out.option + ")");
      }
    for (std::size_t k = 0; k < i; ++k)
      if (!outputs[k].path.empty() && same_file(outputs[k].path, out.path))
        throw UsageError(outputs[k].option + " and " + out.option + " both name " + out.path + "; give each its own file");
    for (const auto& in : inputs) {
      std::error_code ec;
      if (!in.empty() && std::filesystem::equivalent(out.path, in, ec))
        throw UsageError(out.option + " " + out.path + " is an input of this command" +
                         (in == out.path ? std::string() : " (" + in + ")") +
                         "; writing it would destroy it: choose another path");
    }
  }
}

void check_output_folder(const std::string& option, const std::string& dir) {
  std::error_code ec;
  if (std::filesystem::exists(dir, ec) && !std::filesystem::is_directory(dir, ec))
    throw UsageError(option + " " + dir + " is a file, expected a folder");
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
