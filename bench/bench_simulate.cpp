// Simulator throughput: readings per second for a >= 1M-reading data set
// (issue 3: "at least 1,000,000 readings in under a minute on this 2-core
// machine"), and one grasp alone. Counters: items_per_second = readings/s,
// x_realtime = readings/s over the sensor's 400 Hz.
//   ./build/bench/bench_simulate --benchmark_repetitions=3
#include <benchmark/benchmark.h>

#include <chrono>

#include "bench/bench_util.hpp"
#include "datasets/simulator.hpp"

namespace {

const plies::SimConfig& config() {
  static const plies::SimConfig cfg = plies::load_sim_config();
  return cfg;
}

// Arguments: readings, threads (0 = all cores).
void BM_SimulateDataset(benchmark::State& state) {
  plies::SimOptions opt;
  opt.readings = state.range(0);
  opt.threads = int(state.range(1));
  opt.progress = false;
  std::size_t n = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (auto _ : state) {
    plies::Dataset ds = plies::simulate_dataset(config(), opt);
    n = ds.num_readings();
    benchmark::DoNotOptimize(ds.readings.data());
  }
  state.SetItemsProcessed(int64_t(n) * state.iterations());
  state.counters["readings"] = double(n);
  // Seconds of 400 Hz sensor time per second of simulation: a plain ratio (a
  // rate counter had printed it with a "/s" unit).
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  state.counters["x_realtime"] = double(n) * double(state.iterations()) / 400.0 / s;
}
BENCHMARK(BM_SimulateDataset)->Args({1'000'000, 0})->Args({1'000'000, 1})->Unit(benchmark::kSecond)->UseRealTime()->Iterations(1);

// One 2-layer grasp episode (~1,900 readings), single thread.
void BM_SimulateGrasp(benchmark::State& state) {
  plies::GraspSpec g;
  g.layers_pinched = 2;
  std::size_t n = 0;
  uint64_t i = 0;
  for (auto _ : state) {
    plies::Rng rng(plies::derive_seed(1, i++));
    auto s = plies::simulate_grasp(config(), g, rng);
    n += s.size();
    benchmark::DoNotOptimize(s.readings.data());
  }
  state.SetItemsProcessed(int64_t(n));
}
BENCHMARK(BM_SimulateGrasp)->Unit(benchmark::kMillisecond);

}  // namespace

int main(int argc, char** argv) {
  plies::bench::help_if_asked(argc, argv,
      "bench_simulate: simulator throughput, readings per second for a 1,000,000-reading set and for one\n"
      "grasp. Counter: x_realtime (sensor seconds per wall second at 400 Hz). No peer: no public simulator\n"
      "of this sensor exists. No settings.");
  return plies::bench::run_main(argc, argv, [] {});
}
