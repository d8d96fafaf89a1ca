#include "policy/policies.hpp"

#include <algorithm>
#include <cmath>

#include "policy/overrides.hpp"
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
  Sense sense() const override { return Sense::None; }
  void begin(int target, Rng&) override { h_ = tuned(p_, target); }
  double next_height_mm() override { return h_; }
  Decision observe(double, const Evidence&, int, int) override { return Decision::Accept; }

 private:
  PolicyParams p_;
  double h_ = 0;
};

// random-tactile and random-image: random heights until the classifier says the target.
class RandomUntilAgreed final : public Policy {
 public:
  RandomUntilAgreed(const PolicyParams& p, Sense sense) : p_(p), sense_(sense) {}
  std::string name() const override { return sense_ == Sense::Image ? "random-image" : "random-tactile"; }
  Sense sense() const override { return sense_; }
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
  Sense sense_;
  int target_ = 1;
  Rng* rng_ = nullptr;
};

// feedback-tactile and feedback-image: step up or down by what the classifier says.
class Feedback final : public Policy {
 public:
  Feedback(const PolicyParams& p, Sense sense) : p_(p), sense_(sense) {}
  std::string name() const override { return sense_ == Sense::Image ? "feedback-image" : "feedback-tactile"; }
  Sense sense() const override { return sense_; }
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
  Sense sense_;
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
  Sense sense() const override { return Sense::Tactile; }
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

const char* sense_name(Sense s) {
  switch (s) {
    case Sense::None: return "none";
    case Sense::Tactile: return "tactile";
    case Sense::Image: return "image";
  }
  return "?";
}

const std::vector<std::string>& policy_names() {
  static const std::vector<std::string> names = {"fixed-open-loop", "random-image",     "random-tactile",
                                                 "feedback-image",  "feedback-tactile", "belief-tactile"};
  return names;
}

Sense policy_sense(const std::string& name) { return make_policy(name, PolicyParams{})->sense(); }

void check_policy_params(const PolicyParams& p) {
  auto bad = [](const std::string& what) { throw UsageError("policy: " + what); };
  auto in = [](double v, double lo, double hi) { return v >= lo && v <= hi; };
  if (!in(p.d1_mm, 0, 60) || !in(p.d2_mm, 0, 60)) bad("d1_mm and d2_mm must be in [0, 60] mm");
  if (!(p.step_mm > 0 && p.step_mm <= 20)) bad("step_mm must be in (0, 20] mm");
  if (!in(p.start_above_mm, -20, 20)) bad("start_above_mm must be in [-20, 20] mm");
  if (!in(p.random_margin_mm, 0, 20)) bad("random_margin_mm must be in [0, 20] mm");
  if (p.stack_layers < 3 || p.stack_layers > 8) bad("stack_layers must be 3..8");
  if (!(p.thickness_lo_mm > 0 && p.thickness_lo_mm <= p.thickness_hi_mm && p.thickness_hi_mm <= 30))
    bad("thickness_lo_mm and thickness_hi_mm must satisfy 0 < lo <= hi <= 30 mm");
  if (!(p.thickness_step_mm > 0) || !(p.offset_step_mm > 0) || !(p.height_step_mm > 0) || !(p.reading_scale_step > 0))
    bad("the grid steps (thickness_step_mm, offset_step_mm, height_step_mm, reading_scale_step) must be positive");
  if ((p.thickness_hi_mm - p.thickness_lo_mm) / p.thickness_step_mm > 2000 ||
      2 * p.offset_range_mm / p.offset_step_mm > 2000 || (p.height_hi_mm - p.height_lo_mm) / p.height_step_mm > 2000 ||
      (p.reading_scale_hi - p.reading_scale_lo) / p.reading_scale_step > 2000)
    bad("a belief grid would have more than 2000 points: use a coarser step");
  if (!in(p.thickness_prior_sd_mm, 0, 30)) bad("thickness_prior_sd_mm must be in [0, 30] mm (0 = uniform)");
  if (!in(p.training_thickness_mm, 0, 30)) bad("training_thickness_mm must be in [0, 30] mm");
  if (!in(p.offset_range_mm, 0, 20)) bad("offset_range_mm must be in [0, 20] mm");
  if (!(p.belief_sd_mm > 0 && p.belief_sd_mm <= 10)) bad("belief_sd_mm must be in (0, 10] mm");
  if (!(p.belief_fold_capture > 0 && p.belief_fold_capture < 1)) bad("belief_fold_capture must be in (0, 1)");
  if (!in(p.belief_surprise, 0, 0.5)) bad("belief_surprise must be in [0, 0.5]");
  if (!in(p.evidence_floor, 0, 1)) bad("evidence_floor must be in [0, 1]");
  if (!(p.reading_scale_lo > 0 && p.reading_scale_lo <= p.reading_scale_hi && p.reading_scale_hi <= 10))
    bad("reading_scale_lo and reading_scale_hi must satisfy 0 < lo <= hi <= 10");
  if (!in(p.reading_scale_prior_sd, 0, 10)) bad("reading_scale_prior_sd must be in [0, 10]");
  if (!(p.accept_posterior > 0 && p.accept_posterior <= 1) || !(p.accept_posterior_last > 0 && p.accept_posterior_last <= 1))
    bad("accept_posterior and accept_posterior_last must be in (0, 1]");
  if (!(p.height_lo_mm >= 0 && p.height_lo_mm < p.height_hi_mm && p.height_hi_mm <= 100))
    bad("height_lo_mm and height_hi_mm must satisfy 0 <= lo < hi <= 100 mm");
}

void apply_policy_overrides(PolicyParams& out, const std::string& overrides) {
  PolicyParams p = out;
  const std::vector<OverrideField> fields = {
      {"d1_mm", &p.d1_mm, nullptr},
      {"d2_mm", &p.d2_mm, nullptr},
      {"step_mm", &p.step_mm, nullptr},
      {"start_above_mm", &p.start_above_mm, nullptr},
      {"random_margin_mm", &p.random_margin_mm, nullptr},
      {"stack_layers", nullptr, &p.stack_layers},
      {"thickness_lo_mm", &p.thickness_lo_mm, nullptr},
      {"thickness_hi_mm", &p.thickness_hi_mm, nullptr},
      {"thickness_step_mm", &p.thickness_step_mm, nullptr},
      {"thickness_prior_sd_mm", &p.thickness_prior_sd_mm, nullptr},
      {"training_thickness_mm", &p.training_thickness_mm, nullptr},
      {"offset_range_mm", &p.offset_range_mm, nullptr},
      {"offset_step_mm", &p.offset_step_mm, nullptr},
      {"belief_sd_mm", &p.belief_sd_mm, nullptr},
      {"belief_fold_capture", &p.belief_fold_capture, nullptr},
      {"belief_surprise", &p.belief_surprise, nullptr},
      {"evidence_floor", &p.evidence_floor, nullptr},
      {"reading_scale_lo", &p.reading_scale_lo, nullptr},
      {"reading_scale_hi", &p.reading_scale_hi, nullptr},
      {"reading_scale_step", &p.reading_scale_step, nullptr},
      {"reading_scale_prior_sd", &p.reading_scale_prior_sd, nullptr},
      {"accept_posterior", &p.accept_posterior, nullptr},
      {"accept_posterior_last", &p.accept_posterior_last, nullptr},
      {"height_lo_mm", &p.height_lo_mm, nullptr},
      {"height_hi_mm", &p.height_hi_mm, nullptr},
      {"height_step_mm", &p.height_step_mm, nullptr}};
  apply_overrides("--policy", fields, overrides);
  check_policy_params(p);
  out = p;
}

std::unique_ptr<Policy> make_policy(const std::string& name, const PolicyParams& p) {
  if (!(p.step_mm > 0) || !(p.belief_sd_mm > 0) || !(p.thickness_step_mm > 0) || !(p.offset_step_mm > 0) ||
      !(p.height_step_mm > 0) || !(p.reading_scale_step > 0) || !(p.reading_scale_prior_sd > 0) || !(p.reading_scale_lo > 0) ||
      p.reading_scale_hi < p.reading_scale_lo || p.thickness_lo_mm <= 0 || p.thickness_hi_mm < p.thickness_lo_mm ||
      p.stack_layers < 1 || p.stack_layers > 8)
    throw UsageError("policy parameters out of range (steps and sd must be > 0, 1..8 stack layers)");
  if (name == "fixed-open-loop") return std::make_unique<FixedOpenLoop>(p);
  if (name == "random-tactile") return std::make_unique<RandomUntilAgreed>(p, Sense::Tactile);
  if (name == "random-image") return std::make_unique<RandomUntilAgreed>(p, Sense::Image);
  if (name == "feedback-tactile") return std::make_unique<Feedback>(p, Sense::Tactile);
  if (name == "feedback-image") return std::make_unique<Feedback>(p, Sense::Image);
  if (name == "belief-tactile") return std::make_unique<BeliefTactile>(p);
  std::string known;
  for (const auto& n : policy_names()) known += (known.empty() ? "" : ", ") + n;
  throw UsageError("--method: unknown method '" + name + "' (known: " + known + ")");
}

}  // namespace plies::policy
