// Training throughput (readings per second) of plies' LibTorch trainer
// against PyTorch for Python on the same model, batch, window and threads,
// measured in the same run.
//
//   bench_deep_train [--benchmark_repetitions=3]
//   env PLIES_BENCH_THREADS (default: all cores)
//
// The plies side runs train_deep() itself (one epoch, no validation) on a
// synthetic 15-channel, 4-class dataset: batch assembly from episodes,
// forward, class-weighted cross entropy, backward, clipping, Adam. The peer
// (bench/pytorch_train.py) does the same per step. Counters: readings/s
// (items_per_second), pytorch_rps, x_vs_pytorch (> 1: plies is faster).
#include <benchmark/benchmark.h>

#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include "bench/bench_util.hpp"
#include "models/deep_spec.hpp"
#include "src/rng.hpp"
#include "train/deep_trainer.hpp"

namespace {

using plies::bench::bench_threads;

plies::Dataset synthetic(std::size_t episodes, std::size_t length) {
  plies::Dataset ds;
  ds.classes = {"0 layers", "1 layer", "2 layers", "3 layers"};
  for (int c = 0; c < 15; ++c) ds.channels.push_back("m" + std::to_string(c / 3) + "_" + "xyz"[c % 3]);
  ds.rate_hz = 400;
  ds.source = "benchmark fixture";
  plies::Rng rng(0);
  std::vector<float> rows(length * 15);
  for (std::size_t e = 0; e < episodes; ++e) {
    for (auto& v : rows) v = float(rng.normal(1000.0, 30.0));
    ds.add_episode(rows.data(), length, int32_t(e % 4));
  }
  return ds;
}

// env: prepended to the command line, e.g. the peer's best thread settings.
double pytorch_rps(const plies::DeepArch& a, int batch, int window, int threads, const char* env = "") {
  char cmd[1024];
  std::snprintf(cmd, sizeof cmd, "%s /usr/bin/python3 %s %s %d %d %d %d %d %d %d %d %d 20", env,
                plies::bench::peer_script("pytorch_train.py").c_str(), a.name().c_str(), a.conv, a.hidden, a.layers,
                a.kernel, a.channels, a.classes, batch, window, threads);
  const auto out = plies::bench::run_peer(cmd);
  return out ? plies::bench::last_number(*out) : 0.0;  // 0: it failed
}

void BM_TrainThroughput(benchmark::State& state, const char* spec_text) {
  const int threads = bench_threads(), batch = 32, window = 128;
  // 160 episodes x 5 windows (350 readings, window 128, stride 64) = 800
  // windows = 25 full batches: no partial batch, and enough steps that the
  // first steps' warm-up does not weigh (the peer times its median step).
  const auto ds = synthetic(160, 350);
  const auto spec = plies::ModelSpec::parse(spec_text);
  const auto arch = plies::deep_arch_from_spec(spec, 15, 4);
  std::vector<std::size_t> eps(ds.num_episodes());
  for (std::size_t i = 0; i < eps.size(); ++i) eps[i] = i;
  plies::DeepTrainOptions o;
  o.epochs = 1;
  o.batch = batch;
  o.window = window;
  o.stride = 64;
  o.val_frac = 0;
  o.threads = threads;
  o.progress = false;
  const double peer = pytorch_rps(arch, batch, window, threads);
  if (peer <= 0) return plies::bench::peer_failed(state, "bench/pytorch_train.py");
  plies::train_deep(ds, eps, arch, o, spec.str());  // warm-up: allocator, OpenBLAS threads
  // The peer tuned: idle OpenMP threads sleep and OpenBLAS stays on the
  // calling thread (what plies does with set_torch_threads), so the ratio is
  // not won by the peer's default thread settings alone.
  const double peer_tuned = pytorch_rps(arch, batch, window, threads, "OMP_WAIT_POLICY=PASSIVE OPENBLAS_NUM_THREADS=1");
  double rps = 0;
  for (auto _ : state) {
    const auto m = plies::train_deep(ds, eps, arch, o, spec.str());
    rps = m.training["readings_per_s"].get<double>();
  }
  state.counters["readings_per_s"] = rps;
  state.counters["pytorch_rps"] = peer;
  state.counters["x_vs_pytorch"] = rps / peer;
  state.counters["pytorch_tuned_rps"] = peer_tuned;
  state.counters["x_vs_pytorch_tuned"] = peer_tuned > 0 ? rps / peer_tuned : 0;
  state.counters["threads"] = threads;
}
BENCHMARK_CAPTURE(BM_TrainThroughput, cnn_lstm_4x256x2, "cnn-lstm:conv=4,hidden=256,rnn=2")
    ->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
BENCHMARK_CAPTURE(BM_TrainThroughput, gru_256x2, "gru:hidden=256,rnn=2")
    ->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  plies::bench::help_if_asked(argc, argv,
      "bench_deep_train: training readings per second of plies' LibTorch trainer against PyTorch for\n"
      "Python on the same model, batch, window and threads. Ratios: x_vs_pytorch, x_vs_pytorch_tuned.\n"
      "Settings (environment): PLIES_BENCH_THREADS (all cores).");
  bench_threads();
  plies::bench::peer_script("pytorch_train.py");
  return plies::bench::run_main(argc, argv, [] {});
}
