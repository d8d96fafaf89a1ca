// A terminal progress bar for long work: "label [=====>    ] 42/100 12.3/s ETA 4s".
// Draws on stderr only when stderr is a terminal, at most 10 times a second,
// so logs and CI output stay clean. Thread-safe `advance`.
#pragma once

#include <atomic>
#include <chrono>
#include <cstddef>
#include <mutex>
#include <string>

namespace plies {

class Progress {
 public:
  Progress(std::string label, std::size_t total, std::string unit = "");
  ~Progress();  // finishes the line
  void advance(std::size_t n = 1);
  void set_suffix(std::string s);  // e.g. "loss 0.31 acc 0.92"
  void finish();
  static bool enabled();  // stderr is a terminal and PLIES_NO_PROGRESS is unset

 private:
  void draw(bool final);
  std::string label_, unit_, suffix_;
  std::size_t total_;
  std::atomic<std::size_t> done_{0};
  std::chrono::steady_clock::time_point start_, last_draw_;
  std::mutex mu_;
  bool finished_ = false;
  bool enabled_;
};

}  // namespace plies
