// Shared helpers of the classical-model parity tests (test_svm, test_logreg,
// test_forest): seeded data, the real slip recordings, raw-array exchange
// with tests/models/sklearn_reference.py (Debian's /usr/bin/python3 with
// python3-sklearn) and a global allocation counter.
#pragma once

#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "src/csv.hpp"
#include "src/rng.hpp"

namespace plies::test {

namespace fs = std::filesystem;

// Readings [n, C] with labels, row-major.
struct Arrays {
  std::size_t C = 0, K = 0;
  std::vector<float> x;
  std::vector<int32_t> y;
  std::vector<int32_t> episode;  // [n] episode of each reading (for grouped folds)
  std::size_t n() const { return y.size(); }
};

// K overlapping Gaussian blobs in C dimensions, per-channel offsets and
// scales like raw magnetometer values (so standardisation matters).
inline Arrays blobs(std::size_t n, std::size_t C, std::size_t K, uint64_t seed, double spread = 1.0) {
  Rng rng(seed);
  std::vector<double> centers(K * C);
  for (auto& c : centers) c = rng.normal(0.0, 1.6);
  Arrays a;
  a.C = C;
  a.K = K;
  for (std::size_t i = 0; i < n; ++i) {
    const std::size_t k = std::size_t(rng.below(K));
    for (std::size_t c = 0; c < C; ++c)
      a.x.push_back(float(100.0 * double(c) + 30.0 * (centers[k * C + c] + spread * rng.normal())));
    a.y.push_back(int32_t(k));
    a.episode.push_back(int32_t(i / 50));
  }
  return a;
}

// The eflesh slip recordings (data/eflesh.tar.xz, unpacked by CMake).
inline fs::path slip_dir() { return fs::path(PLIES_DATA_DIR) / "eflesh/slip"; }

// The eflesh slip recordings: 137 episodes x 300 readings x 30 channels,
// label = labels.csv's slip column; every `stride`-th reading.
inline Arrays slip(std::size_t stride) {
  const fs::path dir = slip_dir();
  CsvFile labels((dir / "labels.csv").string());
  Arrays a;
  a.K = 2;
  for (std::size_t r = 1; r < labels.rows(); ++r) {
    const std::string file(labels.row(r)[0]);
    const int32_t label = int32_t(labels.integer(r, 1, "slip"));
    CsvFile ep((dir / file).string());
    a.C = ep.row(0).size();
    for (std::size_t i = 1; i < ep.rows(); i += stride) {
      for (std::size_t c = 0; c < a.C; ++c) a.x.push_back(ep.number_f(i, c));
      a.y.push_back(label);
      a.episode.push_back(int32_t(r - 1));
    }
  }
  return a;
}

// The recordings always ship with the tree: their absence is a broken build
// folder, a failure (ASSERT_TRUE(have_slip()) << no_slip()), never a skip.
inline bool have_slip() { return fs::exists(slip_dir() / "labels.csv"); }
inline std::string no_slip() {
  return "no slip recordings in " + slip_dir().string() +
         ": the data folder is missing (re-run cmake, which unpacks data/eflesh.tar.xz)";
}

// Standardises train and test with the train split's mean and population std
// (zero std -> 1), as models/scaler does; in double, stored as float.
inline void standardise(std::vector<float>& train, std::vector<float>& test, std::size_t C) {
  const std::size_t n = train.size() / C;
  std::vector<double> mean(C, 0.0), var(C, 0.0);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t c = 0; c < C; ++c) mean[c] += train[i * C + c];
  for (auto& m : mean) m /= double(n);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t c = 0; c < C; ++c) var[c] += (train[i * C + c] - mean[c]) * (train[i * C + c] - mean[c]);
  for (std::size_t c = 0; c < C; ++c) {
    double s = std::sqrt(var[c] / double(n));
    if (s == 0) s = 1;
    var[c] = s;
  }
  for (auto* v : {&train, &test})
    for (std::size_t i = 0; i < v->size(); ++i) (*v)[i] = float(((*v)[i] - mean[i % C]) / var[i % C]);
}

// Train / test split of `a` by reading index parity class (every `k`-th to test).
struct Split {
  std::vector<float> train_x, test_x;
  std::vector<int32_t> train_y, test_y;
};
inline Split split_by(const Arrays& a, const std::vector<bool>& is_test) {
  Split s;
  for (std::size_t i = 0; i < a.n(); ++i) {
    auto& x = is_test[i] ? s.test_x : s.train_x;
    x.insert(x.end(), a.x.begin() + long(i * a.C), a.x.begin() + long((i + 1) * a.C));
    (is_test[i] ? s.test_y : s.train_y).push_back(a.y[i]);
  }
  standardise(s.train_x, s.test_x, a.C);
  return s;
}

inline fs::path temp_dir(const std::string& name) {
  auto d = fs::temp_directory_path() / ("plies_" + name + "_" + std::to_string(::getpid()));
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

template <class T>
void write_raw(const fs::path& p, const std::vector<T>& v) {
  std::ofstream f(p, std::ios::binary);
  f.write(reinterpret_cast<const char*>(v.data()), std::streamsize(v.size() * sizeof(T)));
  ASSERT_TRUE(f.good()) << p;
}

template <class T>
std::vector<T> read_raw(const fs::path& p) {
  std::ifstream f(p, std::ios::binary | std::ios::ate);
  std::vector<T> v(std::size_t(f.tellg()) / sizeof(T));
  f.seekg(0);
  f.read(reinterpret_cast<char*>(v.data()), std::streamsize(v.size() * sizeof(T)));
  return v;
}

inline void write_split(const fs::path& d, const Split& s, std::size_t C) {
  fs::create_directories(d);
  write_raw(d / "train_x.f32", s.train_x);
  write_raw(d / "train_y.i32", s.train_y);
  write_raw(d / "test_x.f32", s.test_x);
  write_raw(d / "test_y.i32", s.test_y);
  std::ofstream(d / "shape.txt") << s.train_y.size() << " " << s.test_y.size() << " " << C << "\n";
}

inline bool have_sklearn() {
  return std::system("/usr/bin/python3 -c 'import sklearn' >/dev/null 2>&1") == 0;
}

// Runs tests/models/sklearn_reference.py MODEL DIR ARGS; returns its exit status.
inline int run_reference(const std::string& model, const fs::path& dir, const std::string& args) {
  const std::string cmd = "/usr/bin/python3 " + std::string(PLIES_SOURCE_DIR) + "/tests/models/sklearn_reference.py " +
                          model + " " + dir.string() + " " + args + " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return -1;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) std::fputs(buf, stderr);
  return ::pclose(p);
}

inline double balanced_accuracy(const std::vector<int32_t>& truth, const std::vector<int32_t>& pred, std::size_t K) {
  std::vector<double> hit(K, 0), tot(K, 0);
  for (std::size_t i = 0; i < truth.size(); ++i) {
    tot[std::size_t(truth[i])] += 1;
    if (pred[i] == truth[i]) hit[std::size_t(truth[i])] += 1;
  }
  double s = 0;
  std::size_t present = 0;
  for (std::size_t k = 0; k < K; ++k)
    if (tot[k] > 0) s += hit[k] / tot[k], ++present;
  return present ? s / double(present) : 0.0;
}

}  // namespace plies::test
