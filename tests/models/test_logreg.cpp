// Multinomial logistic regression: probabilities within 1e-3 of
// scikit-learn's LogisticRegression(multi_class='multinomial') converged
// tightly; save/load; bad input.
#include <gtest/gtest.h>

#include "infer/classical.hpp"
#include "infer/logreg_predictor.hpp"
#include "infer/model_file.hpp"
#include "models/classical.hpp"
#include "models/logreg.hpp"
#include "src/error.hpp"
#include "tests/models/alloc_counter.hpp"
#include "tests/models/parity_util.hpp"

using namespace plies;
using namespace plies::test;

namespace {

Split blob_split(std::size_t n, std::size_t C, std::size_t K, uint64_t seed, double spread = 1.0) {
  Arrays a = blobs(n, C, K, seed, spread);
  std::vector<bool> is_test(a.n());
  for (std::size_t i = 0; i < a.n(); ++i) is_test[i] = i % 3 == 0;
  return split_by(a, is_test);
}

struct Diff {
  double max_tight = 0, max_default = 0;
};

// Fits ours with `spec`; returns the max |proba - sklearn's| against a tight
// sklearn fit (tol=1e-10, max_iter=10000) and the default one (tol=1e-4,
// max_iter=250).
Diff compare(const Split& s, std::size_t C, std::size_t K, const std::string& params, const std::string& c_arg,
             const std::string& name) {
  const auto dir = temp_dir("logreg");
  write_split(dir, s, C);
  EXPECT_EQ(run_reference("logreg", dir, c_arg + " max_iter=250 tol=1e-4"), 0);
  const auto loose = read_raw<double>(dir / "logreg_proba.f64");
  std::ifstream it(dir / "logreg_iter.txt");
  int loose_iter = 0;
  it >> loose_iter;
  EXPECT_EQ(run_reference("logreg", dir, c_arg + " max_iter=10000 tol=1e-10"), 0);
  const auto tight = read_raw<double>(dir / "logreg_proba.f64");
  EXPECT_EQ(tight.size(), s.test_y.size() * K);
  LogregFitInfo info;
  auto p = fit_logreg(logreg_options(ModelSpec::parse("logreg" + params)), s.train_x.data(), s.train_y.data(),
                      s.train_y.size(), C, K, &info);
  std::vector<float> proba(K);
  Diff d;
  for (std::size_t i = 0; i < s.test_y.size(); ++i) {
    p->predict_proba(s.test_x.data() + i * C, proba.data());
    for (std::size_t k = 0; k < K; ++k) {
      d.max_tight = std::max(d.max_tight, std::fabs(double(proba[k]) - tight[i * K + k]));
      d.max_default = std::max(d.max_default, std::fabs(double(proba[k]) - loose[i * K + k]));
    }
  }
  std::printf("[ logreg parity ] %s: %zu train / %zu test; ours %lld L-BFGS iterations (max|grad| %.1e); "
              "max |proba diff| vs sklearn tight (tol=1e-10) %.2e, vs sklearn default (tol=1e-4, %d iterations) %.2e\n",
              name.c_str(), s.train_y.size(), s.test_y.size(), info.iterations, info.max_abs_grad, d.max_tight,
              loose_iter, d.max_default);
  std::filesystem::remove_all(dir);
  return d;
}

}  // namespace

TEST(LogregParity, ProbabilitiesMatchSklearnOnBlobs) {
  if (!have_sklearn()) GTEST_SKIP() << "no python3-sklearn";
  const Split s = blob_split(9000, 15, 4, 17);
  EXPECT_LT(compare(s, 15, 4, "", "C=1", "blobs 15 ch 4 classes, C=1").max_tight, 1e-3);
  EXPECT_LT(compare(s, 15, 4, ":C=0.01", "C=0.01", "blobs 15 ch 4 classes, C=0.01").max_tight, 1e-3);
  // Well separated blobs and a weak penalty: ill-conditioned.
  const Split t = blob_split(6000, 15, 4, 19, 0.35);
  EXPECT_LT(compare(t, 15, 4, ":C=100", "C=100", "separated blobs, C=100").max_tight, 1e-3);
}

TEST(LogregParity, ProbabilitiesMatchSklearnOnSlipRecordings) {
  if (!have_sklearn()) GTEST_SKIP() << "no python3-sklearn";
  ASSERT_TRUE(have_slip()) << no_slip();
  Arrays a = slip(5);
  std::vector<bool> is_test(a.n());
  for (std::size_t i = 0; i < a.n(); ++i) is_test[i] = a.episode[i] % 4 == 0;
  EXPECT_LT(compare(split_by(a, is_test), a.C, 2, "", "C=1", "slip recordings 30 ch, C=1").max_tight, 1e-3);
}

TEST(LogregModel, SaveLoadRoundTripAnyShape) {
  for (auto [C, K] : {std::pair<std::size_t, std::size_t>{15, 4}, {3, 2}, {30, 7}}) {
    const Split s = blob_split(900, C, K, C * 10 + K);
    ClassicalModel m;
    m.spec = "logreg:C=2";
    for (std::size_t k = 0; k < K; ++k) m.classes.push_back("c" + std::to_string(k));
    for (std::size_t c = 0; c < C; ++c) m.channels.push_back("ch" + std::to_string(c));
    m.scaler.mean.assign(C, 0.0f);
    m.scaler.scale.assign(C, 1.0f);
    m.predictor = fit_classical(ModelSpec::parse(m.spec), s.train_x.data(), s.train_y.data(), s.train_y.size(), C, K, 0, 1);
    const auto path = (temp_dir("logreg_rt") / "m.plies").string();
    save_classical_model(m, path);
    const ClassicalModel back = load_classical_model(path);
    ASSERT_EQ(back.predictor->kind(), "logreg");
    std::vector<float> a(K), b(K), batch(s.test_y.size() * K);
    back.predictor->predict_proba_batch(s.test_x.data(), s.test_y.size(), batch.data());
    for (std::size_t i = 0; i < s.test_y.size(); ++i) {
      m.predictor->predict_proba(s.test_x.data() + i * C, a.data());
      back.predictor->predict_proba(s.test_x.data() + i * C, b.data());
      ASSERT_EQ(a, b);
      ASSERT_TRUE(std::equal(a.begin(), a.end(), batch.begin() + long(i * K)));
      float total = 0;
      for (float v : a) total += v;
      ASSERT_NEAR(total, 1.0f, 1e-5f);
    }
    std::filesystem::remove_all(std::filesystem::path(path).parent_path());
  }
}

TEST(LogregPredict, PredictProbaMakesNoAllocation) {
  const Split s = blob_split(600, 15, 4, 3);
  auto p = fit_classical(ModelSpec::parse("logreg"), s.train_x.data(), s.train_y.data(), s.train_y.size(), 15, 4, 0, 1);
  EXPECT_EQ(allocations_while_predicting(*p, s.test_x.data(), 100, 15, 4), 0);
  // The check itself sees an allocation when there is one.
  struct Allocating {
    void predict_proba(const float*, float* out) const { out[0] = float(std::vector<float>(8, 1.0f)[3]); }
    int predict(const float*) const { return 0; }
  };
  EXPECT_EQ(allocations_while_predicting(Allocating{}, s.test_x.data(), 10, 15, 4), 10);
}

TEST(LogregSpec, BadParametersAreUsageErrors) {
  for (const char* text : {"logreg:k=3", "logreg:C=0", "logreg:max_iter=0", "logreg:max_iter=x", "logreg:penalty=l1"}) {
    try {
      check_classical_spec(ModelSpec::parse(text));
      ADD_FAILURE() << text << " was accepted";
    } catch (const UsageError& e) {
      EXPECT_EQ(std::string(e.what()).find('\n'), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("logreg"), std::string::npos) << e.what();
    }
  }
}

TEST(LogregModel, ModelFileOfAnotherKindIsRejected) {
  const Split s = blob_split(300, 4, 2, 1);
  ClassicalModel m;
  m.spec = "forest:trees=3";
  m.classes = {"a", "b"};
  m.channels = {"w", "x", "y", "z"};
  m.scaler.mean.assign(4, 0.0f);
  m.scaler.scale.assign(4, 1.0f);
  m.predictor = fit_classical(ModelSpec::parse(m.spec), s.train_x.data(), s.train_y.data(), s.train_y.size(), 4, 2, 0, 1);
  const auto path = (temp_dir("logreg_kind") / "forest.plies").string();
  save_classical_model(m, path);
  try {
    load_logreg_predictor(read_model_file(path));
    ADD_FAILURE() << "a forest file loaded as logreg";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(path + ": a forest model, expected logreg"), std::string::npos) << e.what();
  }
  // Wrong shapes in a logreg file name the tensor.
  ModelFile f;
  f.kind = "logreg";
  f.path = "bad.plies";
  f.config["logreg"] = {{"num_features", 4}, {"num_classes", 2}};
  const std::vector<double> w(6, 0.0), b(2, 0.0);
  f.put_f64("logreg.coef", w.data(), {2, 3});
  f.put_f64("logreg.intercept", b.data(), {2});
  EXPECT_THROW(load_logreg_predictor(f), Error);
  std::filesystem::remove_all(std::filesystem::path(path).parent_path());
}
