// Baseline and drift for the live loop. ReSkin's no-contact field drifts with
// temperature and time (eFlesh's normal-force runs: ~100 uT in 6 minutes on
// some channels). A Rebaseliner follows the board's baseline while nothing
// touches the skin (ContactDetector) and
//  - re-baselines: the reading given to the model is x - (baseline - centre),
//    centre being the training data's mean no-contact field, so every grasp
//    starts from the field the model was trained at (frozen during contact);
//  - detects drift: the live baseline outside the training data's range
//    [lo, hi] per channel by more than a margin (10% of the range, at least
//    5 uT) means the model sees a field it never saw.
// Allocation-free after construction; the ranges come from the model file
// (infer/training_baseline.hpp), passed in as plain vectors (sensor/ does not
// depend on infer/).
#pragma once

#include <array>
#include <vector>

#include "sensor/contact.hpp"

namespace plies::sensor {

class Rebaseliner {
 public:
  // lo, hi, centre: [3 * chips] each; empty: no training range known (no
  // drift check, no correction).
  Rebaseliner(int chips, ContactOptions contact, std::vector<float> lo, std::vector<float> hi,
              std::vector<float> centre, bool correct);
  // The reading to give the model (x itself unless correcting). `touching`:
  // whether something touches the skin, when the caller knows (a controller
  // knows when its gripper is closed; a recording, when its grasp began):
  // 1 or 0; -1 leaves it to the contact detector.
  const float* apply(const float* x, int touching = -1);
  bool has_range() const { return !centre_.empty(); }
  bool drifted() const { return drifted_; }
  // The channel furthest outside the range, and by how many uT past the margin.
  int worst_channel() const { return worst_; }
  float excess_ut() const { return excess_; }
  float baseline(int channel) const { return contact_.baseline()[channel]; }
  float lo(int channel) const { return lo_[std::size_t(channel)]; }
  float hi(int channel) const { return hi_[std::size_t(channel)]; }
  const ContactDetector& contact() const { return contact_; }

 private:
  std::size_t C_;
  ContactDetector contact_;
  std::vector<float> lo_, hi_, centre_, margin_;
  bool correct_, drifted_ = false;
  int worst_ = -1;
  float excess_ = 0;
  std::array<float, 3 * kMaxChips> out_{};
};

}  // namespace plies::sensor
