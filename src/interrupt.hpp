// A cooperative stop for long work run inside another program's process
// (Python's Ctrl-C during plies.train or plies.cv): a flag that a signal
// handler sets and the long loops poll between batches, folds and trees.
// The CLI does not set it: Ctrl-C ends a plies command, and its temporaries
// are removed by the next run (src/dead_temporaries.hpp).
#pragma once

#include <atomic>
#include <stdexcept>

namespace plies {

// Thrown where the flag is polled; the caller that set the flag catches it.
class Interrupted : public std::runtime_error {
 public:
  Interrupted() : std::runtime_error("interrupted") {}
};

// Lock-free, so a signal handler may set it.
inline std::atomic<bool>& stop_requested() {
  static std::atomic<bool> flag{false};
  return flag;
}

inline void throw_if_stop_requested() {
  if (stop_requested().load(std::memory_order_relaxed)) throw Interrupted();
}

}  // namespace plies
