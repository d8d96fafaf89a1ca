// Predict side of multinomial logistic regression (trained by
// models/logreg.hpp): proba = softmax(W z + b), W [K, C], b [K], in double.
#pragma once

#include <memory>
#include <vector>

#include "infer/classical.hpp"

namespace plies {

class LogregPredictor final : public ClassicalPredictor {
 public:
  // W [K, C] row-major, b [K]. Throws plies::Error on a shape mismatch.
  LogregPredictor(std::size_t C, std::size_t K, std::vector<double> W, std::vector<double> b);

  std::string kind() const override { return "logreg"; }
  std::size_t num_features() const override { return C_; }
  std::size_t num_classes() const override { return K_; }
  void predict_proba(const float* z, float* proba) const noexcept override;
  void predict_proba_batch(const float* Z, std::size_t n, float* P) const override;
  void save(ModelFile& m) const override;

  const std::vector<double>& coef() const { return W_; }
  const std::vector<double>& intercept() const { return b_; }

 private:
  void proba(const float* z, double* logits, float* out) const noexcept;
  std::size_t C_, K_;
  std::vector<double> W_, b_;
  mutable std::vector<double> logits_;  // [K] scratch
};

std::unique_ptr<LogregPredictor> load_logreg_predictor(const ModelFile& m);

}  // namespace plies
