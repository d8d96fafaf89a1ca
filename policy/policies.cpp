#include "policy/policies.hpp"

#include <algorithm>
#include <cmath>

#include "policy/stack_model.hpp"
#include "src/error.hpp"

namespace plies::policy {

namespace {

// The hand-tuned height for k layers: d1, d2, and beyond d2 one (d1 - d2) per layer.
double tuned(const PolicyParams& p, int k) { return k <= 1 ? p.d1_mm : p.d2_mm - (k - 2) * (p.d1_mm - p.d2_mm); }

class FixedOpenLoop final : public Policy {
 public:
  explicit FixedOpenLoop(const PolicyParams& p) : p_(p) {}
  std::string name() const override { return "fixed-open-loop"; }
  bool uses_tactile() const override { return false; }
  void begin(int target, Rng&) override { h_ = tuned(p_, target); }
  double next_height_mm() override { return h_; }
  Decision observe(double, const Evidence&, int, int) override { return Decision::Accept; }

 private:
  PolicyParams p_;
  double h_ = 0;
};

class RandomTactile final : public Policy {
 public:
  explicit RandomTactile(const PolicyParams& p) : p_(p) {}
  std::string name() const override { return "random-tactile"; }
  void begin(int target, Rng& rng) override {
    target_ = target;
    rng_ = &rng;
  }
  double next_height_mm() override {
    return rng_->uniform(p_.d2_mm - p_.random_margin_mm, p_.d1_mm + p_.random_margin_mm);
  }
  Decision observe(double, const Evidence& ev, int, int) override {
    return ev.mode == target_ ? Decision::Accept : Decision::Retry;
  }

 private:
  PolicyParams p_;
  int target_ = 1;
  Rng* rng_ = nullptr;
};

class FeedbackTactile final : public Policy {
 public:
  explicit FeedbackTactile(const PolicyParams& p) : p_(p) {}
  std::string name() const override { return "feedback-tactile"; }
  void begin(int target, Rng&) override {
    target_ = target;
    h_ = p_.d1_mm + p_.start_above_mm;
  }
  double next_height_mm() override { return h_; }
  Decision observe(double, const Evidence& ev, int, int) override {
    if (ev.mode == target_) return Decision::Accept;
    if (ev.mode > target_) h_ += p_.step_mm;              // too many layers: grasp higher
    else if (ev.mode >= 0) h_ -= p_.step_mm;              // too few: lower
    return Decision::Retry;                               // no valid prediction: the same height again
  }

 private:
  PolicyParams p_;
  int target_ = 1;
  double h_ = 0;
};

// A discrete belief over (layer thickness t, stack offset b, reading scale
// s). Its world model: the capture bands of stack_model.hpp for N equal
// layers of t on base b, the tip's position noise, and a small "surprise"
// mass spread over all outcomes (the slide squeezing or pushing the layers).
// Its sensor model: k layers read as a = k * s layers, and the classifier's
// mean probability over an attempt, interpolated at a, is the evidence:
// L(k) = (1 - f) p[floor a] + f p[floor a + 1] + floor, f = a - floor a.
class BeliefTactile final : public Policy {
 public:
  explicit BeliefTactile(const PolicyParams& p) : p_(p) {
    for (double t = p.thickness_lo_mm; t <= p.thickness_hi_mm + 1e-9; t += p.thickness_step_mm)
      for (double b = -p.offset_range_mm; b <= p.offset_range_mm + 1e-9; b += p.offset_step_mm)
        hyp_.push_back({t, b, capture_bands_uniform(p.stack_layers, t, b, p.belief_fold_capture)});
    for (double s = p.reading_scale_lo; s <= p.reading_scale_hi + 1e-9; s += p.reading_scale_step) scales_.push_back(s);
    S_ = scales_.size();
    w_.assign(hyp_.size() * S_, 1.0);
    marginal_.assign(hyp_.size(), 0.0);
    for (double h = p.height_lo_mm; h <= p.height_hi_mm + 1e-9; h += p.height_step_mm) heights_.push_back(h);
    q_.resize(std::size_t(p.stack_layers) + 1);
  }
  std::string name() const override { return "belief-tactile"; }
  void begin(int target, Rng&) override {
    target_ = std::min(target, p_.stack_layers);
    double total = 0;
    for (std::size_t i = 0; i < hyp_.size(); ++i)
      for (std::size_t s = 0; s < S_; ++s) {
        const double z = (scales_[s] - 1.0) / p_.reading_scale_prior_sd;
        const double u = p_.thickness_prior_sd_mm > 0
                             ? (hyp_[i].thickness_mm - p_.training_thickness_mm) / p_.thickness_prior_sd_mm
                             : 0.0;
        total += (w_[i * S_ + s] = std::exp(-0.5 * (z * z + u * u)));
      }
    for (auto& w : w_) w /= total;
  }
  // The height where the target pinch is most probable under the belief.
  double next_height_mm() override {
    for (std::size_t i = 0; i < hyp_.size(); ++i) {
      double m = 0;
      for (std::size_t s = 0; s < S_; ++s) m += w_[i * S_ + s];
      marginal_[i] = m;
    }
    double best_h = heights_.front(), best = -1;
    for (double h : heights_) {
      double sum = 0;
      for (std::size_t i = 0; i < hyp_.size(); ++i) {
        if (marginal_[i] < 1e-12) continue;
        const Band& b = hyp_[i].bands[std::size_t(target_)];
        const double hi = std::isinf(b.hi) ? 1.0 : normal_cdf((b.hi - h) / p_.belief_sd_mm);
        const double lo = std::isinf(b.lo) ? 0.0 : normal_cdf((b.lo - h) / p_.belief_sd_mm);
        sum += marginal_[i] * (hi - lo);
      }
      if (sum > best + 1e-12) best = sum, best_h = h;
    }
    return best_h;
  }
  Decision observe(double h, const Evidence& ev, int attempt, int max_attempts) override {
    if (ev.predictions == 0 || ev.mean_proba.empty()) return Decision::Retry;
    const std::size_t N1 = q_.size(), K = ev.mean_proba.size();
    // L[s][k]: the evidence for k layers read at scale s.
    std::vector<double> L(S_ * N1);
    for (std::size_t s = 0; s < S_; ++s)
      for (std::size_t k = 0; k < N1; ++k) {
        const double a = double(k) * scales_[s];
        const auto c0 = std::size_t(a);
        const double f = a - double(c0);
        L[s * N1 + k] = (1.0 - f) * ev.mean_proba[std::min(c0, K - 1)] + f * ev.mean_proba[std::min(c0 + 1, K - 1)] +
                        p_.evidence_floor;
      }
    double joint_target = 0, joint_all = 0;
    for (std::size_t i = 0; i < hyp_.size(); ++i) {
      pinch_probabilities(hyp_[i].bands, h, p_.belief_sd_mm, q_.data());
      for (std::size_t k = 0; k < N1; ++k) q_[k] = (1.0 - p_.belief_surprise) * q_[k] + p_.belief_surprise / double(N1);
      for (std::size_t s = 0; s < S_; ++s) {
        double& w = w_[i * S_ + s];
        const double* Ls = &L[s * N1];
        double like = 0;
        for (std::size_t k = 0; k < N1; ++k) like += q_[k] * Ls[k];
        joint_target += w * q_[std::size_t(target_)] * Ls[std::size_t(target_)];
        w *= like;
        joint_all += w;
      }
    }
    if (joint_all > 0)
      for (auto& w : w_) w /= joint_all;
    else
      std::fill(w_.begin(), w_.end(), 1.0 / double(w_.size()));
    last_posterior_ = joint_all > 0 ? joint_target / joint_all : 0.0;
    const double need = attempt + 1 >= max_attempts ? p_.accept_posterior_last : p_.accept_posterior;
    return last_posterior_ >= need ? Decision::Accept : Decision::Retry;
  }
  double last_posterior() const { return last_posterior_; }

 private:
  struct Hypothesis {
    double thickness_mm, offset_mm;
    std::vector<Band> bands;
  };
  PolicyParams p_;
  std::vector<Hypothesis> hyp_;
  std::vector<double> scales_;
  std::size_t S_ = 1;
  std::vector<double> w_, marginal_, heights_, q_;  // w_: [hypothesis, scale]
  int target_ = 1;
  double last_posterior_ = 0;
};

}  // namespace

const std::vector<std::string>& policy_names() {
  static const std::vector<std::string> names = {"fixed-open-loop", "random-tactile", "feedback-tactile",
                                                 "belief-tactile"};
  return names;
}

std::unique_ptr<Policy> make_policy(const std::string& name, const PolicyParams& p) {
  if (!(p.step_mm > 0) || !(p.belief_sd_mm > 0) || !(p.thickness_step_mm > 0) || !(p.offset_step_mm > 0) ||
      !(p.height_step_mm > 0) || !(p.reading_scale_step > 0) || !(p.reading_scale_prior_sd > 0) || !(p.reading_scale_lo > 0) ||
      p.reading_scale_hi < p.reading_scale_lo || p.thickness_lo_mm <= 0 || p.thickness_hi_mm < p.thickness_lo_mm ||
      p.stack_layers < 1 || p.stack_layers > 8)
    throw UsageError("policy parameters out of range (steps and sd must be > 0, 1..8 stack layers)");
  if (name == "fixed-open-loop") return std::make_unique<FixedOpenLoop>(p);
  if (name == "random-tactile") return std::make_unique<RandomTactile>(p);
  if (name == "feedback-tactile") return std::make_unique<FeedbackTactile>(p);
  if (name == "belief-tactile") return std::make_unique<BeliefTactile>(p);
  std::string known;
  for (const auto& n : policy_names()) known += (known.empty() ? "" : ", ") + n;
  throw UsageError("--method: unknown method '" + name + "' (known: " + known + ")");
}

}  // namespace plies::policy
