// The reference protocol end to end: 100 random episode-grouped splits
// (`plies cv --model knn:k=10,weights=distance --folds 100 --scheme paper`) on
// the default simulated data set, against scikit-learn running the same
// protocol (bench/sklearn_cv.py: StandardScaler + KNeighborsClassifier per
// fold) measured in the same run. Both time the fold loop only (data loaded).
// Counters: seconds (plies, this iteration), sklearn_s, speedup =
// sklearn_s / plies seconds, balanced accuracy of both (independent random
// draws of the splits), and sklearn_same_splits_bacc: scikit-learn replaying
// plies' own folds (the same splits, so the figures should agree closely).
#include <benchmark/benchmark.h>

#include <chrono>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>

#include "bench/bench_util.hpp"
#include "datasets/simulator.hpp"
#include "src/hdf5_store.hpp"
#include "train/cv.hpp"

using namespace plies;
namespace fs = std::filesystem;

namespace {

struct Peer {
  Dataset ds;
  fs::path dir, h5;
  double sklearn_s = 0, sklearn_bacc = 0, sklearn_same_bacc = 0, plies_bacc = 0;
};

nlohmann::json run_python(const std::string& cmd) {
  const auto out = bench::run_peer(cmd);
  return out ? nlohmann::json::parse(*out, nullptr, false) : nlohmann::json();
}

bool g_peer_made = false;  // the fixture's folder exists (listing the benchmarks makes none)

Peer& peer() {
  static Peer p = [] {
    g_peer_made = true;
    Peer q;
    SimOptions opt;
    opt.seed = 1;
    opt.progress = false;
    q.ds = simulate_dataset(load_sim_config(), opt);
    q.dir = fs::temp_directory_path() / ("plies_bench_cv_" + std::to_string(::getpid()));
    fs::create_directories(q.dir);
    q.h5 = q.dir / "sim.h5";
    write_dataset(q.ds, q.h5.string());
    const std::string script = bench::peer_script("sklearn_cv.py") + " ";
    const auto j = run_python("/usr/bin/python3 " + script + q.h5.string() + " --folds 100");
    if (j.is_object()) {
      q.sklearn_s = j["seconds"].get<double>();
      q.sklearn_bacc = j["balanced_accuracy_mean"].get<double>();
    }
    // The same splits as plies: write plies' folds, let scikit-learn replay them.
    CvOptions o;
    o.split.folds = 100;
    o.progress = false;
    CvResult r = run_cv(q.ds, o);
    q.plies_bacc = r.balanced_accuracy.mean;
    std::ofstream(q.dir / "cv.json") << cv_json(r).dump();
    const auto same = run_python("/usr/bin/python3 " + script + q.h5.string() + " --splits " +
                                 (q.dir / "cv.json").string());
    if (same.is_object()) q.sklearn_same_bacc = same["balanced_accuracy_mean"].get<double>();
    return q;
  }();
  return p;
}

void BM_cv_paper_knn(benchmark::State& state) {
  Peer& p = peer();
  if (p.sklearn_s <= 0) return bench::peer_failed(state, "bench/sklearn_cv.py");
  CvOptions o;
  o.spec = "knn:k=10,weights=distance";
  o.split.folds = 100;
  o.threads = int(state.range(0));
  o.progress = false;
  double bacc = 0, seconds = 0;
  for (auto _ : state) {
    const auto t0 = std::chrono::steady_clock::now();
    const CvResult r = run_cv(p.ds, o);
    seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    state.SetIterationTime(seconds);
    bacc = r.balanced_accuracy.mean;
  }
  state.counters["sklearn_s"] = p.sklearn_s;
  state.counters["speedup"] = p.sklearn_s / seconds;  // last iteration; the aggregates give the median
  state.counters["bacc"] = bacc;
  state.counters["sklearn_bacc"] = p.sklearn_bacc;
  state.counters["sklearn_same_splits_bacc"] = p.sklearn_same_bacc;
  state.counters["bacc_diff_same_splits"] = bacc - p.sklearn_same_bacc;
  state.SetLabel(std::to_string(p.ds.num_readings()) + " readings, " + std::to_string(p.ds.num_episodes()) +
                 " episodes [SIMULATED]");
}

}  // namespace

BENCHMARK(BM_cv_paper_knn)->Arg(1)->Arg(2)->UseManualTime()->Iterations(1)->Repetitions(3)->Unit(benchmark::kSecond);

int main(int argc, char** argv) {
  plies::bench::help_if_asked(argc, argv,
      "bench_cv: 100 random episode-grouped splits of kNN (k=10, distance) on the default simulated set,\n"
      "the reference protocol, against scikit-learn running the same 100 folds. Ratio: speedup (> 1: plies\n"
      "faster). No settings.");
  bench::peer_script("sklearn_cv.py");
  return bench::run_main(argc, argv, [] {
    if (g_peer_made) fs::remove_all(peer().dir);  // peer() before: listing had run the whole peer to delete its folder
  });
}
