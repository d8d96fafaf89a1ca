// RBF SVM prediction, libsvm's arithmetic step for step (svm.cpp of libsvm
// 3.24: k_function, svm_predict_values, sigmoid_predict,
// multiclass_probability), so decisions and votes are bit-identical to
// libsvm's on the same support vectors.
#include "infer/svm_predictor.hpp"

#include <algorithm>
#include <cmath>

#include "src/error.hpp"

namespace plies {

namespace {

std::string where(const ModelFile& m) { return m.path.empty() ? std::string("model") : m.path; }

double sigmoid_predict(double dec, double a, double b) {
  const double f = dec * a + b;
  // 1-p is used later; avoid catastrophic cancellation (libsvm).
  if (f >= 0) return std::exp(-f) / (1.0 + std::exp(-f));
  return 1.0 / (1 + std::exp(f));
}

// Wu, Lin and Weng (2004), method 2, as libsvm: r [k, k] pairwise
// probabilities, q [k, k] and qp [k] scratch, p [k] out.
void multiclass_probability(int k, const double* r, double* q, double* qp, double* p) {
  const int max_iter = std::max(100, k);
  const double eps = 0.005 / k;
  for (int t = 0; t < k; ++t) {
    p[t] = 1.0 / k;
    q[t * k + t] = 0;
    for (int j = 0; j < t; ++j) {
      q[t * k + t] += r[j * k + t] * r[j * k + t];
      q[t * k + j] = q[j * k + t];
    }
    for (int j = t + 1; j < k; ++j) {
      q[t * k + t] += r[j * k + t] * r[j * k + t];
      q[t * k + j] = -r[j * k + t] * r[t * k + j];
    }
  }
  for (int iter = 0; iter < max_iter; ++iter) {
    // Stopping condition; recompute Qp, pQp for numerical accuracy.
    double pqp = 0;
    for (int t = 0; t < k; ++t) {
      qp[t] = 0;
      for (int j = 0; j < k; ++j) qp[t] += q[t * k + j] * p[j];
      pqp += p[t] * qp[t];
    }
    double max_error = 0;
    for (int t = 0; t < k; ++t) max_error = std::max(max_error, std::fabs(qp[t] - pqp));
    if (max_error < eps) break;
    for (int t = 0; t < k; ++t) {
      const double diff = (-qp[t] + pqp) / q[t * k + t];
      p[t] += diff;
      pqp = (pqp + diff * (diff * q[t * k + t] + 2 * qp[t])) / (1 + diff) / (1 + diff);
      for (int j = 0; j < k; ++j) {
        qp[j] = (qp[j] + diff * q[t * k + j]) / (1 + diff);
        p[j] /= (1 + diff);
      }
    }
  }
}

}  // namespace

SvmPredictor::SvmPredictor(SvmWeights w) : w_(std::move(w)) {
  const std::size_t C = w_.num_features, K = w_.num_classes, Kp = w_.classes.size();
  if (C == 0 || K == 0) throw Error("svm: no features or no classes");
  if (Kp == 0 || Kp > K) throw Error("svm: " + std::to_string(Kp) + " trained classes for " + std::to_string(K) + " classes");
  for (std::size_t i = 0; i < Kp; ++i)
    if (w_.classes[i] < 0 || std::size_t(w_.classes[i]) >= K || (i && w_.classes[i] <= w_.classes[i - 1]))
      throw Error("svm: trained class ids must be ascending ids in [0, " + std::to_string(K) + ")");
  if (w_.nsv.size() != Kp) throw Error("svm: nsv has " + std::to_string(w_.nsv.size()) + " entries, expected " + std::to_string(Kp));
  std::size_t L = 0;
  start_.resize(Kp);
  for (std::size_t i = 0; i < Kp; ++i) {
    if (w_.nsv[i] < 0) throw Error("svm: negative support-vector count");
    start_[i] = L;
    L += std::size_t(w_.nsv[i]);
  }
  const std::size_t P = Kp * (Kp - 1) / 2;
  if (w_.sv.size() != L * C) throw Error("svm: support vectors do not match nsv and C");
  if (w_.coef.size() != (Kp - 1) * L) throw Error("svm: coefficients do not match [Kp-1, L]");
  if (w_.rho.size() != P) throw Error("svm: rho does not have one entry per class pair");
  if (!w_.prob_a.empty() || !w_.prob_b.empty())
    if (w_.prob_a.size() != P || w_.prob_b.size() != P) throw Error("svm: Platt parameters do not have one entry per pair");
  if (!(w_.gamma > 0) || !std::isfinite(w_.gamma)) throw Error("svm: gamma must be a positive number");
  scratch_ = make_scratch();
}

SvmPredictor::Scratch SvmPredictor::make_scratch() const {
  const std::size_t Kp = w_.classes.size(), P = Kp * (Kp - 1) / 2;
  Scratch s;
  s.kvalue.resize(w_.sv.size() / w_.num_features);
  s.dec.resize(P);
  s.vote.resize(Kp);
  s.pairwise.resize(Kp * Kp);
  s.q.resize(Kp * Kp);
  s.qp.resize(Kp);
  s.p.resize(Kp);
  return s;
}

void SvmPredictor::decide(const float* z, Scratch& s) const noexcept {
  const std::size_t C = w_.num_features, L = s.kvalue.size(), Kp = w_.classes.size();
  for (std::size_t l = 0; l < L; ++l) {
    const float* v = w_.sv.data() + l * C;
    double sum = 0;
    for (std::size_t c = 0; c < C; ++c) {
      const double d = double(z[c]) - double(v[c]);
      sum += d * d;
    }
    s.kvalue[l] = std::exp(-w_.gamma * sum);
  }
  std::size_t p = 0;
  for (std::size_t i = 0; i < Kp; ++i)
    for (std::size_t j = i + 1; j < Kp; ++j, ++p) {
      double sum = 0;
      const std::size_t si = start_[i], sj = start_[j];
      const std::size_t ci = std::size_t(w_.nsv[i]), cj = std::size_t(w_.nsv[j]);
      const double* coef1 = w_.coef.data() + (j - 1) * L;
      const double* coef2 = w_.coef.data() + i * L;
      for (std::size_t k = 0; k < ci; ++k) sum += coef1[si + k] * s.kvalue[si + k];
      for (std::size_t k = 0; k < cj; ++k) sum += coef2[sj + k] * s.kvalue[sj + k];
      s.dec[p] = sum - w_.rho[p];
    }
}

void SvmPredictor::decision_values(const float* z, double* dec) const noexcept {
  decide(z, scratch_);
  std::copy(scratch_.dec.begin(), scratch_.dec.end(), dec);
}

int SvmPredictor::vote(const float* z, Scratch& s) const noexcept {
  const std::size_t Kp = w_.classes.size();
  decide(z, s);
  std::fill(s.vote.begin(), s.vote.end(), 0);
  std::size_t p = 0;
  for (std::size_t i = 0; i < Kp; ++i)
    for (std::size_t j = i + 1; j < Kp; ++j, ++p) {
      if (s.dec[p] > 0) ++s.vote[i];
      else ++s.vote[j];
    }
  std::size_t best = 0;
  for (std::size_t i = 1; i < Kp; ++i)
    if (s.vote[i] > s.vote[best]) best = i;
  return int(best);
}

void SvmPredictor::proba(const float* z, Scratch& s, float* out) const noexcept {
  const std::size_t K = w_.num_classes, Kp = w_.classes.size(), P = Kp * (Kp - 1) / 2;
  vote(z, s);  // fills s.dec and s.vote
  for (std::size_t k = 0; k < K; ++k) out[k] = 0.0f;
  if (Kp == 1) {
    out[w_.classes[0]] = 1.0f;
    return;
  }
  if (!has_probability()) {
    for (std::size_t i = 0; i < Kp; ++i) out[w_.classes[i]] = float(double(s.vote[i]) / double(P));
    return;
  }
  const double min_prob = 1e-7;
  std::size_t p = 0;
  for (std::size_t i = 0; i < Kp; ++i)
    for (std::size_t j = i + 1; j < Kp; ++j, ++p) {
      const double r = std::min(std::max(sigmoid_predict(s.dec[p], w_.prob_a[p], w_.prob_b[p]), min_prob), 1 - min_prob);
      s.pairwise[i * Kp + j] = r;
      s.pairwise[j * Kp + i] = 1 - r;
    }
  if (Kp == 2) {
    s.p[0] = s.pairwise[0 * Kp + 1];
    s.p[1] = s.pairwise[1 * Kp + 0];
  } else {
    multiclass_probability(int(Kp), s.pairwise.data(), s.q.data(), s.qp.data(), s.p.data());
  }
  for (std::size_t i = 0; i < Kp; ++i) out[w_.classes[i]] = float(s.p[i]);
}

void SvmPredictor::predict_proba(const float* z, float* proba) const noexcept { this->proba(z, scratch_, proba); }

void SvmPredictor::predict_proba_batch(const float* Z, std::size_t n, float* P) const {
  Scratch s = make_scratch();
  for (std::size_t i = 0; i < n; ++i) proba(Z + i * w_.num_features, s, P + i * w_.num_classes);
}

int SvmPredictor::predict(const float* z) const noexcept { return w_.classes[std::size_t(vote(z, scratch_))]; }

int SvmPredictor::predict_with_proba(const float* z, float* proba) const noexcept {
  predict_proba(z, proba);
  return predict(z);  // the vote, not the probabilities' argmax (scikit-learn's SVC.predict)
}

void SvmPredictor::save(ModelFile& m) const {
  const int64_t C = int64_t(w_.num_features), Kp = int64_t(w_.classes.size());
  const int64_t L = int64_t(w_.sv.size()) / C, P = Kp * (Kp - 1) / 2;
  m.config["svm"] = {{"num_features", w_.num_features},
                     {"num_classes", w_.num_classes},
                     {"gamma", w_.gamma},
                     {"probability", has_probability()}};
  m.put_i32("svm.classes", w_.classes.data(), {Kp});
  m.put_i32("svm.nsv", w_.nsv.data(), {Kp});
  m.put_f32("svm.sv", w_.sv.data(), {L, C});
  m.put_f64("svm.coef", w_.coef.data(), {Kp - 1, L});
  m.put_f64("svm.rho", w_.rho.data(), {P});
  if (has_probability()) {
    m.put_f64("svm.prob_a", w_.prob_a.data(), {P});
    m.put_f64("svm.prob_b", w_.prob_b.data(), {P});
  }
}

std::unique_ptr<SvmPredictor> load_svm_predictor(const ModelFile& m) {
  if (m.kind != "svm") throw Error(where(m) + ": a " + (m.kind.empty() ? std::string("untyped") : m.kind) + " model, expected svm");
  const auto it = m.config.find("svm");
  if (it == m.config.end() || !it->is_object()) throw Error(where(m) + ": no 'svm' entry in the model config");
  SvmWeights w;
  try {
    w.num_features = it->at("num_features").get<std::size_t>();
    w.num_classes = it->at("num_classes").get<std::size_t>();
    w.gamma = it->at("gamma").get<double>();
    const bool probability = it->at("probability").get<bool>();
    w.classes = m.get_i32("svm.classes");
    const int64_t Kp = int64_t(w.classes.size());
    w.nsv = m.get_i32("svm.nsv", {Kp});
    int64_t L = 0;
    for (auto c : w.nsv) L += c;
    const int64_t C = int64_t(w.num_features), P = Kp * (Kp - 1) / 2;
    w.sv = m.get_f32("svm.sv", {L, C});
    w.coef = m.get_f64("svm.coef", {Kp - 1, L});
    w.rho = m.get_f64("svm.rho", {P});
    if (probability) {
      w.prob_a = m.get_f64("svm.prob_a", {P});
      w.prob_b = m.get_f64("svm.prob_b", {P});
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(where(m) + ": bad 'svm' config (" + e.what() + ")");
  }
  try {
    return std::make_unique<SvmPredictor>(std::move(w));
  } catch (const Error& e) {
    throw Error(where(m) + ": " + e.what());
  }
}

}  // namespace plies
