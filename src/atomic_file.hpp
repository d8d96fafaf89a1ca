// Atomic output: write to a temporary file beside the target, then rename.
// A killed or failed write leaves no partial file and never damages an
// existing one (rename(2) is atomic within a file system). The temporary a
// killed writer leaves (".NAME.tmp.PID") is removed by the next writer of the
// same target.
#pragma once

#include <string>
#include <vector>

#include "src/dead_temporaries.hpp"  // remove_dead_temporaries, which the constructor calls

namespace plies {

class AtomicOutput {
 public:
  // `target` is the final path (a symlink: its file); the temporary lives in
  // the same directory. Refuses a target that exists and is not a regular
  // file. Clears the dead temporaries of `target` (src/dead_temporaries.hpp).
  explicit AtomicOutput(std::string target);
  ~AtomicOutput();  // removes the temporary unless commit() succeeded
  AtomicOutput(const AtomicOutput&) = delete;
  AtomicOutput& operator=(const AtomicOutput&) = delete;

  const std::string& temp_path() const { return temp_; }
  const std::string& target() const { return target_; }
  // fsyncs the temporary and renames it onto the target. Throws plies::Error.
  void commit();

 private:
  std::string target_;
  std::string temp_;
  int live_ = -1;  // its slot among the temporaries a signal removes (src/dead_temporaries.hpp)
  bool committed_ = false;
};

// A command's output must never replace one of its own inputs (`predict
// model.plies data.h5 -o data.h5` would destroy the data). Throws UsageError
// naming the option when an output path is the same file as an input
// (hard links and symlinks included); empty paths are skipped. Commands call
// it before any work. `outputs`: {option, path}; `inputs`: files read.
struct NamedPath {
  std::string option, path;
};
// Also, before any work: an output that exists and is not a regular file (a
// FIFO, a device: the final rename would replace it) is a UsageError, and
// with `folders_exist` an output whose folder does not exist, or whose name
// leaves no room for its temporary, is an Error (a command that makes its own
// output folder passes false).
void check_outputs_spare_inputs(const std::vector<NamedPath>& outputs, const std::vector<std::string>& inputs,
                                bool folders_exist = true);

// Throws UsageError when an output folder option names an existing file
// (`--report data.h5`), before any work.
void check_output_folder(const std::string& option, const std::string& dir);

// Writes `text` to `path` atomically (a report, a JSON result). Throws plies::Error.
void write_text_atomic(const std::string& path, const std::string& text);

}  // namespace plies
