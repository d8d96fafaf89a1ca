#include "infer/logreg_predictor.hpp"

#include <algorithm>
#include <cmath>

#include "src/error.hpp"

namespace plies {

namespace {
std::string where(const ModelFile& m) { return m.path.empty() ? std::string("model") : m.path; }
}  // namespace

LogregPredictor::LogregPredictor(std::size_t C, std::size_t K, std::vector<double> W, std::vector<double> b)
    : C_(C), K_(K), W_(std::move(W)), b_(std::move(b)), logits_(K) {
  if (C_ == 0 || K_ == 0) throw Error("logreg: no features or no classes");
  if (W_.size() != K_ * C_ || b_.size() != K_)
    throw Error("logreg: weights do not match [" + std::to_string(K_) + ", " + std::to_string(C_) + "]");
  for (double v : W_)
    if (!std::isfinite(v)) throw Error("logreg: non-finite weight");
  for (double v : b_)
    if (!std::isfinite(v)) throw Error("logreg: non-finite intercept");
}

void LogregPredictor::proba(const float* z, double* logits, float* out) const noexcept {
  double mx = -INFINITY;
  for (std::size_t k = 0; k < K_; ++k) {
    const double* w = W_.data() + k * C_;
    double s = b_[k];
    for (std::size_t c = 0; c < C_; ++c) s += w[c] * double(z[c]);
    logits[k] = s;
    mx = std::max(mx, s);
  }
  double sum = 0;
  for (std::size_t k = 0; k < K_; ++k) sum += (logits[k] = std::exp(logits[k] - mx));
  for (std::size_t k = 0; k < K_; ++k) out[k] = float(logits[k] / sum);
}

void LogregPredictor::predict_proba(const float* z, float* p) const noexcept { proba(z, logits_.data(), p); }

void LogregPredictor::predict_proba_batch(const float* Z, std::size_t n, float* P) const {
  std::vector<double> logits(K_);
  for (std::size_t i = 0; i < n; ++i) proba(Z + i * C_, logits.data(), P + i * K_);
}

void LogregPredictor::save(ModelFile& m) const {
  m.config["logreg"] = {{"num_features", C_}, {"num_classes", K_}};
  m.put_f64("logreg.coef", W_.data(), {int64_t(K_), int64_t(C_)});
  m.put_f64("logreg.intercept", b_.data(), {int64_t(K_)});
}

std::unique_ptr<LogregPredictor> load_logreg_predictor(const ModelFile& m) {
  if (m.kind != "logreg")
    throw Error(where(m) + ": a " + (m.kind.empty() ? std::string("untyped") : m.kind) + " model, expected logreg");
  const auto it = m.config.find("logreg");
  if (it == m.config.end() || !it->is_object()) throw Error(where(m) + ": no 'logreg' entry in the model config");
  std::size_t C = 0, K = 0;
  try {
    C = it->at("num_features").get<std::size_t>();
    K = it->at("num_classes").get<std::size_t>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(where(m) + ": bad 'logreg' config (" + e.what() + ")");
  }
  auto W = m.get_f64("logreg.coef", {int64_t(K), int64_t(C)});
  auto b = m.get_f64("logreg.intercept", {int64_t(K)});
  try {
    return std::make_unique<LogregPredictor>(C, K, std::move(W), std::move(b));
  } catch (const Error& e) {
    throw Error(where(m) + ": " + e.what());
  }
}

}  // namespace plies
