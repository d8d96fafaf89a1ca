#include "sensor/drift.hpp"

#include <algorithm>

#include "src/error.hpp"

namespace plies::sensor {

Rebaseliner::Rebaseliner(int chips, ContactOptions contact, std::vector<float> lo, std::vector<float> hi,
                         std::vector<float> centre, bool correct)
    : C_(std::size_t(3 * chips)), contact_(chips, contact), lo_(std::move(lo)), hi_(std::move(hi)),
      centre_(std::move(centre)), correct_(correct) {
  if (!centre_.empty() && (centre_.size() != C_ || lo_.size() != C_ || hi_.size() != C_))
    throw Error("baseline: the training range has " + std::to_string(centre_.size()) + " channels, the board sends " +
                std::to_string(C_));
  for (std::size_t c = 0; c < centre_.size(); ++c) margin_.push_back(std::max(5.0f, 0.1f * (hi_[c] - lo_[c])));
}

const float* Rebaseliner::apply(const float* x, int touching) {
  contact_.update(x, touching);
  if (centre_.empty() || !contact_.ready()) return x;
  const float* b = contact_.baseline();
  if (!contact_.in_contact()) {  // the baseline is only a baseline while nothing touches the skin
    drifted_ = false;
    worst_ = -1;
    excess_ = 0;
    for (std::size_t c = 0; c < C_; ++c) {
      const float past = std::max(lo_[c] - b[c], b[c] - hi_[c]) - margin_[c];
      if (past > excess_) {
        excess_ = past;
        worst_ = int(c);
        drifted_ = true;
      }
    }
  }
  if (!correct_) return x;
  for (std::size_t c = 0; c < C_; ++c) out_[c] = x[c] - (b[c] - centre_[c]);
  return out_.data();
}

}  // namespace plies::sensor
