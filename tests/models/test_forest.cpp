// Random forest: balanced accuracy within 0.01 of scikit-learn's
// RandomForestClassifier(random_state=0) averaged over 10 folds; results
// independent of the thread count; save/load; bad input.
#include <gtest/gtest.h>

#include <numeric>

#include "infer/classical.hpp"
#include "infer/forest_predictor.hpp"
#include "infer/model_file.hpp"
#include "models/classical.hpp"
#include "models/forest.hpp"
#include "src/error.hpp"
#include "tests/models/alloc_counter.hpp"
#include "tests/models/parity_util.hpp"

using namespace plies;
using namespace plies::test;

namespace {

// 10 folds of `a`, grouped by episode (a seeded shuffle of the episodes).
void compare_folds(const Arrays& a, const std::string& name) {
  const std::size_t F = 10;
  int32_t E = 0;
  for (int32_t e : a.episode) E = std::max(E, e + 1);
  std::vector<int32_t> order(std::size_t(E), 0);
  std::iota(order.begin(), order.end(), 0);
  Rng rng(42);
  shuffle(order.begin(), order.end(), rng);
  std::vector<std::size_t> fold_of(order.size());
  for (std::size_t i = 0; i < order.size(); ++i) fold_of[std::size_t(order[i])] = i % F;

  const auto dir = temp_dir("forest_folds");
  std::vector<double> ours;
  for (std::size_t f = 0; f < F; ++f) {
    std::vector<bool> is_test(a.n());
    for (std::size_t i = 0; i < a.n(); ++i) is_test[i] = fold_of[std::size_t(a.episode[i])] == f;
    const Split s = split_by(a, is_test);
    write_split(dir / ("fold" + std::to_string(f)), s, a.C);
    auto p = fit_classical(ModelSpec::parse("forest"), s.train_x.data(), s.train_y.data(), s.train_y.size(), a.C, a.K,
                           /*seed=*/f, /*threads=*/2);
    std::vector<int32_t> pred(s.test_y.size());
    for (std::size_t i = 0; i < pred.size(); ++i) pred[i] = p->predict(s.test_x.data() + i * a.C);
    ours.push_back(balanced_accuracy(s.test_y, pred, a.K));
  }
  ASSERT_EQ(run_reference("forest", dir, "folds=10 trees=100"), 0);
  std::ifstream in(dir / "forest_bacc.txt");
  std::vector<double> theirs;
  for (double v; in >> v;) theirs.push_back(v);
  ASSERT_EQ(theirs.size(), F);
  const double mo = std::accumulate(ours.begin(), ours.end(), 0.0) / F;
  const double mt = std::accumulate(theirs.begin(), theirs.end(), 0.0) / F;
  std::printf("[ forest parity ] %s: %zu readings, %zu channels, %zu classes, 10 grouped folds: mean balanced accuracy "
              "plies %.4f, sklearn %.4f, difference %+.4f\n  per fold plies:  ",
              name.c_str(), a.n(), a.C, a.K, mo, mt, mo - mt);
  for (double v : ours) std::printf(" %.3f", v);
  std::printf("\n  per fold sklearn:");
  for (double v : theirs) std::printf(" %.3f", v);
  std::printf("\n");
  EXPECT_LE(std::fabs(mo - mt), 0.01);
  std::filesystem::remove_all(dir);
}

Split blob_split(std::size_t n, std::size_t C, std::size_t K, uint64_t seed) {
  Arrays a = blobs(n, C, K, seed);
  std::vector<bool> is_test(a.n());
  for (std::size_t i = 0; i < a.n(); ++i) is_test[i] = i % 4 == 0;
  return split_by(a, is_test);
}

}  // namespace

TEST(ForestParity, BalancedAccuracyMatchesSklearnOnSlipRecordings) {
  if (!have_sklearn()) GTEST_SKIP() << "no python3-sklearn";
  ASSERT_TRUE(have_slip()) << no_slip();
  compare_folds(slip(10), "slip recordings");
}

TEST(ForestParity, BalancedAccuracyMatchesSklearnOnBlobs) {
  if (!have_sklearn()) GTEST_SKIP() << "no python3-sklearn";
  compare_folds(blobs(4000, 15, 4, 77, 3.0), "overlapping blobs");
}

TEST(ForestFit, SameForestForAnyThreadCount) {
  const Split s = blob_split(1500, 15, 4, 4);
  ForestOptions opt;
  opt.trees = 12;
  auto one = fit_forest(opt, s.train_x.data(), s.train_y.data(), s.train_y.size(), 15, 4, 9, 1);
  auto three = fit_forest(opt, s.train_x.data(), s.train_y.data(), s.train_y.size(), 15, 4, 9, 3);
  EXPECT_EQ(one->weights().feature, three->weights().feature);
  EXPECT_EQ(one->weights().threshold, three->weights().threshold);
  EXPECT_EQ(one->weights().value, three->weights().value);
  auto other = fit_forest(opt, s.train_x.data(), s.train_y.data(), s.train_y.size(), 15, 4, 10, 1);
  EXPECT_NE(one->weights().threshold, other->weights().threshold) << "the seed must matter";
  // The spec's seed overrides the run's.
  opt.seed = 9;
  auto spec_seed = fit_forest(opt, s.train_x.data(), s.train_y.data(), s.train_y.size(), 15, 4, 123, 2);
  EXPECT_EQ(one->weights().threshold, spec_seed->weights().threshold);
}

TEST(ForestFit, DepthAndSplitLimits) {
  const Split s = blob_split(2000, 15, 4, 6);
  auto stump = fit_classical(ModelSpec::parse("forest:trees=5,max_depth=1"), s.train_x.data(), s.train_y.data(),
                             s.train_y.size(), 15, 4, 0, 2);
  const auto& w = dynamic_cast<const ForestPredictor&>(*stump).weights();
  EXPECT_EQ(w.feature.size(), 15u);  // 5 trees x (root + 2 leaves)
  auto coarse = fit_classical(ModelSpec::parse("forest:trees=5,min_samples_split=400,max_features=all"),
                              s.train_x.data(), s.train_y.data(), s.train_y.size(), 15, 4, 0, 2);
  auto fine = fit_classical(ModelSpec::parse("forest:trees=5,max_features=all"), s.train_x.data(), s.train_y.data(),
                            s.train_y.size(), 15, 4, 0, 2);
  EXPECT_LT(dynamic_cast<const ForestPredictor&>(*coarse).num_nodes(),
            dynamic_cast<const ForestPredictor&>(*fine).num_nodes());
}

TEST(ForestModel, SaveLoadRoundTripAnyShape) {
  for (auto [C, K] : {std::pair<std::size_t, std::size_t>{15, 4}, {1, 2}, {30, 6}}) {
    const Split s = blob_split(800, C, K, C + K);
    ClassicalModel m;
    m.spec = "forest:trees=20";
    for (std::size_t k = 0; k < K; ++k) m.classes.push_back("c" + std::to_string(k));
    for (std::size_t c = 0; c < C; ++c) m.channels.push_back("ch" + std::to_string(c));
    m.scaler.mean.assign(C, 0.0f);
    m.scaler.scale.assign(C, 1.0f);
    m.predictor = fit_classical(ModelSpec::parse(m.spec), s.train_x.data(), s.train_y.data(), s.train_y.size(), C, K, 3, 2);
    const auto path = (temp_dir("forest_rt") / "m.plies").string();
    save_classical_model(m, path);
    const ClassicalModel back = load_classical_model(path);
    ASSERT_EQ(back.predictor->kind(), "forest");
    std::vector<float> a(K), b(K);
    for (std::size_t i = 0; i < s.test_y.size(); ++i) {
      m.predictor->predict_proba(s.test_x.data() + i * C, a.data());
      back.predictor->predict_proba(s.test_x.data() + i * C, b.data());
      ASSERT_EQ(a, b);
      float total = 0;
      for (float v : a) total += v;
      ASSERT_NEAR(total, 1.0f, 1e-5f);
    }
    std::filesystem::remove_all(std::filesystem::path(path).parent_path());
  }
}

TEST(ForestPredict, PredictProbaMakesNoAllocation) {
  const Split s = blob_split(800, 15, 4, 3);
  auto p = fit_classical(ModelSpec::parse("forest:trees=30"), s.train_x.data(), s.train_y.data(), s.train_y.size(), 15,
                         4, 0, 2);
  EXPECT_EQ(allocations_while_predicting(*p, s.test_x.data(), 100, 15, 4), 0);
}

TEST(ForestSpec, BadParametersAreUsageErrors) {
  for (const char* text : {"forest:depth=3", "forest:trees=0", "forest:max_depth=-1", "forest:min_samples_split=1",
                           "forest:max_features=most", "forest:max_features=0", "forest:seed=-2"}) {
    try {
      check_classical_spec(ModelSpec::parse(text));
      ADD_FAILURE() << text << " was accepted";
    } catch (const UsageError& e) {
      EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("forest"), std::string::npos) << e.what();
    }
  }
  const Split s = blob_split(100, 3, 2, 1);
  EXPECT_THROW(fit_classical(ModelSpec::parse("forest:max_features=4"), s.train_x.data(), s.train_y.data(),
                             s.train_y.size(), 3, 2, 0, 1),
               UsageError);
}

TEST(ForestModel, DamagedOrForeignFilesAreRejected) {
  const Split s = blob_split(300, 4, 2, 1);
  ClassicalModel m;
  m.spec = "svm";
  m.classes = {"a", "b"};
  m.channels = {"w", "x", "y", "z"};
  m.scaler.mean.assign(4, 0.0f);
  m.scaler.scale.assign(4, 1.0f);
  m.predictor = fit_classical(ModelSpec::parse("svm"), s.train_x.data(), s.train_y.data(), s.train_y.size(), 4, 2, 0, 1);
  const auto path = (temp_dir("forest_kind") / "svm.plies").string();
  save_classical_model(m, path);
  try {
    load_forest_predictor(read_model_file(path));
    ADD_FAILURE() << "an svm file loaded as forest";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ": a svm model, expected forest"), std::string::npos) << e.what();
  }
  // A child pointing back at its parent (a loop) is refused, naming the file.
  auto f = fit_forest(ForestOptions{}, s.train_x.data(), s.train_y.data(), s.train_y.size(), 4, 2, 0, 1);
  ModelFile mf;
  mf.kind = "forest";
  mf.path = "loop.plies";
  f->save(mf);
  auto left = mf.get_i32("forest.left");
  left[0] = 0;
  mf.put_i32("forest.left", left.data(), {int64_t(left.size())});
  try {
    load_forest_predictor(mf);
    ADD_FAILURE() << "a looping tree loaded";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("loop.plies: forest: node 0"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(std::filesystem::path(path).parent_path());
}
