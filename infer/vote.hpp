// Vote over the last M predictions: the mode (ties to the smallest class)
// and the mean probability. The grasp policy uses the mode of about 160
// predictions per grasp.
//
//   plies::Vote vote(/*M=*/160, eng.classes());   // allocates here only
//   vote.reset();                                 // at grasp onset, with eng.reset()
//   eng.push(r, p); vote.add(p);                  // invalid predictions are skipped
//   int k = vote.mode();                          // -1 while empty
//
// add/mode/mean_proba are noexcept and allocation-free. Letters: M window, K classes.
#pragma once

#include <cstddef>
#include <stdexcept>
#include <vector>

#include "infer/engine.hpp"

namespace plies {

class Vote {
 public:
  Vote(std::size_t M, std::size_t K) : M_(M), K_(K), labels_(M, -1), proba_(M * K, 0.0f), counts_(K, 0) {
    if (M == 0 || K == 0 || K > kMaxClasses) throw std::invalid_argument("Vote: M and K must be > 0, K <= kMaxClasses");
  }

  void reset() noexcept {
    for (auto& c : counts_) c = 0;
    size_ = head_ = 0;
  }

  // Adds one prediction; an invalid one is skipped. Returns whether it was counted.
  bool add(const Prediction& p) noexcept {
    if (!p.valid || p.label < 0 || std::size_t(p.label) >= K_) return false;
    if (size_ == M_) --counts_[std::size_t(labels_[head_])];  // drop the oldest
    else ++size_;
    labels_[head_] = p.label;
    for (std::size_t k = 0; k < K_; ++k) proba_[head_ * K_ + k] = p.proba[k];
    ++counts_[std::size_t(p.label)];
    head_ = head_ + 1 == M_ ? 0 : head_ + 1;
    return true;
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
  void mean_proba(float* out) const noexcept {
    for (std::size_t k = 0; k < K_; ++k) out[k] = 0.0f;
    if (size_ == 0) return;
    for (std::size_t i = 0; i < size_; ++i)
      for (std::size_t k = 0; k < K_; ++k) out[k] += proba_[i * K_ + k];
    for (std::size_t k = 0; k < K_; ++k) out[k] /= float(size_);
  }

  std::size_t count(int label) const noexcept {
    return label >= 0 && std::size_t(label) < K_ ? counts_[std::size_t(label)] : 0;
  }
  std::size_t size() const noexcept { return size_; }
  std::size_t capacity() const noexcept { return M_; }

 private:
  std::size_t M_, K_, size_ = 0, head_ = 0;
  std::vector<int> labels_;    // [M] ring
  std::vector<float> proba_;   // [M, K] ring
  std::vector<std::size_t> counts_;  // [K]
};

}  // namespace plies
