// Helpers the benchmarks share: the median of timings, the memcpy
// bandwidth that sets the floor of anything that must touch every byte,
// settings from the environment, the peers' scripts and their failures, and
// the main() of the binaries that need more than BENCHMARK_MAIN.
#pragma once

#include <benchmark/benchmark.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <climits>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <optional>
#include <string>
#include <thread>
#include <vector>

namespace plies::bench {

// A bad setting: one line, exit 2, as the CLI's usage errors.
[[noreturn]] inline void usage_error(const std::string& message) {
  std::fprintf(stderr, "%s\n", message.c_str());
  std::exit(2);
}

// A whole number from the environment: `fallback` when unset, else one in
// [lo, hi]. atoll had read "abc" and "0" as an empty fixture (inf and NaN
// ratios, or an abort), "1e3" as 1 and "-1" as 2^64 - 1 readings.
inline long long env_whole(const char* name, long long fallback, long long lo, long long hi = LLONG_MAX) {
  const char* s = std::getenv(name);
  if (!s) return fallback;
  errno = 0;
  char* end = nullptr;
  const long long v = std::strtoll(s, &end, 10);
  if (*s == '\0' || *end != '\0' || errno == ERANGE || v < lo || v > hi)
    usage_error(std::string(name) + ": must be a whole number in [" + std::to_string(lo) + ", " +
                (hi == LLONG_MAX ? std::string("...") : std::to_string(hi)) + "], not '" + s + "'");
  return v;
}

// A peer's script, bench/<file> in the source tree this binary was built
// from (PLIES_SOURCE_DIR): the benchmarks run from their build tree, beside
// that source. Exits 2 naming the path when it is not there (a copied binary).
inline std::string peer_script(const char* file) {
  const std::string p = std::string(PLIES_SOURCE_DIR) + "/bench/" + file;
  std::error_code ec;
  if (!std::filesystem::exists(p, ec))
    usage_error(p + ": the peer's script is not there (run the benchmarks from the build tree of their source checkout)");
  return p;
}

// Wall-clock microseconds per reading of the loop that began at `t0`, as a
// plain counter: the rate-inverted counter it replaces printed 221 us as
// "221.259s", and it was CPU time beside wall-clock ratios.
inline void us_per_reading(benchmark::State& state, std::chrono::steady_clock::time_point t0,
                           double readings_per_iteration = 1) {
  const double us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  const double n = double(state.iterations()) * readings_per_iteration;
  state.counters["us_per_reading"] = n > 0 ? us / n : 0.0;
}

// PLIES_BENCH_THREADS: intra-op threads of the deep benchmarks (default: all cores).
inline int bench_threads() {
  return int(env_whole("PLIES_BENCH_THREADS", int(std::max(1u, std::thread::hardware_concurrency())), 1, 1024));
}

// Set when a benchmark's peer failed: the binary then exits 1 (see run_main).
inline bool& any_peer_failed() {
  static bool failed = false;
  return failed;
}

// Runs a peer's command line and returns its stdout, or nothing when it did
// not exit 0 (its stderr reaches ours, so the reason is on the terminal).
inline std::optional<std::string> run_peer(const std::string& cmd) {
  std::FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return std::nullopt;
  std::string out;
  char buf[4096];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  if (::pclose(p) != 0) return std::nullopt;
  return out;
}

// The number on the last line of a peer's output (the scripts print their
// median last).
inline double last_number(const std::string& out) {
  const auto last = out.find_last_not_of('\n');
  if (last == std::string::npos) return 0.0;
  const auto start = out.find_last_of('\n', last);
  return std::atof(out.c_str() + (start == std::string::npos ? 0 : start + 1));
}

// Marks `state` as an error instead of printing a ratio of 0 against a peer
// that did not run; the binary exits 1. Call before the benchmark loop.
inline void peer_failed(benchmark::State& state, const std::string& peer) {
  any_peer_failed() = true;
  state.SkipWithError((peer + " did not run (its message is above; scripts/setup.sh installs the Python peers): no ratio")
                          .c_str());
}

// `--help`: what this binary measures, against which peer, and its
// settings, then Google Benchmark's own flags (the library's list alone had
// said none of it). Called first in main(), before any setting is checked.
inline void help_if_asked(int argc, char** argv, const char* what) {
  for (int i = 1; i < argc; ++i)
    if (std::strcmp(argv[i], "--help") == 0 || std::strcmp(argv[i], "-h") == 0) {
      std::printf("%s\nbench/README.md has the figures and how to read them. Google Benchmark's flags:\n\n", what);
      std::fflush(stdout);
      int n = 2;
      char help[] = "--help";
      char* args[] = {argv[0], help, nullptr};
      benchmark::Initialize(&n, args);  // prints the flags and exits 0
      std::exit(0);
    }
}

// main() for the binaries that clean up after their run (they check their
// settings and peer scripts before it, so a usage error leaves nothing in
// /tmp): unknown flags are a
// usage error (a typo such as --benchmark_repetition=3 had run the default
// instead), and a failed peer makes the exit status 1.
template <class AfterRun>
int run_main(int argc, char** argv, AfterRun after_run) {
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 2;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  after_run();
  return any_peer_failed() ? 1 : 0;
}

inline double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v.empty() ? 0.0 : v[v.size() / 2];
}

// Memcpy bandwidth over a buffer of `bytes`, in bytes/s (median of 7).
inline double copy_bandwidth(std::size_t bytes) {
  std::vector<char> a(bytes, 1), b(bytes, 0);
  std::vector<double> t;
  for (int r = 0; r < 7; ++r) {
    const auto t0 = std::chrono::steady_clock::now();
    std::memcpy(b.data(), a.data(), bytes);
    benchmark::DoNotOptimize(b.data());
    t.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  return double(bytes) / median(t);
}

}  // namespace plies::bench
