#include "policy/trial_world.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>

#include "policy/overrides.hpp"
#include "src/error.hpp"

namespace plies::policy {

namespace {

// The training (gray) towel's friction and compression pressure: the cloth
// the push, squeeze and slip probabilities are stated for (docs/policy.md).
constexpr double kRefFriction = 0.6;
constexpr double kRefCompressionKpa = 6.0;
// Per-trial log-sd of the stack's loft (how fluffed it lies), as the simulator's.
constexpr double kLoftSd = 0.04;

int band_of(const std::vector<Band>& bands, double h) {
  for (std::size_t k = 0; k < bands.size(); ++k)
    if (h >= bands[k].lo && h < bands[k].hi) return int(k);
  return int(bands.size()) - 1;
}

// 0 at the band's centre, 1 at its edge (0 for the open-ended bands' far side).
double marginality(const Band& b, double h) {
  if (std::isinf(b.lo) || std::isinf(b.hi)) return 0.0;
  const double half = 0.5 * (b.hi - b.lo);
  return std::clamp(std::abs(h - b.center()) / half, 0.0, 1.0);
}

}  // namespace

void check_params(const TrialWorldParams& p) {
  auto bad = [](const std::string& what) { throw UsageError("trial world: " + what); };
  if (p.stack_layers < 3 || p.stack_layers > 8) bad("stack_layers must be 3..8 (the simulator's limit)");
  if (!(p.height_variation_mm >= 0 && p.height_variation_mm <= 5)) bad("height_variation_mm must be in [0, 5]");
  if (!(p.edge_depth_max_mm >= 0 && p.edge_depth_max_mm <= 4)) bad("edge_depth_max_mm must be in [0, 4]");
  if (!(p.position_sd_mm > 0 && p.position_sd_mm <= 3)) bad("position_sd_mm must be in (0, 3]");
  if (!(p.fold_capture > 0 && p.fold_capture < 1)) bad("fold_capture must be in (0, 1)");
  if (!(p.push_apart >= 0 && p.push_apart <= 0.5)) bad("push_apart must be in [0, 0.5]");
  if (!(p.squeeze_mm >= 0 && p.squeeze_mm <= 3)) bad("squeeze_mm must be in [0, 3]");
  if (!(p.slip >= 0 && p.slip <= 0.3)) bad("slip must be in [0, 0.3]");
  if (!(p.hold_s >= 0.05 && p.hold_s <= 5)) bad("hold_s must be in [0.05, 5] s");
  if (!(p.rate_hz >= 10 && p.rate_hz <= 10000)) bad("rate_hz must be 10..10000");
  if (!(p.attempt_s >= 0 && p.attempt_s <= 120)) bad("attempt_s must be in [0, 120] s");
  if (!(p.sweep_tau_s >= 0 && p.sweep_tau_s <= 10)) bad("sweep_tau_s must be in [0, 10] s");
  if (p.sensor_instance < 0) bad("sensor_instance must be >= 0");
}

void apply_world_overrides(TrialWorldParams& out, const std::string& overrides) {
  TrialWorldParams p = out;  // `out` changes only if everything is valid
  const std::vector<OverrideField> fields = {
      {"stack_layers", nullptr, &p.stack_layers},
      {"height_variation_mm", &p.height_variation_mm, nullptr},
      {"edge_depth_max_mm", &p.edge_depth_max_mm, nullptr},
      {"position_sd_mm", &p.position_sd_mm, nullptr},
      {"fold_capture", &p.fold_capture, nullptr},
      {"push_apart", &p.push_apart, nullptr},
      {"squeeze_mm", &p.squeeze_mm, nullptr},
      {"slip", &p.slip, nullptr},
      {"hold_s", &p.hold_s, nullptr},
      {"rate_hz", &p.rate_hz, nullptr},
      {"d_slide_mm", &p.d_slide_mm, nullptr},
      {"d_lift_mm", &p.d_lift_mm, nullptr},
      {"attempt_s", &p.attempt_s, nullptr},
      {"sweep_tau_s", &p.sweep_tau_s, nullptr},
      {"sensor_instance", nullptr, &p.sensor_instance}};
  apply_overrides("--world", fields, overrides);
  check_params(p);
  out = p;
}

double tuned_height_mm(const SimConfig& cfg, const TrialWorldParams& p, int layers) {
  const Cloth& c = cfg.cloth(p.training_cloth);
  return capture_bands_uniform(p.stack_layers, c.layer_thickness_mm, 0.0, p.fold_capture)[std::size_t(layers)].center();
}

SimGripper::SimGripper(const SimConfig& cfg, const TrialWorldParams& p, const std::string& cloth, uint64_t trial_seed)
    : cfg_(cfg), p_(p), cloth_(&cfg.cloth(cloth)), seed_(trial_seed), rng_(derive_seed(trial_seed, 0x57ACull)) {
  check_params(p);
  // The stack as the human laid it out this trial.
  const double loft = std::exp(kLoftSd * rng_.normal());
  for (int l = 0; l < p.stack_layers; ++l) {
    const double t = cloth_->layer_thickness_mm * loft * (1.0 + cloth_->thickness_cv * rng_.normal());
    stack_.thickness_mm.push_back(std::max(cloth_->min_thickness_mm + 0.2, t));
  }
  stack_.base_mm = rng_.uniform(-0.5, 0.5) * p.height_variation_mm;
  stack_.edge_depth_mm = rng_.uniform(0.0, p.edge_depth_max_mm);
  stack_.bands = capture_bands(stack_.thickness_mm, stack_.base_mm, p.fold_capture);
}

void SimGripper::move_to_start() {
  open();
  height_mm_ = kStartHeightMm;
}

void SimGripper::lower(double d_vert_mm) { height_mm_ -= d_vert_mm; }

void SimGripper::slide(double) {
  // Each attempt draws from its own stream: the same heights give the same
  // pinches whatever came before.
  Rng r(derive_seed(seed_, 2 * uint64_t(attempts_) + 1));
  actual_mm_ = std::max(0.0, height_mm_ + r.normal(0.0, p_.position_sd_mm));
  int k = band_of(stack_.bands, actual_mm_);
  const double mu = cloth_->friction / kRefFriction, soft = kRefCompressionKpa / cloth_->compression_kpa;
  if (k == 1) {
    // The slide can push the top layer away instead of going under it.
    if (r.uniform() < p_.push_apart * mu) k = 0;
  } else if (k >= 2 && k < p_.stack_layers) {
    // The slide drags the layers above down onto layer k and presses the gap
    // under it shut from both sides by about the same distance whatever the
    // cloth (more for a softer one): the band that pinches k narrows around
    // its centre, so a thin cloth's gap closes sooner. Outside it the tip
    // ends one gap up (above the centre) or down.
    const Band& b = stack_.bands[std::size_t(k)];
    const double half = 0.5 * (b.hi - b.lo);
    const double lost = std::min(0.8 * half, p_.squeeze_mm * (k - 1) * std::sqrt(soft));
    if (std::abs(actual_mm_ - b.center()) > half - lost) k += actual_mm_ > b.center() ? -1 : 1;
  }
  pinched_ = slid_band_ = k;
  slid_ = true;
}

void SimGripper::lift(double) {}

void SimGripper::close() {
  GraspSpec g;
  g.cloth = cloth_->name;
  g.layers_pinched = slid_ ? pinched_ : 0;
  const Band& b = stack_.bands[std::size_t(g.layers_pinched)];
  // The simulator's approach height: the tip's offset from where this pinch
  // sits nominally (+-2 mm in the training data).
  g.approach_height_mm = std::clamp(actual_mm_ - b.center(), -2.0, 2.0);
  g.edge_depth_mm = stack_.edge_depth_mm;
  Rng r(derive_seed(seed_, 2 * uint64_t(attempts_) + 2));
  g.squeeze_scale = std::exp(r.normal(0.0, 0.12));
  g.sensor_instance = p_.sensor_instance;
  g.rate_hz = p_.rate_hz;
  g.approach_s = 0.25;  // a little free air before the close: the engine is reset at the close anyway
  g.grasp_s = p_.hold_s;
  g.release_s = 0.05;
  g.lift_mm_s = p_.d_lift_mm / p_.hold_s;
  g.sweep_tau_s = p_.sweep_tau_s;
  g.session_time_s = double(attempts_) * p_.attempt_s;
  g.session_seed = derive_seed(seed_, 0x5E55ull);
  g.stack_layers = p_.stack_layers;  // the rest lies below the lower finger (only the camera sees it)
  grasp_ = simulate_grasp(cfg_, g, r);
  spec_ = g;
  // What a lift would carry: a top layer swept past the skin's distal edge
  // has left the pinch (the simulator's rule for labels and frames too).
  if (slid_) pinched_ = std::min(pinched_, grasp_.layers_held);
  cursor_ = grasp_.grasp_begin;
  closed_ = true;
  ++attempts_;
}

bool SimGripper::next_reading(float* reading) {
  if (!closed_ || cursor_ >= grasp_.grasp_end) return false;
  std::memcpy(reading, grasp_.readings.data() + cursor_ * kSimChannels, kSimChannels * sizeof(float));
  ++cursor_;
  return true;
}

RenderedFrames SimGripper::frames_of_hold(const CameraOptions& cam) const {
  if (attempts_ == 0) throw Error("trial world: frames_of_hold() before any close()");
  CameraOptions c = cam;
  c.keep_images = true;  // the classifier takes decoded frames (decoded from the JPEG the webcam sends)
  return render_grasp_frames(cfg_, spec_, grasp_, grasp_.grasp_begin, grasp_.grasp_end, c,
                             derive_seed(seed_, 0xCA3E000000ull + uint64_t(attempts_ - 1)));
}

void SimGripper::open() {
  closed_ = slid_ = false;
  pinched_ = 0;
}

void SimGripper::final_lift(double) {
  slipped_ = false;
  if (!closed_ || pinched_ == 0) return;
  Rng r(derive_seed(seed_, 0x5119ull));
  const double mu = cloth_->friction / kRefFriction;
  // How near the edge of the band it slid into the tip went in (the pinch
  // may hold fewer: a swept top layer).
  const double m = marginality(stack_.bands[std::size_t(slid_band_)], actual_mm_);
  const double p = std::min(0.9, p_.slip * pinched_ / (mu * mu) * (1.0 + m));
  if (r.uniform() < p) {
    slipped_ = true;
    pinched_ = int(r.below(uint64_t(pinched_)));  // the lower layers slide out
  }
}

}  // namespace plies::policy
