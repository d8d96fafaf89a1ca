// Parity with scikit-learn's KNeighborsClassifier on the same standardised
// train/test arrays: identical predictions, probabilities and neighbours.
// Fixtures: the eFlesh slip recordings (real sensor noise, board 1 = 15
// channels, standardised on the training episodes) and a seeded synthetic
// 4-class set with exact duplicates of training readings among the queries
// (zero distances). The reference runs in Debian's /usr/bin/python3.
#include <gtest/gtest.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "models/knn.hpp"
#include "models/scaler.hpp"
#include "src/csv.hpp"
#include "src/rng.hpp"

namespace fs = std::filesystem;
using namespace plies;

namespace {

struct Arrays {
  std::vector<float> xtr, xte;
  std::vector<int32_t> ytr, yte;
  std::size_t C = 0;
};

template <class T>
void write_raw(const fs::path& p, const std::vector<T>& v) {
  std::ofstream f(p, std::ios::binary);
  f.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(T)));
}

template <class T>
std::vector<T> read_raw(const fs::path& p, std::size_t n) {
  std::vector<T> v(n);
  std::ifstream f(p, std::ios::binary);
  f.read(reinterpret_cast<char*>(v.data()), std::streamsize(n * sizeof(T)));
  EXPECT_TRUE(bool(f)) << p;
  return v;
}

bool have_sklearn() {
  return std::system("/usr/bin/python3 -c 'import sklearn' >/dev/null 2>&1") == 0;
}

Arrays slip_fixture() {
  const std::string dir = std::string(PLIES_DATA_DIR) + "/eflesh/slip";
  CsvFile labels(dir + "/labels.csv");
  Arrays a;
  a.C = 15;
  for (std::size_t r = 1; r < labels.rows(); ++r) {
    const std::string file(labels.row(r)[0]);
    const int32_t y = int32_t(labels.integer(r, 1));
    CsvFile seq(dir + "/" + file);
    const bool test = (r % 5) == 0;  // every fifth episode is a test episode
    for (std::size_t i = 1; i < seq.rows(); ++i)
      for (std::size_t c = 0; c < 15; ++c) (test ? a.xte : a.xtr).push_back(seq.number_f(i, 15 + c));
    for (std::size_t i = 1; i < seq.rows(); ++i) (test ? a.yte : a.ytr).push_back(y);
  }
  // Standardise on the training episodes only, as the CV runner does.
  const Scaler s = fit_scaler(a.xtr.data(), a.ytr.size(), a.C);
  apply_scaler(s, a.xtr.data(), a.ytr.size(), a.xtr.data());
  apply_scaler(s, a.xte.data(), a.yte.size(), a.xte.data());
  return a;
}

Arrays synthetic_fixture() {
  Arrays a;
  a.C = 15;
  Rng rng(7);
  auto draw = [&](std::vector<float>& x, std::vector<int32_t>& y, std::size_t n) {
    for (std::size_t i = 0; i < n; ++i) {
      const int32_t k = int32_t(rng.below(4));
      for (std::size_t c = 0; c < a.C; ++c) x.push_back(float(0.6 * k * (c % 3 == 0) + rng.normal()));
      y.push_back(k);
    }
  };
  draw(a.xtr, a.ytr, 3000);
  draw(a.xte, a.yte, 400);
  for (std::size_t i = 0; i < 50; ++i) {  // exact copies of training readings: zero distances
    const std::size_t j = std::size_t(rng.below(3000));
    a.xte.insert(a.xte.end(), a.xtr.begin() + long(j * a.C), a.xtr.begin() + long((j + 1) * a.C));
    a.yte.push_back(a.ytr[j]);
  }
  return a;
}

void check_parity(const Arrays& a, const std::string& name, int k, const std::string& weights,
                  KnnAlgorithm algo) {
  const fs::path dir = fs::temp_directory_path() / ("plies_knn_parity_" + name + "_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::size_t n = a.ytr.size(), m = a.yte.size(), C = a.C;
  write_raw(dir / "train_x.f32", a.xtr);
  write_raw(dir / "train_y.i32", a.ytr);
  write_raw(dir / "test_x.f32", a.xte);
  std::ofstream(dir / "shape.txt") << n << " " << m << " " << C << "\n";
  const std::string cmd = "/usr/bin/python3 " + std::string(PLIES_SOURCE_DIR) + "/tests/models/sklearn_knn_ref.py " +
                          dir.string() + " " + std::to_string(k) + " " + weights + " > " + (dir / "method.txt").string();
  ASSERT_EQ(std::system(cmd.c_str()), 0) << cmd;
  std::string method;
  std::ifstream(dir / "method.txt") >> method;
  EXPECT_EQ(method, "kd_tree");  // the reference ranks in float64, exactly as plies

  int32_t K = 0;
  for (auto y : a.ytr) K = std::max(K, y + 1);
  const auto pred = read_raw<int32_t>(dir / "knn_pred.i32", m);
  const auto proba = read_raw<double>(dir / "knn_proba.f64", m * std::size_t(K));
  const auto ind = read_raw<int64_t>(dir / "knn_ind.i64", m * std::size_t(k));
  const auto dist = read_raw<double>(dir / "knn_dist.f64", m * std::size_t(k));

  KnnConfig cfg;
  cfg.k = k;
  cfg.weights = weights == "distance" ? KnnWeights::Distance : KnnWeights::Uniform;
  cfg.algorithm = algo;
  auto knn = fit_knn(cfg, a.xtr.data(), a.ytr.data(), n, C, std::size_t(K));
  std::vector<float> p(static_cast<std::size_t>(K));
  std::vector<int32_t> idx(static_cast<std::size_t>(k));
  std::vector<double> d(static_cast<std::size_t>(k));
  std::size_t pred_diff = 0, ind_diff = 0, dist_diff = 0, proba_diff = 0, batch_diff = 0;
  std::vector<int> batch_pred(m);
  knn->set_threads(2);
  knn->predict_batch(a.xte.data(), m, batch_pred.data());
  for (std::size_t i = 0; i < m; ++i) batch_diff += batch_pred[i] != pred[i];
  for (std::size_t i = 0; i < m; ++i) {
    const float* z = a.xte.data() + i * C;
    pred_diff += knn->predict(z) != pred[i];
    knn->predict_proba(z, p.data());
    for (int32_t c = 0; c < K; ++c) proba_diff += std::abs(double(p[std::size_t(c)]) - proba[i * std::size_t(K) + std::size_t(c)]) > 1e-6;
    knn->kneighbors(z, idx.data(), d.data());
    for (int j = 0; j < k; ++j) {
      ind_diff += idx[std::size_t(j)] != ind[i * std::size_t(k) + std::size_t(j)];
      dist_diff += d[std::size_t(j)] != dist[i * std::size_t(k) + std::size_t(j)];
    }
  }
  EXPECT_EQ(pred_diff, 0u) << name << ": predictions differ from scikit-learn on " << pred_diff << " of " << m;
  EXPECT_EQ(batch_diff, 0u) << name << ": batch predictions differ from scikit-learn on " << batch_diff;
  EXPECT_EQ(proba_diff, 0u) << name << ": probabilities differ";
  EXPECT_EQ(dist_diff, 0u) << name << ": neighbour distances differ (bitwise)";
  // Neighbour order can differ only between exactly equal distances.
  EXPECT_EQ(ind_diff, 0u) << name << ": neighbour indices differ (ties in distance?)";
  std::printf("%s k=%d %s %s: %zu queries, %zu training readings: parity OK\n", name.c_str(), k, weights.c_str(),
              knn->uses_tree() ? "tree" : "brute", m, n);
  fs::remove_all(dir);
}

}  // namespace

TEST(KnnSklearnParity, SlipRecordingsK10Distance) {
  if (!have_sklearn()) GTEST_SKIP() << "python3-sklearn not installed";
  const Arrays a = slip_fixture();
  check_parity(a, "slip", 10, "distance", KnnAlgorithm::Brute);
  check_parity(a, "slip_tree", 10, "distance", KnnAlgorithm::Tree);
}

TEST(KnnSklearnParity, SyntheticWithZeroDistances) {
  if (!have_sklearn()) GTEST_SKIP() << "python3-sklearn not installed";
  const Arrays a = synthetic_fixture();
  check_parity(a, "synthetic", 10, "distance", KnnAlgorithm::Brute);
  check_parity(a, "synthetic_tree", 10, "distance", KnnAlgorithm::Tree);
  check_parity(a, "synthetic_uniform", 5, "uniform", KnnAlgorithm::Brute);
  check_parity(a, "synthetic_k1", 1, "distance", KnnAlgorithm::Auto);
}
