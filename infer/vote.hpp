// The episode decision over the last M predictions. Four rules:
//
//   mode        the most frequent label (ties to the smallest class): the
//               reference policy's rule, about 160 predictions per grasp;
//   log-proba   argmax of the mean log-probability, each probability floored
//               at kLogProbaFloor: the product rule of independent readings,
//               which lets a few confident readings outweigh many unsure ones;
//   mean-proba  argmax of the mean probability (soft voting);
//   last        the newest prediction: a recurrent model's summary of
//               everything since reset().
//
//   plies::Vote vote(/*M=*/160, eng.classes());   // allocates here only
//   vote.reset();                                 // at grasp onset, with eng.reset()
//   eng.push(r, p); vote.add(p);                  // invalid predictions are skipped
//   int k = vote.decide(plies::EpisodeRule::LogProba);   // -1 while empty
//
// Every method but the constructor is noexcept and allocation-free. The
// evaluation (train/cv.cpp, train/deep_eval.cpp) decides episodes with this
// same class and rule, over M = the whole labelled episode; `plies run` and
// the grasp policy vote over the last M = 160 predictions (the reference
// work's). The two decide alike when an episode's labelled span is at most
// M readings; over longer ones the deployed vote sees only the end
// (`plies evaluate --rule mode --vote 160` decides as the robot does).
// Letters: M window, K classes.
#pragma once

#include <array>
#include <cmath>
#include <cstddef>
#include <limits>
#include <stdexcept>
#include <string>
#include <string_view>
#include <vector>

#include "infer/engine.hpp"

namespace plies {

enum class EpisodeRule : int { Mode = 0, LogProba = 1, MeanProba = 2, Last = 3 };
inline constexpr std::size_t kEpisodeRules = 4;
inline constexpr std::array<EpisodeRule, kEpisodeRules> kAllEpisodeRules = {
    EpisodeRule::Mode, EpisodeRule::LogProba, EpisodeRule::MeanProba, EpisodeRule::Last};
// What `evaluate`, `cv`, `predict` and sweeps use unless told otherwise; chosen
// by measurement on the simulated, eFlesh and Japanese vowels data
// (docs/deep-models.md, "Episode decisions").
inline constexpr EpisodeRule kDefaultEpisodeRule = EpisodeRule::LogProba;
// A kNN's distance-weighted vote gives exact zeros; log(0) would let one
// reading veto a class. 1e-4 caps one reading's veto at log(1e-4) = -9.2.
inline constexpr float kLogProbaFloor = 1e-4f;

inline const char* episode_rule_name(EpisodeRule r) noexcept {
  switch (r) {
    case EpisodeRule::Mode: return "mode";
    case EpisodeRule::LogProba: return "log-proba";
    case EpisodeRule::MeanProba: return "mean-proba";
    case EpisodeRule::Last: return "last";
  }
  return "?";
}
inline bool parse_episode_rule(std::string_view s, EpisodeRule& out) noexcept {
  for (EpisodeRule r : kAllEpisodeRules)
    if (s == episode_rule_name(r)) {
      out = r;
      return true;
    }
  return false;
}
inline constexpr const char* kEpisodeRuleNames = "mode, log-proba, mean-proba, last";

// The longest vote window: 2^24 predictions, 11.6 hours at 400 Hz (2 GB of
// probabilities at 32 classes). A larger M is a mistake, not a need.
inline constexpr std::size_t kMaxVoteWindow = std::size_t(1) << 24;

class Vote {
 public:
  // Throws std::invalid_argument naming M and K unless 1 <= M <= kMaxVoteWindow
  // and 1 <= K <= kMaxClasses (checked before anything is allocated).
  Vote(std::size_t M, std::size_t K) : M_(checked(M, K)), K_(K), labels_(M, -1), proba_(M * K, 0.0f), counts_(K, 0) {}

  void reset() noexcept PLIES_NONBLOCKING {
    for (auto& c : counts_) c = 0;
    size_ = head_ = 0;
  }

  // Adds one prediction. Skipped (false): an invalid one, or one of another
  // class count than this vote's K (an engine of another model; its proba
  // past its own classes would be read as zeros).
  bool add(const Prediction& p) noexcept PLIES_NONBLOCKING {
    return p.valid && std::size_t(p.classes) == K_ && add(p.label, p.proba.data());
  }
  // The same from a label and its probabilities [K]. Skipped (false): a label
  // out of range, or a probability that is negative, NaN or infinite (one
  // such value would decide mean-proba and log-proba for as long as it is held).
  bool add(int label, const float* proba) noexcept PLIES_NONBLOCKING {
    if (label < 0 || std::size_t(label) >= K_) return false;
    for (std::size_t k = 0; k < K_; ++k)
      if (!(proba[k] >= 0.0f && proba[k] <= std::numeric_limits<float>::max())) return false;
    if (size_ == M_) --counts_[std::size_t(labels_[head_])];  // drop the oldest
    else ++size_;
    labels_[head_] = label;
    for (std::size_t k = 0; k < K_; ++k) proba_[head_ * K_ + k] = proba[k];
    ++counts_[std::size_t(label)];
    head_ = head_ + 1 == M_ ? 0 : head_ + 1;
    return true;
  }

  // The episode decision under `rule`; -1 while empty.
  int decide(EpisodeRule rule) const noexcept PLIES_NONBLOCKING {
    if (size_ == 0) return -1;
    switch (rule) {
      case EpisodeRule::Mode: return mode();
      case EpisodeRule::Last: return labels_[head_ == 0 ? M_ - 1 : head_ - 1];
      case EpisodeRule::LogProba:
      case EpisodeRule::MeanProba: {
        std::array<float, kMaxClasses> s{};
        if (rule == EpisodeRule::LogProba) mean_log_proba(s.data());
        else mean_proba(s.data());
        std::size_t best = 0;
        for (std::size_t k = 1; k < K_; ++k)
          if (s[k] > s[best]) best = k;  // first max: ties to the smallest class
        return int(best);
      }
    }
    return -1;
  }

  // The most frequent label among the last M (ties: the smallest class); -1 if empty.
  int mode() const noexcept {
    if (size_ == 0) return -1;
    std::size_t best = 0;
    for (std::size_t k = 1; k < K_; ++k)
      if (counts_[k] > counts_[best]) best = k;
    return int(best);
  }

  // out [K]: mean probability over the last M (zeros if empty). Recomputed each
  // call (O(M K)) so no rounding drift accumulates.
  void mean_proba(float* out) const noexcept { mean_of(out, [](float p) { return p; }); }
  // out [K]: mean of log(max(p, kLogProbaFloor)) over the last M (zeros if empty).
  void mean_log_proba(float* out) const noexcept {
    mean_of(out, [](float p) { return std::log(p > kLogProbaFloor ? p : kLogProbaFloor); });
  }

  std::size_t count(int label) const noexcept {
    return label >= 0 && std::size_t(label) < K_ ? counts_[std::size_t(label)] : 0;
  }
  std::size_t size() const noexcept { return size_; }
  std::size_t capacity() const noexcept { return M_; }
  std::size_t classes() const noexcept { return K_; }

 private:
  static std::size_t checked(std::size_t M, std::size_t K) {
    if (M == 0 || M > kMaxVoteWindow || K == 0 || K > kMaxClasses)
      throw std::invalid_argument("a vote over " + std::to_string(M) + " predictions of " + std::to_string(K) +
                                  " classes: the window must be 1.." + std::to_string(kMaxVoteWindow) +
                                  " and the classes 1.." + std::to_string(kMaxClasses));
    return M;
  }
  template <class F>
  void mean_of(float* out, F f) const noexcept {
    for (std::size_t k = 0; k < K_; ++k) out[k] = 0.0f;
    if (size_ == 0) return;
    for (std::size_t i = 0; i < size_; ++i)
      for (std::size_t k = 0; k < K_; ++k) out[k] += f(proba_[i * K_ + k]);
    for (std::size_t k = 0; k < K_; ++k) out[k] /= float(size_);
  }

  std::size_t M_, K_, size_ = 0, head_ = 0;
  std::vector<int> labels_;    // [M] ring
  std::vector<float> proba_;   // [M, K] ring
  std::vector<std::size_t> counts_;  // [K]
};

}  // namespace plies
