// kNN single-reading prediction: plies (brute SIMD and KD-tree) against
// scikit-learn's KNeighborsClassifier.predict on one reading, measured in the
// same run (bench/sklearn_knn_single.py via popen), for the deployed data
// set's size (18,838 training readings) and for 1,000,000.
// Data: simulated grasps (plies simulate, seed 1 = training, seed 2 = queries),
// standardised on the training readings.
// Counters: us_per_reading (wall time per predict), sklearn_us (scikit-learn's
// median wall time per predict), speedup = sklearn_us / plies' wall time per
// predict in this run, tree (1 = the KD-tree served), floor_us = bytes one
// brute-force query must read / 78 GB/s
// (the brute force reads every training reading; the tree far fewer, so its
// floor is the brute force's and it may beat it).
// BM_knn_nanoflann: Debian's nanoflann KD-tree on the same arrays (search
// only), the measurement behind using a tree of our own.
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nanoflann.hpp>
#include <nlohmann/json.hpp>
#include <string>

#include "bench/bench_util.hpp"
#include "datasets/simulator.hpp"
#include "models/knn.hpp"
#include "models/scaler.hpp"
#include "train/cv.hpp"

using namespace plies;
namespace fs = std::filesystem;

namespace {

struct Fixture {
  std::vector<float> X, Q;  // standardised training readings [n, C], queries [m, C]
  std::vector<int32_t> y;
  std::size_t n = 0, m = 0, C = 15;
  double sklearn_us = 0;
  std::string sklearn_algorithm;
};

ReadingSet simulated(uint64_t seed, int episodes_per_class) {
  SimOptions opt;
  opt.seed = seed;
  opt.episodes_per_class = episodes_per_class;
  opt.progress = false;
  const Dataset ds = simulate_dataset(load_sim_config(), opt);
  std::vector<std::size_t> all(ds.num_episodes());
  for (std::size_t e = 0; e < all.size(); ++e) all[e] = e;
  return gather_readings(ds, all);
}

template <class T>
void write_raw(const fs::path& p, const std::vector<T>& v) {
  std::ofstream f(p, std::ios::binary);
  f.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(T)));
}

// One fixture per size, built once; scikit-learn measured once per size.
Fixture& fixture(std::size_t n) {
  static std::map<std::size_t, std::unique_ptr<Fixture>> cache;
  auto& f = cache[n];
  if (f) return *f;
  f = std::make_unique<Fixture>();
  ReadingSet tr = simulated(1, n > 100000 ? int(n / 350 / 4 + 8) : 0);
  if (tr.size() < n) {
    std::fprintf(stderr, "simulated only %zu readings, wanted %zu\n", tr.size(), n);
    std::exit(1);
  }
  ReadingSet te = simulated(2, 0);
  f->n = n;
  f->m = 2000;
  const std::size_t C = f->C;
  // Spread the queries over the whole query set (every grasp stage).
  for (std::size_t i = 0; i < f->m; ++i) {
    const std::size_t r = i * (te.size() / f->m);
    f->Q.insert(f->Q.end(), te.X.begin() + long(r * C), te.X.begin() + long((r + 1) * C));
  }
  // A spread subset of n training readings.
  f->X.resize(n * C);
  f->y.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t r = std::size_t(double(i) * double(tr.size()) / double(n));
    std::copy_n(tr.X.begin() + long(r * C), C, f->X.begin() + long(i * C));
    f->y[i] = tr.y[r];
  }
  const Scaler s = fit_scaler(f->X.data(), n, C);
  apply_scaler(s, f->X.data(), n, f->X.data());
  apply_scaler(s, f->Q.data(), f->m, f->Q.data());

  const fs::path dir = fs::temp_directory_path() / ("plies_bench_knn_" + std::to_string(n));
  fs::create_directories(dir);
  write_raw(dir / "train_x.f32", f->X);
  write_raw(dir / "train_y.i32", f->y);
  write_raw(dir / "test_x.f32", f->Q);
  std::ofstream(dir / "shape.txt") << n << " " << f->m << " " << C << "\n";
  const std::string cmd = "/usr/bin/python3 " + bench::peer_script("sklearn_knn_single.py") + " " + dir.string() +
                          " --reps 300";
  if (const auto out = bench::run_peer(cmd)) {
    const auto j = nlohmann::json::parse(*out, nullptr, false);
    if (j.is_object() && j.contains("median_us")) {
      f->sklearn_us = j["median_us"].get<double>();
      f->sklearn_algorithm = j.value("algorithm", "");
    }
  }
  fs::remove_all(dir);
  return *f;
}

void report(benchmark::State& state, const Fixture& f, double bytes_per_query, std::chrono::steady_clock::time_point t0) {
  state.SetItemsProcessed(int64_t(state.iterations()));
  bench::us_per_reading(state, t0);
  state.counters["floor_us"] = bytes_per_query / 78e9 * 1e6;
  state.counters["sklearn_us"] = f.sklearn_us;
  state.SetLabel("sklearn " + f.sklearn_algorithm);
}

void BM_knn_single(benchmark::State& state, KnnAlgorithm algo, int leaf = 256) {
  Fixture& f = fixture(std::size_t(state.range(0)));
  if (f.sklearn_us <= 0) return bench::peer_failed(state, "bench/sklearn_knn_single.py");
  KnnConfig cfg;
  cfg.k = 10;
  cfg.weights = KnnWeights::Distance;
  cfg.algorithm = algo;
  cfg.leaf_size = leaf;
  auto knn = fit_knn(cfg, f.X.data(), f.y.data(), f.n, f.C, 4);
  std::size_t i = 0;
  int sink = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (auto _ : state) {
    sink += knn->predict(f.Q.data() + (i % f.m) * f.C);
    ++i;
  }
  const double wall_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  benchmark::DoNotOptimize(sink);
  report(state, f, double(f.n * f.C * sizeof(float)), t0);
  // Wall-clock ratio, the way a user waits for it (scikit-learn's median is wall-clock too).
  state.counters["speedup"] = i ? f.sklearn_us / (wall_us / double(i)) : 0.0;
  state.counters["tree"] = knn->uses_tree();
}

// Debian's nanoflann (the library the issue names) on the same arrays: its
// KD-tree's 10 nearest neighbours in float, search only (no vote, no exact
// double re-rank), so it does less than plies' predict per reading.
struct FlannRows {
  const Fixture* f;
  std::size_t kdtree_get_point_count() const { return f->n; }
  float kdtree_get_pt(std::size_t i, std::size_t c) const { return f->X[i * f->C + c]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};

void BM_knn_nanoflann(benchmark::State& state, int leaf) {
  Fixture& f = fixture(std::size_t(state.range(0)));
  if (f.sklearn_us <= 0) return bench::peer_failed(state, "bench/sklearn_knn_single.py");
  using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, FlannRows>, FlannRows, -1,
                                                   uint32_t>;
  const FlannRows rows{&f};
  Tree tree(int(f.C), rows, nanoflann::KDTreeSingleIndexAdaptorParams(std::size_t(leaf)));
  uint32_t idx[10];
  float d2[10];
  std::size_t i = 0;
  uint64_t sink = 0;
  const auto t0 = std::chrono::steady_clock::now();
  for (auto _ : state) {
    tree.knnSearch(f.Q.data() + (i % f.m) * f.C, 10, idx, d2);
    sink += idx[0];
    ++i;
  }
  const double wall_us = std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0).count();
  benchmark::DoNotOptimize(sink);
  report(state, f, double(f.n * f.C * sizeof(float)), t0);
  state.counters["speedup"] = i ? f.sklearn_us / (wall_us / double(i)) : 0.0;
}

void BM_knn_batch(benchmark::State& state) {
  Fixture& f = fixture(std::size_t(state.range(0)));
  KnnConfig cfg;
  cfg.k = 10;
  cfg.weights = KnnWeights::Distance;
  auto knn = fit_knn(cfg, f.X.data(), f.y.data(), f.n, f.C, 4);
  std::vector<int> out(f.m);
  const auto t0 = std::chrono::steady_clock::now();
  for (auto _ : state) {
    knn->predict_batch(f.Q.data(), f.m, out.data());
    benchmark::DoNotOptimize(out.data());
  }
  state.SetItemsProcessed(int64_t(state.iterations() * f.m));
  bench::us_per_reading(state, t0, double(f.m));
}

}  // namespace

BENCHMARK_CAPTURE(BM_knn_single, brute, KnnAlgorithm::Brute)->Arg(18838)->Arg(1000000)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_knn_single, tree, KnnAlgorithm::Tree)->Arg(18838)->Arg(1000000)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_knn_single, tree_leaf64, KnnAlgorithm::Tree, 64)->Arg(18838)->Arg(1000000)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_knn_single, tree_leaf128, KnnAlgorithm::Tree, 128)->Arg(18838)->Arg(1000000)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_knn_single, auto, KnnAlgorithm::Auto)->Arg(18838)->Arg(1000000)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_knn_nanoflann, leaf10, 10)->Arg(18838)->Arg(1000000)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_knn_nanoflann, leaf32, 32)->Arg(18838)->Arg(1000000)->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_knn_batch)->Arg(18838)->Unit(benchmark::kMillisecond);

int main(int argc, char** argv) {
  plies::bench::help_if_asked(argc, argv,
      "bench_knn: one-reading kNN prediction (brute SIMD and KD-tree) against scikit-learn's\n"
      "KNeighborsClassifier.predict, at 18,838 and 1,000,000 training readings. Ratio: speedup; floor_us.\n"
      "No settings.");
  plies::bench::peer_script("sklearn_knn_single.py");
  return plies::bench::run_main(argc, argv, [] {});
}
