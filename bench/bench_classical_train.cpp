// Training the classical models against scikit-learn fitting the same
// standardised arrays, measured in the same run (bench/sklearn_train.py via
// popen): RBF SVM (libsvm per one-vs-one pair, pairs in parallel) vs
// SVC(rbf); random forest (trees in parallel) vs
// RandomForestClassifier(100, random_state=0) with n_jobs=1 and n_jobs=2.
//
//   bench_classical_train [--benchmark_filter=Svm]
//   env PLIES_BENCH_FOREST_READINGS (default 18838, the deployed data set's size),
//       PLIES_BENCH_SVM_READINGS (default 5000), PLIES_BENCH_PEER_REPS (default 3)
//
// Data: 4 overlapping Gaussian classes in 15 channels (a ReSkin-sized
// problem; a class is not separable from its neighbours).
// Counters: readings (training set size), sklearn_s (median peer fit),
// x_vs_sklearn (peer time / plies time: > 1 means plies is faster),
// x_vs_sklearn_jobs2 (forest only: against n_jobs=2).
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include "bench/bench_util.hpp"
#include "models/forest.hpp"
#include "models/svm.hpp"
#include "src/rng.hpp"

namespace {

namespace fs = std::filesystem;

std::size_t env_size(const char* name, std::size_t fallback) {
  return std::size_t(plies::bench::env_whole(name, (long long)fallback, 1, 100'000'000));
}

struct Data {
  std::size_t n = 0, C = 15, K = 4;
  std::vector<float> x;  // [n, C] standardised
  std::vector<int32_t> y;
  fs::path dir;  // raw copies for the peer
};

std::map<std::size_t, Data>& data_sets() {
  static std::map<std::size_t, Data> sets;
  return sets;
}

const Data& data(std::size_t n) {
  auto& cache = data_sets();
  auto it = cache.find(n);
  if (it != cache.end()) return it->second;
  Data d;
  d.n = n;
  plies::Rng rng(7);
  std::vector<double> centers(d.K * d.C);
  for (auto& c : centers) c = rng.normal(0.0, 1.0);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t k = std::size_t(rng.below(d.K));
    for (std::size_t c = 0; c < d.C; ++c) d.x.push_back(float(centers[k * d.C + c] + 1.5 * rng.normal()));
    d.y.push_back(int32_t(k));
  }
  // Standardise (population std), as models/scaler does before fitting.
  for (std::size_t c = 0; c < d.C; ++c) {
    double m = 0, v = 0;
    for (std::size_t i = 0; i < n; ++i) m += d.x[i * d.C + c];
    m /= double(n);
    for (std::size_t i = 0; i < n; ++i) v += (d.x[i * d.C + c] - m) * (d.x[i * d.C + c] - m);
    const double s = std::sqrt(v / double(n));
    for (std::size_t i = 0; i < n; ++i) d.x[i * d.C + c] = float((d.x[i * d.C + c] - m) / s);
  }
  d.dir = fs::temp_directory_path() / ("plies_bench_train_" + std::to_string(::getpid()) + "_" + std::to_string(n));
  fs::create_directories(d.dir);
  std::ofstream(d.dir / "train_x.f32", std::ios::binary)
      .write(reinterpret_cast<const char*>(d.x.data()), std::streamsize(d.x.size() * sizeof(float)));
  std::ofstream(d.dir / "train_y.i32", std::ios::binary)
      .write(reinterpret_cast<const char*>(d.y.data()), std::streamsize(d.y.size() * sizeof(int32_t)));
  std::ofstream(d.dir / "shape.txt") << n << " " << d.C << "\n";
  return cache.emplace(n, std::move(d)).first->second;
}

// Median seconds of the peer's fits, run once per (model, n).
double peer_seconds(const std::string& model, const Data& d) {
  static std::map<std::string, double> cache;
  const std::string key = model + "/" + std::to_string(d.n);
  if (auto it = cache.find(key); it != cache.end()) return it->second;
  const std::string cmd = "/usr/bin/python3 " + plies::bench::peer_script("sklearn_train.py") + " " + model + " " +
                          d.dir.string() + " " + std::to_string(env_size("PLIES_BENCH_PEER_REPS", 3));
  const auto out = plies::bench::run_peer(cmd);
  return cache[key] = out ? plies::bench::last_number(*out) : 0.0;  // 0: the peer failed
}

void BM_SvmTrain(benchmark::State& state) {
  const Data& d = data(env_size("PLIES_BENCH_SVM_READINGS", 5000));
  const double peer = peer_seconds("svm", d);  // before plies' fits: no ratio to a peer that did not run
  if (peer <= 0) return plies::bench::peer_failed(state, "bench/sklearn_train.py svm");
  const int threads = int(state.range(0));
  double total = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    auto m = plies::fit_svm(plies::SvmOptions{}, d.x.data(), d.y.data(), d.n, d.C, d.K, 0, threads);
    total += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(m.get());
  }
  const double ours = total / double(state.iterations());
  state.counters["readings"] = double(d.n);
  state.counters["sklearn_s"] = peer;
  state.counters["x_vs_sklearn"] = peer / ours;
  state.SetItemsProcessed(int64_t(state.iterations()) * int64_t(d.n));
}
BENCHMARK(BM_SvmTrain)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(3);

void BM_ForestTrain(benchmark::State& state) {
  const Data& d = data(env_size("PLIES_BENCH_FOREST_READINGS", 18838));
  const double peer = peer_seconds("forest", d), peer2 = peer_seconds("forest2", d);
  if (peer <= 0 || peer2 <= 0) return plies::bench::peer_failed(state, "bench/sklearn_train.py forest");
  const int threads = int(state.range(0));
  double total = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    auto m = plies::fit_forest(plies::ForestOptions{}, d.x.data(), d.y.data(), d.n, d.C, d.K, 0, threads);
    total += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    benchmark::DoNotOptimize(m.get());
  }
  const double ours = total / double(state.iterations());
  state.counters["readings"] = double(d.n);
  state.counters["sklearn_s"] = peer;
  state.counters["x_vs_sklearn"] = peer / ours;
  state.counters["sklearn_jobs2_s"] = peer2;
  state.counters["x_vs_sklearn_jobs2"] = peer2 / ours;
  state.SetItemsProcessed(int64_t(state.iterations()) * int64_t(d.n));
}
BENCHMARK(BM_ForestTrain)->ArgName("threads")->Arg(1)->Arg(2)->Unit(benchmark::kMillisecond)->UseRealTime()->Iterations(2);

}  // namespace

// Each data set's raw copy for the peer is removed after the run (it was left in /tmp).
int main(int argc, char** argv) {
  plies::bench::help_if_asked(argc, argv,
      "bench_classical_train: training the RBF SVM and the random forest on simulated readings against\n"
      "scikit-learn's SVC and RandomForestClassifier (n_jobs 1 and 2) on the same standardised arrays.\n"
      "Ratios: x_vs_sklearn, x_vs_sklearn_jobs2 (> 1: plies faster).\n"
      "Settings (environment): PLIES_BENCH_SVM_READINGS (5000), PLIES_BENCH_FOREST_READINGS (18838),\n"
      "PLIES_BENCH_PEER_REPS (3).");
  for (const char* v : {"PLIES_BENCH_SVM_READINGS", "PLIES_BENCH_FOREST_READINGS", "PLIES_BENCH_PEER_REPS"}) env_size(v, 1);
  plies::bench::peer_script("sklearn_train.py");
  return plies::bench::run_main(argc, argv, [] {
    std::error_code ec;
    for (const auto& [n, d] : data_sets()) fs::remove_all(d.dir, ec);
  });
}
