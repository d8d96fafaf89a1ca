// The 400 Hz controller loop skeleton shared by `plies run` and the grasp
// policy: release tick i at t0 + i * period on an absolute deadline
// (clock_nanosleep TIMER_ABSTIME on CLOCK_MONOTONIC, so a late tick never
// shifts the later ones), run the work, and record how long it took.
//
//   plies::LoopStats st = plies::run_periodic(400.0, ticks, [&](uint64_t i) {
//     read_sensor(r); eng.push(r, p); act(p);
//   });
//   st.compute.percentile(0.99)    // ns the work took
//   st.response.percentile(0.999)  // ns from release to done (wake-up jitter + work)
//   st.misses                      // ticks done after the next release
//
// Everything here is allocation-free after construction; `tick` is any
// callable (a template, no std::function). POSIX only.
#pragma once

#include <atomic>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>
#include <time.h>

#include <array>
#include <cerrno>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

namespace plies {

// Latency histogram with 2% relative resolution from 10 ns to ~100 s, fixed
// storage. Percentiles are bucket upper bounds (clamped to the exact max).
class LatencyHistogram {
 public:
  static constexpr int kBuckets = 1200;
  void add(int64_t ns) noexcept {
    if (ns < 1) ns = 1;
    ++counts_[std::size_t(bucket(ns))];
    ++n_;
    sum_ += double(ns);
    if (ns > max_) max_ = ns;
  }
  uint64_t count() const noexcept { return n_; }
  int64_t max() const noexcept { return max_; }
  double mean() const noexcept { return n_ ? sum_ / double(n_) : 0.0; }
  // q in [0, 1]; 0 if empty.
  int64_t percentile(double q) const noexcept {
    if (n_ == 0) return 0;
    const double want = q * double(n_);
    uint64_t acc = 0;
    for (int b = 0; b < kBuckets; ++b) {
      acc += counts_[std::size_t(b)];
      if (double(acc) >= want && acc > 0) {
        const auto hi = int64_t(std::ceil(10.0 * std::pow(kGrowth, b + 1)));
        return hi < max_ ? hi : max_;
      }
    }
    return max_;
  }
  void clear() noexcept { *this = LatencyHistogram(); }
  // Adds every sample of `o` (e.g. the loops of several grasp attempts).
  void merge(const LatencyHistogram& o) noexcept {
    for (int b = 0; b < kBuckets; ++b) counts_[std::size_t(b)] += o.counts_[std::size_t(b)];
    n_ += o.n_;
    sum_ += o.sum_;
    if (o.max_ > max_) max_ = o.max_;
  }

 private:
  static constexpr double kGrowth = 1.02;
  static int bucket(int64_t ns) noexcept {
    const int b = ns <= 10 ? 0 : int(std::log(double(ns) / 10.0) / std::log(kGrowth));
    return b < 0 ? 0 : (b >= kBuckets ? kBuckets - 1 : b);
  }
  std::array<uint64_t, kBuckets> counts_{};
  uint64_t n_ = 0;
  double sum_ = 0;
  int64_t max_ = 0;
};

struct LoopStats {
  uint64_t ticks = 0;
  uint64_t misses = 0;       // ticks whose work finished after the next tick's release
  LatencyHistogram compute;  // ns inside tick()
  LatencyHistogram response; // ns from release to the end of tick()
  double wall_s = 0;
  uint64_t worst_tick = 0;   // the tick of the longest response
  uint64_t miss_events = 0;  // runs of consecutive misses (one stall makes several ticks late)

  // Accumulates another loop's statistics (worst_tick keeps this loop's).
  void merge(const LoopStats& o) noexcept {
    ticks += o.ticks;
    misses += o.misses;
    miss_events += o.miss_events;
    compute.merge(o.compute);
    response.merge(o.response);
    wall_s += o.wall_s;
  }
};

inline int64_t monotonic_ns() noexcept {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

// The CPUs this process may run on (its affinity mask), ascending; empty if
// the mask cannot be read.
inline std::vector<int> allowed_cpus() {
  cpu_set_t set;
  CPU_ZERO(&set);
  std::vector<int> v;
  if (sched_getaffinity(0, sizeof set, &set) == 0)
    for (int c = 0; c < CPU_SETSIZE; ++c)
      if (CPU_ISSET(c, &set)) v.push_back(c);
  return v;
}

// Optional real-time setup: SCHED_FIFO at `priority`, memory locked, pinned
// to `cpu` (-1: no pinning). Returns "" or what could not be done (the loop
// still runs without it).
inline std::string realtime_setup(bool fifo, int priority, int cpu) {
  std::string failed;
  if (cpu >= 0) {
    cpu_set_t set;
    CPU_ZERO(&set);
    CPU_SET(cpu, &set);
    if (pthread_setaffinity_np(pthread_self(), sizeof set, &set) != 0) failed += "cpu affinity; ";
  }
  if (fifo) {
    sched_param sp{};
    sp.sched_priority = priority;
    if (pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp) != 0) failed += "SCHED_FIFO; ";
    if (mlockall(MCL_CURRENT | MCL_FUTURE) != 0) failed += "mlockall; ";
  }
  return failed;
}

// Runs tick(i) for i in [0, ticks) at rate_hz, releases on absolute
// deadlines. `stop` (may be null) ends the loop early when it becomes true.
// spin_ns > 0: sleep until spin_ns before each release, then busy-wait to
// it, which hides the kernel's wake-up latency (milliseconds on a loaded,
// non-real-time kernel) at the cost of spin_ns of CPU per period.
template <class Tick>
LoopStats run_periodic(double rate_hz, uint64_t ticks, Tick&& tick, const std::atomic<bool>* stop = nullptr,
                       int64_t spin_ns = 0) {
  LoopStats st;
  const auto period = int64_t(1e9 / rate_hz);
  const int64_t start = monotonic_ns() + period;  // first release one period from now
  bool last_missed = false;
  for (uint64_t i = 0; i < ticks; ++i) {
    if (stop && *stop) break;
    const int64_t release = start + int64_t(i) * period;
    const int64_t wake = release - spin_ns;
    timespec ts{time_t(wake / 1000000000LL), long(wake % 1000000000LL)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
    if (spin_ns > 0)
      while (monotonic_ns() < release) {
      }
    const int64_t t0 = monotonic_ns();
    tick(i);
    const int64_t t1 = monotonic_ns();
    st.compute.add(t1 - t0);
    if (t1 - release > st.response.max()) st.worst_tick = i;
    st.response.add(t1 - release);
    if (t1 > release + period) {
      if (!last_missed) ++st.miss_events;
      ++st.misses;
      last_missed = true;
    } else {
      last_missed = false;
    }
    ++st.ticks;
  }
  st.wall_s = double(monotonic_ns() - start) * 1e-9;
  return st;
}

}  // namespace plies
