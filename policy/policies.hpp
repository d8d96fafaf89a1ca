// The grasp policies, small classes behind one interface. A policy sees
// only what a robot would: the height it asked for and a classifier's
// verdict on the attempt (the vote's mode and mean probability over the
// hold's predictions: ~160 tactile readings, or the webcam's ~21 frames).
// It never sees the trial world.
//
//   auto pol = plies::policy::make_policy("feedback-tactile", params);
//   pol->begin(/*target=*/2, rng);
//   double h = pol->next_height_mm();            // grasp there, classify, then
//   Decision d = pol->observe(h, evidence, attempt, max_attempts);
//
// Methods (REFERENCE.md, "Grasp policy"; the reference work's parameters):
//   fixed-open-loop   the hand-tuned height d_k, one attempt, no feedback
//   random-image      uniform heights in [d2 - 2 mm, d1 + 2 mm] until the
//                     image classifier's mode over the hold's frames says the target
//   random-tactile    the same, the tactile classifier deciding
//   feedback-image    start at d1 + 2 mm; mode too many layers: raise 2 mm,
//                     too few: lower 2 mm; accept when the mode says the
//                     target; the image classifier deciding
//   feedback-tactile  the same, the tactile classifier deciding
//   belief-tactile    (beyond the reference) a belief over the stack's layer
//                     thickness, height offset and how the classifier reads
//                     this cloth, updated with the mean probabilities of
//                     every attempt; grasps where the target is most likely
//                     and accepts on posterior confidence
// An image method and its tactile twin are one class: the same decisions
// from the same kind of evidence, only the sense differs (Policy::sense).
#pragma once

#include <memory>
#include <string>
#include <vector>

#include "src/rng.hpp"

namespace plies::policy {

// What the policy reads: nothing (open loop), the ReSkin through the
// engine, or the webcam through a frame classifier (frame_classifier.hpp).
enum class Sense { None, Tactile, Image };
const char* sense_name(Sense s);

// What the classifier said about one attempt, indexed by layers pinched
// (class "k layers" -> index k).
struct Evidence {
  int mode = -1;                  // the vote's mode, -1 when no valid prediction
  std::vector<float> mean_proba;  // [K] mean probability over the attempt's predictions
  std::size_t predictions = 0;    // valid predictions voted on
};

enum class Decision { Accept, Retry };

struct PolicyParams {
  double d1_mm = 12.0, d2_mm = 8.0;  // hand-tuned heights for 1 and 2 layers (tuned_height_mm)
  double step_mm = 2.0;              // feedback-*'s step
  double start_above_mm = 2.0;       // feedback-* starts at d1 + this
  double random_margin_mm = 2.0;     // random-*'s range [d2 - m, d1 + m]
  // belief-tactile
  int stack_layers = 4;                         // known: the same number of folded cloths every trial
  double thickness_lo_mm = 2.5, thickness_hi_mm = 6.5, thickness_step_mm = 0.1;  // hypotheses of the layer thickness
  // Prior over the thickness: ~ exp(-(t - training)^2 / 2 sd^2), the training
  // cloth's thickness as the best first guess; 0 = uniform (the default:
  // sd 1 mm halves the attempts on the training cloth but costs success on
  // the unseen ones, docs/policy.md).
  double thickness_prior_sd_mm = 0.0;
  double training_thickness_mm = 4.0;  // policy_params_for sets it from the cloth table
  double offset_range_mm = 1.5, offset_step_mm = 0.1;  // hypotheses of the stack's height offset, +-range
  double belief_sd_mm = 0.8;        // the position noise it assumes (the arm + fingers, measurable)
  double belief_fold_capture = 0.5;
  double belief_surprise = 0.05;    // mass of "the pinch was not what the geometry says" (squeeze, push)
  double evidence_floor = 0.02;     // added to each mean probability (no class is impossible)
  // The classifier was trained on one cloth; on another it may read k layers
  // as about k * s layers (a thicker cloth looks like more), s unknown. The
  // belief carries s on this grid too; lo = hi = 1 takes the classes at their word.
  double reading_scale_lo = 0.7, reading_scale_hi = 1.6, reading_scale_step = 0.1;
  double reading_scale_prior_sd = 0.2;  // prior ~ exp(-(s - 1)^2 / 2 sd^2): mostly the classes mean what they say
  double accept_posterior = 0.8;    // accept when P(target pinched | everything) reaches this
  double accept_posterior_last = 0.4;  // ... at the last allowed attempt (failing is certain otherwise)
  double height_lo_mm = 0.0, height_hi_mm = 30.0, height_step_mm = 0.1;  // heights it considers
};

class Policy {
 public:
  virtual ~Policy() = default;
  virtual std::string name() const = 0;
  // What it reads. Sense::None (fixed-open-loop): no classifier ends its
  // trials, so its failures are all grasp failures (the reference's "-").
  virtual Sense sense() const = 0;
  bool uses_classifier() const { return sense() != Sense::None; }
  // A new trial for `target` layers; `rng` is the policy's own stream.
  virtual void begin(int target, Rng& rng) = 0;
  // The height (mm above the table) of the next attempt.
  virtual double next_height_mm() = 0;
  // The classifier's verdict on the attempt at `height_mm`; attempt is
  // 0-based, max_attempts = T.
  virtual Decision observe(double height_mm, const Evidence& ev, int attempt, int max_attempts) = 0;
};

// Throws plies::UsageError naming the first parameter out of its range.
void check_policy_params(const PolicyParams& p);
// `plies trials --policy key=value,...`: sets the named PolicyParams fields
// (docs/policy.md lists them); `p` changes only if all are valid.
void apply_policy_overrides(PolicyParams& p, const std::string& overrides);

// The methods' names, in the reference's table order (belief-tactile last).
const std::vector<std::string>& policy_names();
// What the method of that name reads; plies::UsageError for an unknown name.
Sense policy_sense(const std::string& name);
// plies::UsageError for an unknown name (listing the known ones).
std::unique_ptr<Policy> make_policy(const std::string& name, const PolicyParams& p);

}  // namespace plies::policy
