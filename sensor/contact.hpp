// Contact against the no-contact baseline, for a recorder or a live loop that
// must find grasps by itself (`plies record --auto`).
//
// The baseline is each channel's mean while nothing touches the skin: the
// mean of the first warmup_s, then an exponential average with time constant
// tau_s that follows the slow drift of the field (temperature, time) and is
// frozen while in contact. The change of chip k is |B_k - baseline_k|, the
// length of its 3-axis field change in uT; contact begins when the largest
// chip change stays above threshold_ut for hold_s, and ends when it stays
// below release_ut for release_s (hysteresis: a grasp's own ripple does not
// end it). Allocation-free after construction.
#pragma once

#include <array>
#include <cstddef>

#include "sensor/packet_parser.hpp"

namespace plies::sensor {

struct ContactOptions {
  double rate_hz = 400;
  double threshold_ut = 25;  // a fingertip on ReSkin moves its chips by tens to hundreds of uT
  double release_ut = 12;
  double hold_s = 0.02;      // 8 readings at 400 Hz: one noisy reading is no contact
  double release_s = 0.25;
  double tau_s = 2.0;
  double warmup_s = 0.5;
  // A board at `rate_hz` with contact at `threshold_ut`, released at half of it.
  static ContactOptions at(double rate_hz, double threshold_ut) {
    ContactOptions o;
    o.rate_hz = rate_hz;
    o.threshold_ut = threshold_ut;
    o.release_ut = threshold_ut / 2;
    return o;
  }
};

class ContactDetector {
 public:
  enum class Event { None, Contact, Release };
  ContactDetector(int chips, ContactOptions options);
  // One reading's 3 * chips fluxes. `touching` (1 or 0) overrides the
  // detector's own decision when the caller knows; -1 detects.
  Event update(const float* field, int touching = -1);
  bool ready() const { return n_ >= warmup_; }  // the baseline has its first mean
  bool in_contact() const { return contact_; }
  float chip_change(int chip) const { return change_[std::size_t(chip)]; }
  float max_change() const { return max_change_; }
  const float* baseline() const { return baseline_.data(); }
  // Starts the baseline afresh (the board was replugged).
  void reset();

 private:
  void follow(const float* field);  // the baseline's exponential average takes one untouched reading

  int chips_;
  ContactOptions o_;
  std::size_t warmup_, hold_, release_;
  double alpha_;
  std::array<float, 3 * kMaxChips> baseline_{};
  std::array<double, 3 * kMaxChips> sum_{};
  std::array<float, kMaxChips> change_{};
  float max_change_ = 0;
  std::size_t n_ = 0, above_ = 0, below_ = 0;
  bool contact_ = false;
};

}  // namespace plies::sensor
