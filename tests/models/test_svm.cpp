// RBF SVM: the predict side reproduces libsvm exactly; the pair-parallel fit
// is libsvm's svm_train; predictions match scikit-learn's SVC on >= 99.9% of
// readings; save/load; bad input.
#include <gtest/gtest.h>
#include <libsvm/svm.h>

#include <cstdlib>

#include "infer/classical.hpp"
#include "infer/model_file.hpp"
#include "infer/svm_predictor.hpp"
#include "models/classical.hpp"
#include "models/logreg.hpp"
#include "models/svm.hpp"
#include "src/error.hpp"
#include "tests/models/alloc_counter.hpp"
#include "tests/models/parity_util.hpp"

using namespace plies;
using namespace plies::test;

namespace {

void quiet(const char*) {}

// libsvm rows for Z [n, C], every index present.
struct Rows {
  std::vector<svm_node> nodes;
  std::vector<svm_node*> ptr;
  Rows(const float* Z, std::size_t n, std::size_t C) : nodes(n * (C + 1)), ptr(n) {
    for (std::size_t i = 0; i < n; ++i) {
      for (std::size_t c = 0; c < C; ++c) nodes[i * (C + 1) + c] = {int(c) + 1, double(Z[i * C + c])};
      nodes[i * (C + 1) + C] = {-1, 0.0};
      ptr[i] = nodes.data() + i * (C + 1);
    }
  }
};

// A whole libsvm multi-class model trained by svm_train itself, on readings
// sorted by class (so libsvm's class order is ascending, as scikit-learn's).
struct LibsvmFit {
  Split s;
  std::size_t C, K;
  std::vector<float> sorted_x;
  std::vector<double> sorted_y;
  std::unique_ptr<Rows> rows;
  svm_model* model = nullptr;
  ~LibsvmFit() {
    if (model) svm_free_and_destroy_model(&model);
  }
};

std::unique_ptr<LibsvmFit> libsvm_fit(const Split& s, std::size_t C, std::size_t K, double gamma, bool probability) {
  svm_set_print_string_function(&quiet);
  auto f = std::make_unique<LibsvmFit>();
  f->s = s;
  f->C = C;
  f->K = K;
  for (int32_t k = 0; k < int32_t(K); ++k)
    for (std::size_t i = 0; i < s.train_y.size(); ++i)
      if (s.train_y[i] == k) {
        f->sorted_x.insert(f->sorted_x.end(), s.train_x.begin() + long(i * C), s.train_x.begin() + long((i + 1) * C));
        f->sorted_y.push_back(k);
      }
  f->rows = std::make_unique<Rows>(f->sorted_x.data(), f->sorted_y.size(), C);
  svm_problem prob{int(f->sorted_y.size()), f->sorted_y.data(), f->rows->ptr.data()};
  svm_parameter p{};
  p.svm_type = C_SVC;
  p.kernel_type = RBF;
  p.gamma = gamma;
  p.cache_size = 200;
  p.eps = 1e-3;
  p.C = 1.0;
  p.shrinking = 1;
  p.probability = probability;
  std::srand(1);
  f->model = svm_train(&prob, &p);
  return f;
}

SvmWeights weights_of(const svm_model* m, std::size_t C, std::size_t K) {
  SvmWeights w;
  w.num_features = C;
  w.num_classes = K;
  w.gamma = m->param.gamma;
  const int Kp = m->nr_class, L = m->l, P = Kp * (Kp - 1) / 2;
  for (int i = 0; i < Kp; ++i) {
    w.classes.push_back(m->label[i]);
    w.nsv.push_back(m->nSV[i]);
  }
  for (int l = 0; l < L; ++l)
    for (const svm_node* x = m->SV[l]; x->index != -1; ++x) w.sv.push_back(float(x->value));
  for (int k = 0; k + 1 < Kp; ++k) w.coef.insert(w.coef.end(), m->sv_coef[k], m->sv_coef[k] + L);
  w.rho.assign(m->rho, m->rho + P);
  if (m->probA) {
    w.prob_a.assign(m->probA, m->probA + P);
    w.prob_b.assign(m->probB, m->probB + P);
  }
  return w;
}

Split blob_split(std::size_t n, std::size_t C, std::size_t K, uint64_t seed) {
  Arrays a = blobs(n, C, K, seed);
  std::vector<bool> is_test(a.n());
  for (std::size_t i = 0; i < a.n(); ++i) is_test[i] = i % 2 == 1;
  return split_by(a, is_test);
}

Split slip_split() {
  Arrays a = slip(10);
  std::vector<bool> is_test(a.n());
  for (std::size_t i = 0; i < a.n(); ++i) is_test[i] = a.episode[i] % 4 == 0;
  return split_by(a, is_test);
}

void expect_reproduces_libsvm(const Split& s, std::size_t C, std::size_t K) {
  SvmOptions opt;
  const double gamma = svm_gamma(opt, s.train_x.data(), s.train_y.size(), C);
  auto f = libsvm_fit(s, C, K, gamma, /*probability=*/true);
  ASSERT_EQ(f->model->nr_class, int(K));
  SvmPredictor pred(weights_of(f->model, C, K));
  Rows test(s.test_x.data(), s.test_y.size(), C);
  const std::size_t P = K * (K - 1) / 2;
  std::vector<double> ours(P), theirs(P), prob(K);
  std::vector<float> proba(K);
  for (std::size_t i = 0; i < s.test_y.size(); ++i) {
    const float* z = s.test_x.data() + i * C;
    pred.decision_values(z, ours.data());
    svm_predict_values(f->model, test.ptr[i], theirs.data());
    for (std::size_t p = 0; p < P; ++p) ASSERT_EQ(ours[p], theirs[p]) << "reading " << i << " pair " << p;
    const double label = svm_predict_probability(f->model, test.ptr[i], prob.data());
    pred.predict_proba(z, proba.data());
    for (std::size_t k = 0; k < K; ++k) ASSERT_EQ(proba[k], float(prob[k])) << "reading " << i << " class " << k;
    // libsvm's predict with probabilities is the argmax of proba; ours (as
    // scikit-learn's SVC.predict) is the vote: compare with svm_predict.
    (void)label;
  }
  // The vote against svm_predict on a model without probabilities.
  auto g = libsvm_fit(s, C, K, gamma, /*probability=*/false);
  SvmPredictor vote(weights_of(g->model, C, K));
  for (std::size_t i = 0; i < s.test_y.size(); ++i)
    ASSERT_EQ(vote.predict(s.test_x.data() + i * C), int(svm_predict(g->model, test.ptr[i]))) << "reading " << i;
}

}  // namespace

TEST(SvmPredict, ReproducesLibsvmFourClasses) {
  expect_reproduces_libsvm(blob_split(1600, 15, 4, 11), 15, 4);
}

TEST(SvmPredict, ReproducesLibsvmTwoClassesSlip) {
  ASSERT_TRUE(have_slip()) << no_slip();
  const Split all = slip_split();
  Split s = all;  // every second training reading: both classes, a quick fit
  s.train_x.clear();
  s.train_y.clear();
  for (std::size_t i = 0; i < all.train_y.size(); i += 2) {
    s.train_x.insert(s.train_x.end(), all.train_x.begin() + long(i * 30), all.train_x.begin() + long((i + 1) * 30));
    s.train_y.push_back(all.train_y[i]);
  }
  expect_reproduces_libsvm(s, 30, 2);
}

TEST(SvmFit, PairParallelFitIsSvmTrain) {
  const std::size_t C = 15, K = 4;
  const Split s = blob_split(2000, C, K, 5);
  SvmOptions opt;
  const double gamma = svm_gamma(opt, s.train_x.data(), s.train_y.size(), C);
  auto f = libsvm_fit(s, C, K, gamma, false);
  const SvmWeights ref = weights_of(f->model, C, K);
  for (int threads : {1, 2, 3}) {
    auto p = fit_svm(opt, s.train_x.data(), s.train_y.data(), s.train_y.size(), C, K, 0, threads);
    const SvmWeights& w = p->weights();
    EXPECT_EQ(w.gamma, ref.gamma);
    EXPECT_EQ(w.classes, ref.classes);
    EXPECT_EQ(w.nsv, ref.nsv);
    EXPECT_EQ(w.sv, ref.sv);
    EXPECT_EQ(w.coef, ref.coef);
    EXPECT_EQ(w.rho, ref.rho);
  }
}

namespace {

double sklearn_agreement(const Split& s, std::size_t C, std::size_t K, const std::string& spec_params,
                         const std::string& py_args, const std::string& name) {
  const auto dir = temp_dir("svm_agree");
  write_split(dir, s, C);
  EXPECT_EQ(run_reference("svm", dir, py_args), 0);
  const auto theirs = read_raw<int32_t>(dir / "svm_pred.i32");
  EXPECT_EQ(theirs.size(), s.test_y.size());
  const ModelSpec spec = ModelSpec::parse("svm" + spec_params);
  auto p = fit_classical(spec, s.train_x.data(), s.train_y.data(), s.train_y.size(), C, K, 0, 2);
  std::size_t same = 0;
  for (std::size_t i = 0; i < theirs.size(); ++i) same += p->predict(s.test_x.data() + i * C) == theirs[i];
  const double agree = double(same) / double(theirs.size());
  std::printf("[ svm parity ] %s: %zu train, %zu test readings, %zu identical (%.4f%%)\n", name.c_str(),
              s.train_y.size(), theirs.size(), same, 100.0 * agree);
  std::filesystem::remove_all(dir);
  return agree;
}

}  // namespace

TEST(SvmParity, PredictionsMatchSklearnOnBlobs) {
  if (!have_sklearn()) GTEST_SKIP() << "no python3-sklearn";
  const Split s = blob_split(6000, 15, 4, 3);
  EXPECT_GE(sklearn_agreement(s, 15, 4, "", "C=1", "blobs 4 classes, C=1, gamma=scale"), 0.999);
  EXPECT_GE(sklearn_agreement(s, 15, 4, ":C=10,gamma=auto", "C=10 gamma=auto", "blobs 4 classes, C=10, gamma=auto"), 0.999);
}

TEST(SvmParity, PredictionsMatchSklearnOnSlipRecordings) {
  if (!have_sklearn()) GTEST_SKIP() << "no python3-sklearn";
  ASSERT_TRUE(have_slip()) << no_slip();
  EXPECT_GE(sklearn_agreement(slip_split(), 30, 2, "", "C=1", "slip recordings, C=1"), 0.999);
}

TEST(SvmParity, ProbabilitiesCloseToSklearn) {
  if (!have_sklearn()) GTEST_SKIP() << "no python3-sklearn";
  const std::size_t C = 15, K = 4;
  const Split s = blob_split(3000, C, K, 8);
  const auto dir = temp_dir("svm_proba");
  write_split(dir, s, C);
  ASSERT_EQ(run_reference("svm", dir, "C=1 probability=1"), 0);
  const auto theirs = read_raw<double>(dir / "svm_proba.f64");
  ASSERT_EQ(theirs.size(), s.test_y.size() * K);
  auto p = fit_classical(ModelSpec::parse("svm:probability=1"), s.train_x.data(), s.train_y.data(), s.train_y.size(), C,
                         K, 0, 2);
  auto v = fit_classical(ModelSpec::parse("svm"), s.train_x.data(), s.train_y.data(), s.train_y.size(), C, K, 0, 2);
  std::vector<float> proba(K);
  double sum_diff = 0, max_diff = 0;
  for (std::size_t i = 0; i < s.test_y.size(); ++i) {
    const float* z = s.test_x.data() + i * C;
    p->predict_proba(z, proba.data());
    double total = 0;
    for (std::size_t k = 0; k < K; ++k) {
      total += proba[k];
      const double d = std::fabs(proba[k] - theirs[i * K + k]);
      sum_diff += d;
      max_diff = std::max(max_diff, d);
    }
    ASSERT_NEAR(total, 1.0, 1e-5);
    ASSERT_EQ(p->predict(z), v->predict(z)) << "predict is the vote, with or without probabilities";
  }
  const double mean_diff = sum_diff / double(theirs.size());
  std::printf("[ svm parity ] Platt probabilities vs SVC(probability=True): mean |diff| %.4f, max %.4f\n", mean_diff,
              max_diff);
  // The Platt folds are random in both (different shuffles): close, not equal.
  EXPECT_LT(mean_diff, 0.02);
  std::filesystem::remove_all(dir);
}

TEST(SvmModel, SaveLoadRoundTrip) {
  const std::size_t C = 7, K = 3;
  const Split s = blob_split(600, C, K, 21);
  for (const char* text : {"svm", "svm:C=3,gamma=0.2,probability=1"}) {
    ClassicalModel m;
    m.spec = text;
    for (std::size_t k = 0; k < K; ++k) m.classes.push_back("c" + std::to_string(k));
    for (std::size_t c = 0; c < C; ++c) m.channels.push_back("ch" + std::to_string(c));
    m.scaler.mean.assign(C, 0.0f);
    m.scaler.scale.assign(C, 1.0f);
    m.predictor = fit_classical(ModelSpec::parse(text), s.train_x.data(), s.train_y.data(), s.train_y.size(), C, K, 4, 2);
    const auto path = (temp_dir("svm_rt") / "m.plies").string();
    save_classical_model(m, path);
    const ClassicalModel back = load_classical_model(path);
    ASSERT_EQ(back.predictor->kind(), "svm");
    std::vector<float> a(K), b(K), batch(s.test_y.size() * K);
    back.predictor->predict_proba_batch(s.test_x.data(), s.test_y.size(), batch.data());
    for (std::size_t i = 0; i < s.test_y.size(); ++i) {
      const float* z = s.test_x.data() + i * C;
      m.predictor->predict_proba(z, a.data());
      back.predictor->predict_proba(z, b.data());
      ASSERT_EQ(a, b);
      ASSERT_TRUE(std::equal(a.begin(), a.end(), batch.begin() + long(i * K)));
      ASSERT_EQ(m.predictor->predict(z), back.predictor->predict(z));
    }
    std::filesystem::remove_all(std::filesystem::path(path).parent_path());
  }
}

TEST(SvmModel, AnyChannelAndClassCountAndMissingClasses) {
  for (auto [C, K] : {std::pair<std::size_t, std::size_t>{3, 2}, {30, 5}, {1, 3}}) {
    Split s = blob_split(400, C, K, 2 + C);
    // Drop class 0 from training: the model still answers K classes, never 0.
    Split t;
    for (std::size_t i = 0; i < s.train_y.size(); ++i)
      if (s.train_y[i] != 0) {
        t.train_x.insert(t.train_x.end(), s.train_x.begin() + long(i * C), s.train_x.begin() + long((i + 1) * C));
        t.train_y.push_back(s.train_y[i]);
      }
    auto p = fit_classical(ModelSpec::parse("svm:probability=1"), t.train_x.data(), t.train_y.data(), t.train_y.size(),
                           C, K, 0, 2);
    ASSERT_EQ(p->num_classes(), K);
    ASSERT_EQ(p->num_features(), C);
    std::vector<float> proba(K);
    for (std::size_t i = 0; i < 50; ++i) {
      p->predict_proba(s.test_x.data() + i * C, proba.data());
      EXPECT_EQ(proba[0], 0.0f);
      EXPECT_NE(p->predict(s.test_x.data() + i * C), 0);
    }
  }
}

TEST(SvmPredict, PredictProbaMakesNoAllocation) {
  const std::size_t C = 15, K = 4;
  const Split s = blob_split(800, C, K, 9);
  for (const char* text : {"svm", "svm:probability=1"}) {
    auto p = fit_classical(ModelSpec::parse(text), s.train_x.data(), s.train_y.data(), s.train_y.size(), C, K, 0, 2);
    EXPECT_EQ(allocations_while_predicting(*p, s.test_x.data(), 200, C, K), 0) << text;
  }
}

TEST(SvmSpec, BadParametersAreUsageErrors) {
  for (const char* text : {"svm:q=1", "svm:C=-1", "svm:C=abc", "svm:gamma=fast", "svm:gamma=0", "svm:probability=2"}) {
    try {
      check_classical_spec(ModelSpec::parse(text));
      ADD_FAILURE() << text << " was accepted";
    } catch (const UsageError& e) {
      const std::string msg = e.what();
      EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
      EXPECT_NE(msg.find("svm"), std::string::npos) << msg;
    }
  }
  try {
    check_classical_spec(ModelSpec::parse("svm:q=1"));
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("'q'"), std::string::npos) << e.what();
  }
}

TEST(SvmModel, ModelFileOfAnotherKindIsRejected) {
  const std::size_t C = 4, K = 2;
  const Split s = blob_split(200, C, K, 1);
  ClassicalModel m;
  m.spec = "logreg";
  m.classes = {"a", "b"};
  m.channels = {"w", "x", "y", "z"};
  m.scaler.mean.assign(C, 0.0f);
  m.scaler.scale.assign(C, 1.0f);
  m.predictor = fit_classical(ModelSpec::parse("logreg"), s.train_x.data(), s.train_y.data(), s.train_y.size(), C, K, 0, 1);
  const auto path = (temp_dir("svm_kind") / "logreg.plies").string();
  save_classical_model(m, path);
  const ModelFile f = read_model_file(path);
  try {
    load_svm_predictor(f);
    ADD_FAILURE() << "a logreg file loaded as svm";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_NE(msg.find(path), std::string::npos) << msg;
    EXPECT_NE(msg.find("a logreg model, expected svm"), std::string::npos) << msg;
    EXPECT_EQ(msg.find('\n'), std::string::npos) << msg;
  }
  EXPECT_THROW(read_model_file(path, "svm"), Error);
  // A damaged svm file: support vectors removed.
  ModelFile g = f;
  g.kind = "svm";
  g.config["svm"] = {{"num_features", C}, {"num_classes", K}, {"gamma", 0.5}, {"probability", false}};
  EXPECT_THROW(load_svm_predictor(g), Error);
  std::filesystem::remove_all(std::filesystem::path(path).parent_path());
}
