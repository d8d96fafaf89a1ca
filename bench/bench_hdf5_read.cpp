// Reading a plies dataset back from HDF5 against h5py reading the same file
// into numpy, measured in the same run, and the floor (the bytes of
// /readings over this machine's measured memcpy bandwidth: the file is in
// the page cache, so a read is at best one copy).
//
//   bench_hdf5_read [--benchmark_repetitions=5]   (env PLIES_BENCH_READINGS, default 1,000,000)
//
// Counters: readings/s; h5py_ms (median of the peer's reads); x_vs_h5py
// (h5py time / plies time, > 1 means plies is faster); floor_ms.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include "bench/bench_util.hpp"
#include "src/hdf5_store.hpp"
#include "src/rng.hpp"

namespace {

// The fixture is written by the first benchmark that reads it: listing the
// benchmarks or a filter that matches none writes nothing.
bool g_fixture_written = false;

using plies::bench::copy_bandwidth;
using plies::bench::median;

std::size_t bench_readings() {
  return std::size_t(plies::bench::env_whole("PLIES_BENCH_READINGS", 1'000'000, 1, 1'000'000'000));
}

// A 15-channel, 4-class dataset of `n` readings in episodes of 350, at ReSkin-like magnitudes.
const std::string& bench_file() {
  static const std::string path = [] {
    const std::size_t n = bench_readings(), C = 15, L = 350;
    plies::Dataset ds;
    for (int chip = 0; chip < 5; ++chip)
      for (const char* a : {"x", "y", "z"}) ds.channels.push_back("m" + std::to_string(chip) + "_" + a);
    ds.classes = {"0 layers", "1 layer", "2 layers", "3 layers"};
    ds.rate_hz = 400;
    ds.source = "benchmark fixture";
    plies::Rng rng(1);
    std::vector<float> rows(L * C);
    for (std::size_t done = 0; done < n;) {
      const std::size_t len = std::min(L, n - done);
      for (std::size_t i = 0; i < len * C; ++i) rows[i] = float(rng.normal(2000.0, 500.0));
      ds.add_episode(rows.data(), len, int32_t(ds.num_episodes() % 4));
      done += len;
    }
    const auto p = (std::filesystem::temp_directory_path() /
                    ("plies_bench_read_" + std::to_string(::getpid()) + ".h5")).string();
    plies::write_dataset(ds, p);
    g_fixture_written = true;
    return p;
  }();
  return path;
}

// The peer, run once per process: median seconds of h5py's reads (0: it failed).
double h5py_seconds() {
  static const double s = [] {
    const auto out = plies::bench::run_peer("/usr/bin/python3 " + plies::bench::peer_script("h5py_read.py") + " " +
                                            bench_file() + " 15");
    return out ? plies::bench::last_number(*out) : 0.0;
  }();
  return s;
}

void BM_ReadDataset(benchmark::State& state) {
  const std::string& path = bench_file();
  const double peer = h5py_seconds();
  if (peer <= 0) return plies::bench::peer_failed(state, "bench/h5py_read.py");
  std::vector<double> times;
  std::size_t n = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    plies::Dataset ds = plies::read_dataset(path);
    times.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
    n = ds.num_readings();
    benchmark::DoNotOptimize(ds.readings.data());
  }
  const double ours = median(times);
  const std::size_t bytes = n * 15 * sizeof(float);
  state.SetItemsProcessed(int64_t(state.iterations() * n));
  state.SetBytesProcessed(int64_t(state.iterations() * bytes));
  state.counters["readings"] = double(n);
  state.counters["plies_ms"] = ours * 1e3;
  state.counters["h5py_ms"] = peer * 1e3;
  state.counters["x_vs_h5py"] = peer / ours;
  state.counters["floor_ms"] = double(bytes) / copy_bandwidth(bytes) * 1e3;
}
BENCHMARK(BM_ReadDataset)->Unit(benchmark::kMillisecond)->MinTime(2.0)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  plies::bench::help_if_asked(argc, argv,
      "bench_hdf5_read: reading a dataset file back (plies read_dataset) against h5py reading the same\n"
      "arrays into numpy, and the memcpy floor. Ratio: x_vs_h5py; floor_ms.\n"
      "Settings (environment): PLIES_BENCH_READINGS (1000000 readings of 15 channels).");
  bench_readings();
  plies::bench::peer_script("h5py_read.py");
  return plies::bench::run_main(argc, argv, [] {
    if (g_fixture_written) std::filesystem::remove(bench_file());
  });
}
