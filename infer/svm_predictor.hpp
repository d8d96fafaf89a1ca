// Predict side of the RBF support-vector machine: libsvm's one-vs-one
// decision function and vote, and (optionally) its pairwise-coupled
// probabilities, reproduced from the support vectors so the engine needs no
// libsvm. Trained by models/svm.hpp.
//
// Letters: C features, K classes (as the dataset declares them), Kp classes
// present in training (libsvm's nr_class), L support vectors, P = Kp(Kp-1)/2
// pairs, in libsvm's order (0,1), (0,2), .., (1,2), ...
//
//   decision(i,j) = sum_{s in SV(i) u SV(j)} coef[.][s] * exp(-gamma |z - sv_s|^2) - rho[p]
//   vote: decision > 0 -> class i, else class j; the winner is the first class
//   (in index order) with the most votes (libsvm's rule, scikit-learn's
//   SVC.predict).
//
// predict_proba: with Platt parameters (spec probability=1) libsvm's
// sigmoid per pair + Wu-Lin-Weng pairwise coupling; without them the vote
// share (votes / P), so its argmax with ties to the smallest index is the vote.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "infer/classical.hpp"

namespace plies {

// Everything that defines a fitted SVM, in libsvm's layout.
struct SvmWeights {
  std::size_t num_features = 0;        // C
  std::size_t num_classes = 0;         // K
  std::vector<int32_t> classes;        // [Kp] class id of libsvm class index, ascending
  std::vector<int32_t> nsv;            // [Kp] support vectors per class
  std::vector<float> sv;               // [L, C] support vectors, grouped by class
  std::vector<double> coef;            // [Kp-1, L] libsvm's sv_coef
  std::vector<double> rho;             // [P]
  std::vector<double> prob_a, prob_b;  // [P] Platt parameters, or empty
  double gamma = 0.0;
};

class SvmPredictor final : public ClassicalPredictor {
 public:
  // Checks the shapes (throws plies::Error) and sizes the scratch.
  explicit SvmPredictor(SvmWeights w);

  std::string kind() const override { return "svm"; }
  std::size_t num_features() const override { return w_.num_features; }
  std::size_t num_classes() const override { return w_.num_classes; }
  void predict_proba(const float* z, float* proba) const noexcept override;
  void predict_proba_batch(const float* Z, std::size_t n, float* P) const override;
  int predict(const float* z) const noexcept override;  // the one-vs-one vote
  int predict_with_proba(const float* z, float* proba) const noexcept override;  // proba + the vote
  void save(ModelFile& m) const override;

  // The P decision values libsvm's svm_predict_values gives (tests, tools).
  void decision_values(const float* z, double* dec) const noexcept;
  bool has_probability() const { return !w_.prob_a.empty(); }
  const SvmWeights& weights() const { return w_; }

 private:
  struct Scratch {
    std::vector<double> kvalue, dec, pairwise, q, qp, p;
    std::vector<int> vote;
  };
  Scratch make_scratch() const;
  void decide(const float* z, Scratch& s) const noexcept;  // kernel values, then s.dec
  int vote(const float* z, Scratch& s) const noexcept;    // libsvm class index
  void proba(const float* z, Scratch& s, float* out) const noexcept;

  SvmWeights w_;
  std::vector<std::size_t> start_;  // [Kp] first SV of each class
  mutable Scratch scratch_;
};

// Rebuilds an SvmPredictor from a model file written by SvmPredictor::save.
// Throws plies::Error naming the file and what was expected.
std::unique_ptr<SvmPredictor> load_svm_predictor(const ModelFile& m);

}  // namespace plies
