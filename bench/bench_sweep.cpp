// Sweep throughput: the same 4 cells x 3 folds grid run by `run_sweep` with
// one job per core against the same jobs one after another, in the same run.
//
//   bench_sweep [DATA.h5]     (default: a simulated 5-episodes-per-class set it writes)
//
// Three arms, each timed end to end (median of --benchmark_repetitions):
//   BM_Sweep/parallel     workers = cores, 1 intra-op thread per job
//   BM_Sweep/sequential   1 worker, 1 thread: the same jobs one after another
//   BM_Sweep/seq_threads  1 worker, cores intra-op threads: one job at a time using every core
// The ratio sequential / parallel is the figure the issue asks for (>= 1.7x on 2 cores).
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <thread>

#include "bench/bench_util.hpp"
#include "src/hdf5_store.hpp"
#include "train/sweep.hpp"

namespace fs = std::filesystem;

namespace {

std::string g_data;

plies::SweepConfig grid() {
  return plies::SweepConfig::from_json(
      {{"name", "bench"},
       {"base", "cnn-lstm:hidden=32,rnn=1"},
       {"grid", {{"conv", {1, 2}}, {"kernel", {3, 5}}}},
       {"cv", {{"scheme", "paper"}, {"folds", 3}, {"train_frac", 0.8}}},
       {"seeds", {0}},
       {"train", {{"epochs", 3}, {"window", 128}, {"stride", 64}, {"batch", 16}, {"patience", 100}}}},
      "bench");
}

const plies::Dataset& data() {
  static const plies::Dataset ds = plies::read_dataset(g_data);
  return ds;
}

void BM_Sweep(benchmark::State& state, int workers, int threads) {
  const int cores = int(std::max(1u, std::thread::hardware_concurrency()));
  if (workers == 0) workers = cores;
  if (threads == 0) threads = cores;
  const auto cfg = grid();
  for (auto _ : state) {
    const auto dir = fs::temp_directory_path() / ("plies_bench_sweep_" + std::to_string(::getpid()));
    fs::remove_all(dir);
    plies::SweepRunOptions o;
    o.out_dir = dir.string();
    o.workers = workers;
    o.threads_per_job = threads;
    o.progress = false;
    const auto rows = plies::run_sweep(data(), cfg, o);
    benchmark::DoNotOptimize(rows.size());
    fs::remove_all(dir);
  }
  state.counters["jobs"] = double(plies::sweep_jobs(cfg).size());
  state.counters["workers"] = workers;
  state.counters["threads_per_job"] = threads;
  state.counters["jobs_per_s"] =
      benchmark::Counter(double(plies::sweep_jobs(cfg).size()), benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK_CAPTURE(BM_Sweep, parallel, 0, 1)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(BM_Sweep, sequential, 1, 1)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(BM_Sweep, seq_threads, 1, 0)->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  plies::bench::help_if_asked(argc, argv,
      "bench_sweep [DATA.h5]: the same 4 cells x 3 folds sweep with one job per core against the jobs one\n"
      "after another. Counter: jobs_per_s of each arm. DATA.h5 defaults to a simulated set it writes.");
  benchmark::Initialize(&argc, argv);
  // One optional DATA.h5; a flag left after Initialize is a typo of one of
  // its own (it had been read as the data path).
  if (argc > 2 || (argc == 2 && argv[1][0] == '-')) {
    benchmark::ReportUnrecognizedArguments(argc, argv);
    return 2;
  }
  if (argc > 1) {
    g_data = argv[1];
  } else {
    g_data = (fs::temp_directory_path() / ("plies_bench_sweep_" + std::to_string(::getpid()) + ".h5")).string();
    const std::string cmd = std::string(PLIES_BINARY_DIR) + "/plies simulate --episodes-per-class 5 --seed 11 -q -o " + g_data;
    if (std::system(cmd.c_str()) != 0) return 1;
  }
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  if (argc <= 1) fs::remove(g_data);
  return 0;
}
