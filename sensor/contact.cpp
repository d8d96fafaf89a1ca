#include "sensor/contact.hpp"

#include <algorithm>
#include <cmath>

namespace plies::sensor {

ContactDetector::ContactDetector(int chips, ContactOptions options) : chips_(std::clamp(chips, 1, kMaxChips)), o_(options) {
  warmup_ = std::max<std::size_t>(1, std::size_t(std::lround(o_.warmup_s * o_.rate_hz)));
  hold_ = std::max<std::size_t>(1, std::size_t(std::lround(o_.hold_s * o_.rate_hz)));
  release_ = std::max<std::size_t>(1, std::size_t(std::lround(o_.release_s * o_.rate_hz)));
  alpha_ = 1.0 - std::exp(-1.0 / (o_.tau_s * o_.rate_hz));
}

void ContactDetector::reset() {
  n_ = above_ = below_ = 0;
  contact_ = false;
  sum_.fill(0.0);
}

void ContactDetector::follow(const float* field) {
  for (std::size_t c = 0; c < std::size_t(3 * chips_); ++c)
    baseline_[c] += float(alpha_ * (double(field[c]) - double(baseline_[c])));
}

ContactDetector::Event ContactDetector::update(const float* field, int touching) {
  const std::size_t C = std::size_t(3 * chips_);
  if (n_ < warmup_) {  // the first mean: no contact can be told before it
    if (touching == 1) return Event::None;  // and a touched reading is no baseline
    for (std::size_t c = 0; c < C; ++c) sum_[c] += field[c];
    if (++n_ == warmup_)
      for (std::size_t c = 0; c < C; ++c) baseline_[c] = float(sum_[c] / double(warmup_));
    return Event::None;
  }
  max_change_ = 0;
  for (int k = 0; k < chips_; ++k) {
    double s = 0;
    for (int a = 0; a < 3; ++a) {
      const double d = double(field[3 * k + a]) - double(baseline_[std::size_t(3 * k + a)]);
      s += d * d;
    }
    change_[std::size_t(k)] = float(std::sqrt(s));
    max_change_ = std::max(max_change_, change_[std::size_t(k)]);
  }
  Event ev = Event::None;
  if (touching >= 0) {  // the caller knows
    const bool now = touching == 1;
    if (now != contact_) ev = now ? Event::Contact : Event::Release;
    contact_ = now;
    above_ = below_ = 0;
    if (!contact_) follow(field);
    return ev;
  }
  if (!contact_) {
    above_ = max_change_ > o_.threshold_ut ? above_ + 1 : 0;
    if (above_ >= hold_) {
      contact_ = true;
      below_ = 0;
      ev = Event::Contact;
    } else if (above_ == 0) {
      follow(field);  // the drift, only while clearly untouched
    }
  } else {
    below_ = max_change_ < o_.release_ut ? below_ + 1 : 0;
    if (below_ >= release_) {
      contact_ = false;
      above_ = 0;
      ev = Event::Release;
    }
  }
  return ev;
}

}  // namespace plies::sensor
