// The simulated cloth-stack trial world: a stack of folded layers of one
// cloth in front of the gripper, the stochastic outcome of each grasp, and
// the ReSkin readings of that grasp from the simulator's sensor model
// (datasets/simulator.hpp) for the contact that actually happened. Every
// parameter, its value and why is in docs/policy.md.
//
//   plies::policy::SimGripper world(sim_cfg, params, "white_towel", trial_seed);
//   world.move_to_start(); world.lower(kStartHeightMm - 14.0); world.slide(params.d_slide_mm);
//   world.lift(params.d_lift_mm); world.close();
//   while (world.next_reading(r)) engine.push(r, p);
//   RenderedFrames fr = world.frames_of_hold(cam);   // the webcam's frames of that hold (image policies)
//   world.pinched();   // the truth (the human watching), never seen by a policy
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include "datasets/camera.hpp"
#include "datasets/simulator.hpp"
#include "policy/gripper.hpp"
#include "policy/stack_model.hpp"
#include "src/rng.hpp"

namespace plies::policy {

struct TrialWorldParams {
  int stack_layers = 4;              // folded layers in the stack (>= 3)
  double height_variation_mm = 1.5;  // per-trial placement: base offset ~ U(-v/2, v/2)
  double edge_depth_max_mm = 1.5;    // per-trial horizontal edge depth ~ U(0, max) (the simulator's edge_depth_mm)
  double position_sd_mm = 0.8;       // arm repeatability + compliant finger links bending on contact, at the tip
  double fold_capture = 0.5;         // lower fraction of a layer whose fold the tip slides under
  double push_apart = 0.04;          // P(the slide pushes the top layer away) for a 1-layer pinch, x friction / 0.6
  double squeeze_mm = 0.5;           // per layer beyond the first: how far the slide closes the gap from each side, x sqrt(softness)
  double slip = 0.025;               // per held layer: P(slip in the final lift), x (0.6 / friction)^2, x (1 + marginality)
  double hold_s = 0.4;               // close .. end of the d_lift lift: the readings classified (160 at 400 Hz)
  double rate_hz = 400.0;
  double d_slide_mm = 15.0;          // tuned by hand in the reference work; recorded, no effect on the pinch model
  double d_lift_mm = 2.0;
  double attempt_s = 8.0;            // wall time of one attempt (motions + hold), advances the sensor's drift
  double sweep_tau_s = 0.0;          // the simulator's timed sweep of a thick stack's top fold (0 = by contact)
  int sensor_instance = 0;           // the board the classifier was trained on (the simulator's default)
  std::string training_cloth = "gray_towel";  // the cloth the hand-tuned heights d1, d2 were tuned on
};

// Checks every field; plies::UsageError naming it.
void check_params(const TrialWorldParams& p);

// Applies "key=value,key=value" (field names as above, e.g.
// "position_sd_mm=0.8,squeeze_mm=0.6") to `p` and checks the result;
// plies::UsageError naming an unknown key or a bad value.
void apply_world_overrides(TrialWorldParams& p, const std::string& overrides);

// The hand-tuned heights of the reference work: the centre of the band that
// pinches k layers on the nominal training stack (zero offset, nominal
// thickness). d1 = heights[1], d2 = heights[2].
double tuned_height_mm(const SimConfig& cfg, const TrialWorldParams& p, int layers);

// One trial's stack (drawn at construction).
struct Stack {
  std::vector<double> thickness_mm;  // top layer first
  double base_mm = 0;                // offset of the stack's bottom from nominal
  double edge_depth_mm = 0;
  std::vector<Band> bands;           // capture_bands(thickness, base, fold_capture)
};

class SimGripper final : public Gripper {
 public:
  SimGripper(const SimConfig& cfg, const TrialWorldParams& p, const std::string& cloth, uint64_t trial_seed);

  void move_to_start() override;
  void lower(double d_vert_mm) override;
  void slide(double d_slide_mm) override;
  void lift(double d_lift_mm) override;
  void close() override;
  bool next_reading(float* reading) override;
  std::size_t channels() const override { return kSimChannels; }
  double rate_hz() const override { return p_.rate_hz; }
  void open() override;
  void final_lift(double mm) override;

  // The webcam's frames of the hold since the last close() (the readings
  // next_reading gives), rendered from the same grasp the readings were
  // simulated for, at the camera's rate, seeded per trial and attempt (the
  // same trial and attempt give the same frames). plies::Error before any
  // close(); plies::UsageError for bad camera options.
  RenderedFrames frames_of_hold(const CameraOptions& cam) const;

  // The truth, for scoring trials (what the human sees).
  const Stack& stack() const { return stack_; }
  // Layers between the tips now. After close(): what a lift would carry, the
  // simulator's layers_held (a top layer the squeeze swept past the skin's
  // distal edge is no longer between the pads), the rule the data's labels
  // and frames follow; before it, what the slide pinched.
  int pinched() const { return pinched_; }
  double tip_height_mm() const { return actual_mm_; }  // where the tip actually went in
  bool slipped() const { return slipped_; }          // the final lift lost layers
  // The last close()'s grasp as the simulator saw it (tests, debugging).
  const GraspSpec& grasp_spec() const { return spec_; }
  const EpisodeSignal& grasp_signal() const { return grasp_; }
  const std::string& cloth() const { return cloth_->name; }

 private:
  const SimConfig& cfg_;
  TrialWorldParams p_;
  const Cloth* cloth_;
  uint64_t seed_;
  Rng rng_;
  Stack stack_;
  double height_mm_ = kStartHeightMm, actual_mm_ = 0;
  int pinched_ = 0, slid_band_ = 0, attempts_ = 0;
  bool slid_ = false, closed_ = false, slipped_ = false;
  GraspSpec spec_;       // of the last close()
  EpisodeSignal grasp_;  // its readings and geometry
  std::size_t cursor_ = 0;
};

}  // namespace plies::policy
