// kNN against a plain reference implementation, both search paths, the
// scikit-learn voting rules, file round trip, bad input, and no heap
// allocation in predict_proba.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <limits>
#include <filesystem>
#include <numeric>

#include "infer/classical.hpp"
#include "models/classical.hpp"
#include "models/knn.hpp"
#include "src/error.hpp"
#include "src/rng.hpp"
#include "tests/models/alloc_counter.hpp"

using namespace plies;

namespace {

struct Data {
  std::size_t n, C, K;
  std::vector<float> X;
  std::vector<int32_t> y;
};

Data knn_data(std::size_t n, std::size_t C, std::size_t K, uint64_t seed, bool quantised = false) {
  Data d{n, C, K, {}, {}};
  Rng rng(seed);
  for (std::size_t i = 0; i < n; ++i) {
    const int32_t k = int32_t(rng.below(K));
    for (std::size_t c = 0; c < C; ++c) {
      double v = 0.5 * k * (c % 2) + rng.normal();
      if (quantised) v = std::round(v * 2.0) / 2.0;  // many exact ties in distance
      d.X.push_back(float(v));
    }
    d.y.push_back(k);
  }
  return d;
}

// The plain reference: every distance in double, sort by (distance, index).
std::vector<std::pair<double, int32_t>> reference_neighbours(const Data& d, const float* q, int k) {
  std::vector<std::pair<double, int32_t>> all;
  for (std::size_t i = 0; i < d.n; ++i) {
    double s = 0;
    for (std::size_t c = 0; c < d.C; ++c) {
      const double t = double(q[c]) - double(d.X[i * d.C + c]);
      s += t * t;
    }
    all.push_back({s, int32_t(i)});
  }
  std::sort(all.begin(), all.end());
  all.resize(std::size_t(k));
  return all;
}

std::unique_ptr<KnnPredictor> make(const Data& d, int k, KnnWeights w, KnnAlgorithm a, int leaf = 32) {
  KnnConfig cfg;
  cfg.k = k;
  cfg.weights = w;
  cfg.algorithm = a;
  cfg.leaf_size = leaf;
  return fit_knn(cfg, d.X.data(), d.y.data(), d.n, d.C, d.K);
}

}  // namespace

class KnnSearch : public ::testing::TestWithParam<std::tuple<KnnAlgorithm, bool>> {};

TEST_P(KnnSearch, MatchesReferenceNeighbours) {
  const auto [algo, quantised] = GetParam();
  const Data d = knn_data(3000, 7, 3, 11, quantised);
  const Data q = knn_data(200, 7, 3, 12, quantised);
  for (int k : {1, 3, 10}) {
    auto knn = make(d, k, KnnWeights::Distance, algo, 8);
    std::vector<int32_t> idx(static_cast<std::size_t>(k));
    std::vector<double> dist(static_cast<std::size_t>(k));
    for (std::size_t i = 0; i < q.n; ++i) {
      const float* z = q.X.data() + i * q.C;
      knn->kneighbors(z, idx.data(), dist.data());
      const auto ref = reference_neighbours(d, z, k);
      for (int j = 0; j < k; ++j) {
        ASSERT_EQ(idx[std::size_t(j)], ref[std::size_t(j)].second) << "query " << i << " rank " << j;
        ASSERT_EQ(dist[std::size_t(j)], std::sqrt(ref[std::size_t(j)].first));
      }
    }
  }
}

INSTANTIATE_TEST_SUITE_P(BruteAndTree, KnnSearch,
                         ::testing::Combine(::testing::Values(KnnAlgorithm::Brute, KnnAlgorithm::Tree),
                                            ::testing::Bool()));

// The tree's leaves hold 8-bit codes; its bounds carry the quantisation error,
// so it must stay exact where codes are coarsest or degenerate: duplicated
// rows, a constant channel, channels a million times apart in scale, queries
// on training rows (distance 0), more than 16 channels (two SIMD chunks), and
// leaves of one reading up to 256.
TEST(Knn, TreeStaysExactOnHardGeometry) {
  for (const std::size_t C : {std::size_t(15), std::size_t(20)}) {
    Data d = knn_data(1500, C, 3, 21);
    for (std::size_t i = 0; i < d.n; ++i) {
      float* x = d.X.data() + i * C;
      x[1] = 3.0f;                                 // constant channel
      x[2] *= 1000.0f;                             // wide
      x[3] *= 0.001f;                              // narrow
      if (i % 3 == 1) std::copy_n(x - C, C, x);    // duplicates of the previous row
    }
    for (std::size_t i = 1; i < d.n; i += 3) d.y[i] = d.y[i - 1];
    Data q = knn_data(60, C, 3, 22);
    for (std::size_t i = 0; i < q.n; ++i) {
      float* z = q.X.data() + i * C;
      if (i % 2 == 0) std::copy_n(d.X.data() + (i * 37 % d.n) * C, C, z);  // on a training row
      else z[1] = 3.0f, z[2] *= 1000.0f, z[3] *= 0.001f;
    }
    for (const int leaf : {1, 5, 64, 256}) {
      auto knn = make(d, 10, KnnWeights::Distance, KnnAlgorithm::Tree, leaf);
      ASSERT_TRUE(knn->uses_tree());
      std::vector<int32_t> idx(10);
      std::vector<double> dist(10);
      for (std::size_t i = 0; i < q.n; ++i) {
        const float* z = q.X.data() + i * C;
        knn->kneighbors(z, idx.data(), dist.data());
        const auto ref = reference_neighbours(d, z, 10);
        for (std::size_t j = 0; j < 10; ++j) {
          ASSERT_EQ(idx[j], ref[j].second) << "C " << C << " leaf " << leaf << " query " << i << " rank " << j;
          ASSERT_EQ(dist[j], std::sqrt(ref[j].first));
        }
      }
    }
  }
}

TEST(Knn, AutoPicksTreeForLargeSets) {
  const Data small = knn_data(100, 15, 4, 1), large = knn_data(KnnPredictor::kTreeMinRows, 15, 4, 2);
  EXPECT_FALSE(make(small, 10, KnnWeights::Distance, KnnAlgorithm::Auto)->uses_tree());
  EXPECT_TRUE(make(large, 10, KnnWeights::Distance, KnnAlgorithm::Auto)->uses_tree());
}

TEST(Knn, ZeroDistanceTakesAllTheWeight) {
  // Training: class 1 exactly at the query, four class-0 readings very close.
  Data d{5, 2, 2, {0, 0, 1e-3f, 0, -1e-3f, 0, 0, 1e-3f, 0, -1e-3f}, {1, 0, 0, 0, 0}};
  auto knn = make(d, 5, KnnWeights::Distance, KnnAlgorithm::Brute);
  const float z[2] = {0, 0};
  float p[2];
  knn->predict_proba(z, p);
  EXPECT_EQ(p[0], 0.0f);
  EXPECT_EQ(p[1], 1.0f);
  EXPECT_EQ(knn->predict(z), 1);
}

TEST(Knn, VoteTiesGoToTheSmallestClass) {
  // Two neighbours at equal distance, classes 2 and 1: a tie, class 1 wins.
  Data d{2, 1, 3, {-1, 1}, {2, 1}};
  const float z[1] = {0};
  for (auto w : {KnnWeights::Uniform, KnnWeights::Distance}) {
    auto knn = make(d, 2, w, KnnAlgorithm::Brute);
    EXPECT_EQ(knn->predict(z), 1);
    float p[3];
    knn->predict_proba(z, p);
    EXPECT_FLOAT_EQ(p[1], 0.5f);
    EXPECT_FLOAT_EQ(p[2], 0.5f);
  }
}

TEST(Knn, DistanceWeightedProbabilities) {
  Data d{3, 1, 2, {1, 2, 4}, {0, 1, 1}};
  auto knn = make(d, 3, KnnWeights::Distance, KnnAlgorithm::Tree, 1);
  const float z[1] = {0};
  float p[2];
  knn->predict_proba(z, p);
  const double w0 = 1.0, w1 = 0.5 + 0.25;
  EXPECT_NEAR(p[0], w0 / (w0 + w1), 1e-7);
  EXPECT_NEAR(p[1], w1 / (w0 + w1), 1e-7);
  EXPECT_EQ(knn->predict(z), 0);
}

// Batches (8-query brute force below kTreeMinRows readings, the tree from
// there) and the engine's one-search predict_with_proba give exactly what
// the single-reading calls give.
TEST(Knn, BatchEqualsSingle) {
  for (const std::size_t n : {std::size_t(2000), KnnPredictor::kTreeMinRows + 1000}) {
    const Data d = knn_data(n, 15, 4, 5), q = knn_data(500, 15, 4, 6);
    auto knn = make(d, 10, KnnWeights::Distance, KnnAlgorithm::Auto);
    ASSERT_EQ(knn->uses_tree(), n >= KnnPredictor::kTreeMinRows);
    std::vector<float> P(q.n * 4), p(4), pw(4);
    std::vector<int> labels(q.n);
    knn->set_threads(2);
    knn->predict_proba_batch(q.X.data(), q.n, P.data());
    knn->predict_batch(q.X.data(), q.n, labels.data());
    for (std::size_t i = 0; i < q.n; ++i) {
      const float* z = q.X.data() + i * q.C;
      knn->predict_proba(z, p.data());
      const int label = knn->predict(z);
      ASSERT_EQ(labels[i], label) << "n " << n << " query " << i;
      ASSERT_EQ(knn->predict_with_proba(z, pw.data()), label);
      for (int c = 0; c < 4; ++c) {
        ASSERT_EQ(P[i * 4 + std::size_t(c)], p[std::size_t(c)]);
        ASSERT_EQ(pw[std::size_t(c)], p[std::size_t(c)]);
      }
    }
  }
}

TEST(Knn, PredictProbaMakesNoHeapAllocation) {
  for (auto algo : {KnnAlgorithm::Brute, KnnAlgorithm::Tree}) {
    const Data d = knn_data(5000, 15, 4, 8), q = knn_data(50, 15, 4, 9);
    auto knn = make(d, 10, KnnWeights::Distance, algo);
    EXPECT_EQ(test::allocations_while_predicting(*knn, q.X.data(), q.n, q.C, 4), 0) << knn_algorithm_name(algo);
    float p[4];
    const long before = test::g_allocations.load();
    for (std::size_t i = 0; i < q.n; ++i) (void)knn->predict_with_proba(q.X.data() + i * q.C, p);
    EXPECT_EQ(test::g_allocations.load() - before, 0) << "predict_with_proba, " << knn_algorithm_name(algo);
  }
}

TEST(Knn, SaveLoadRoundTrip) {
  const Data d = knn_data(1000, 6, 3, 3), q = knn_data(100, 6, 3, 4);
  ClassicalModel m;
  m.spec = "knn:k=7,weights=distance";
  m.classes = {"a", "b", "c"};
  m.channels = {"c0", "c1", "c2", "c3", "c4", "c5"};
  m.scaler.mean.assign(6, 0.5f);
  m.scaler.scale.assign(6, 2.0f);
  m.predictor = make(d, 7, KnnWeights::Distance, KnnAlgorithm::Auto);
  const std::string path = (std::filesystem::temp_directory_path() / "plies_knn_roundtrip.plies").string();
  save_classical_model(m, path);
  const ClassicalModel r = load_classical_model(path);
  EXPECT_EQ(r.spec, m.spec);
  EXPECT_EQ(r.classes, m.classes);
  EXPECT_EQ(r.channels, m.channels);
  EXPECT_EQ(r.scaler.mean, m.scaler.mean);
  EXPECT_EQ(r.predictor->kind(), "knn");
  float a[3], b[3];
  for (std::size_t i = 0; i < q.n; ++i) {
    m.predictor->predict_proba(q.X.data() + i * 6, a);
    r.predictor->predict_proba(q.X.data() + i * 6, b);
    for (int c = 0; c < 3; ++c) ASSERT_EQ(a[c], b[c]);
  }
  // Read as a specific other kind: a clear message naming the file.
  try {
    read_model_file(path, "svm");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("a knn model, expected svm"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos);
  }
  std::filesystem::remove(path);
}

TEST(Knn, BadSpecsAreUsageErrors) {
  auto msg = [](const std::string& spec) {
    try {
      check_classical_spec(ModelSpec::parse(spec));
    } catch (const UsageError& e) {
      return std::string(e.what());
    }
    return std::string();
  };
  EXPECT_NE(msg("knn:q=1").find("unknown parameter 'q'"), std::string::npos);
  EXPECT_NE(msg("knn:k=0").find("k=0"), std::string::npos);
  EXPECT_NE(msg("knn:k=ten").find("not an integer"), std::string::npos);
  EXPECT_NE(msg("knn:weights=cubic").find("weights"), std::string::npos);
  EXPECT_NE(msg("kmeans").find("unknown model 'kmeans'"), std::string::npos);
  EXPECT_EQ(msg("knn:k=10,weights=distance"), "");
  EXPECT_THROW(ModelSpec::parse("knn:k"), UsageError);
  EXPECT_THROW(ModelSpec::parse("knn:k=1,"), UsageError);
  EXPECT_THROW(ModelSpec::parse(":k=1"), UsageError);
  EXPECT_EQ(ModelSpec::parse("knn: weights=distance, k=10").str(), "knn:k=10,weights=distance");
}

TEST(Knn, KLargerThanTrainingSetIsAnError) {
  const Data d = knn_data(5, 3, 2, 1);
  try {
    fit_classical(ModelSpec::parse("knn:k=10"), d.X.data(), d.y.data(), d.n, d.C, d.K, 0, 1);
    FAIL() << "expected an error";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("larger than the training set (5 readings)"), std::string::npos) << e.what();
  }
}

TEST(Knn, NonFiniteReadingIsInvalidAndHarmless) {
  const Data d = knn_data(3000, 15, 4, 21), q = knn_data(16, 15, 4, 22);
  for (auto algo : {KnnAlgorithm::Brute, KnnAlgorithm::Tree}) {
    auto knn = make(d, 10, KnnWeights::Distance, algo);
    std::vector<float> bad(q.X.begin(), q.X.begin() + 15);
    bad[3] = std::numeric_limits<float>::quiet_NaN();
    float p[4], r[4];
    knn->predict_proba(bad.data(), p);
    EXPECT_TRUE(std::isnan(p[0]));
    EXPECT_EQ(knn->predict(bad.data()), -1);
    // The next valid reading is unaffected, single and in a batch with a bad row.
    knn->predict_proba(q.X.data() + 15, r);
    auto fresh = make(d, 10, KnnWeights::Distance, algo);
    float e[4];
    fresh->predict_proba(q.X.data() + 15, e);
    for (int c = 0; c < 4; ++c) EXPECT_EQ(r[c], e[c]);
    std::vector<float> Z(q.X);
    Z[5 * 15 + 2] = std::numeric_limits<float>::infinity();
    std::vector<int> out(16);
    knn->predict_batch(Z.data(), 16, out.data());
    EXPECT_EQ(out[5], -1);
    EXPECT_EQ(out[1], fresh->predict(q.X.data() + 15));
  }
}
