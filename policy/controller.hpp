// The 400 Hz controller: one grasp attempt (lower, slide, lift, close, then
// every reading into the engine and the vote, reset at the close; or, for an
// image policy, every webcam frame of the hold through the frame classifier
// and the vote) and one trial of the reference protocol (at most T
// attempts, the final 4 cm lift when the policy accepts), scored by the
// reference work's failure taxonomy.
//
// Time: by default the readings are pushed as fast as the engine goes
// (simulation time). realtime = true releases each reading at its 400 Hz
// tick on an absolute deadline (infer/realtime_loop.hpp) and records the
// engine's latency and the deadline misses.
#pragma once

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "infer/engine.hpp"
#include "infer/realtime_loop.hpp"
#include "infer/vote.hpp"
#include "policy/frame_classifier.hpp"
#include "policy/gripper.hpp"
#include "policy/policies.hpp"
#include "policy/trial_world.hpp"

namespace plies::policy {

// Class index -> layers pinched, from class names that start with the
// count ("0 layers", "1 layer", "2cloth"...). plies::Error naming the model
// when a name has no leading count or two classes share one.
std::vector<int> class_layers(const std::vector<std::string>& classes, const std::string& model);

struct LoopRecorder {
  bool realtime = false;
  int64_t spin_ns = 0;  // busy-wait this long before each release (hides the kernel's wake-up latency)
  LoopStats stats;  // merged over every attempt (realtime only)
};

// One attempt at `height_mm`: the motions, the close (engine.reset(),
// vote.reset()), then every reading of the hold pushed and voted. Evidence
// indexed by layers (class_layers), K = max layers + 1.
Evidence run_attempt(Gripper& g, double height_mm, const TrialWorldParams& wp, Engine& eng, Vote& vote,
                     const std::vector<int>& layers_of_class, LoopRecorder& rec);

// The image classifier inside the loop: frames seen, and the time spent
// rendering them (the simulated webcam) and classifying them.
struct FrameStats {
  uint64_t frames = 0, attempts = 0;
  int64_t classify_ns = 0, render_ns = 0;
  void merge(const FrameStats& o) {
    frames += o.frames, attempts += o.attempts, classify_ns += o.classify_ns, render_ns += o.render_ns;
  }
  double classify_ms_per_frame() const { return frames ? 1e-6 * double(classify_ns) / double(frames) : 0.0; }
  double render_ms_per_frame() const { return frames ? 1e-6 * double(render_ns) / double(frames) : 0.0; }
};

// One attempt judged by the webcam: the same motions and close, then the
// hold's frames (SimGripper::frames_of_hold, at the camera's rate) through
// the frame classifier and into `vote` (reset first; each frame votes its
// most probable class with its probabilities), the evidence built as
// run_attempt builds it. The frames of one hold go through the classifier in
// one batch: the policy decides only when the hold has ended, so a camera
// loop classifying each frame as it comes gives the same evidence. `vote`
// should hold every frame of a hold (its capacity is the window).
Evidence run_image_attempt(SimGripper& g, double height_mm, const TrialWorldParams& wp, FrameClassifier& clf,
                           const CameraOptions& cam, Vote& vote, const std::vector<int>& layers_of_class,
                           FrameStats& stats);

// The evidence of a vote over predictions of classes `layers_of_class`.
Evidence evidence_of(const Vote& vote, const std::vector<int>& layers_of_class);

enum class Outcome { Success, PredictionFailure, GraspFailure };
const char* outcome_name(Outcome o);

struct AttemptRecord {
  double height_mm = 0;     // asked for
  double actual_mm = 0;     // where the tip went in (truth)
  int pinched = 0;          // layers actually between the tips (truth)
  int vote = -1;            // the classifier's mode, in layers
  float p_target = 0;       // mean probability of the target
};

struct TrialResult {
  int target = 1;
  std::vector<AttemptRecord> attempts;
  bool accepted = false;   // the policy ended the trial (final lift)
  bool slipped = false;    // layers slipped out during the final lift
  int held_after_lift = 0; // layers held at the end (0 if never lifted)
  Outcome outcome = Outcome::GraspFailure;
  std::string why;         // one line: what happened
};

// The reference work's taxonomy (section 3.4.1), from what happened:
//  success             accepted, the target held through the final lift
//  prediction failure  the classifier ended the trial wrongly (accepted with
//                      the wrong count), or it kept the trial going to T
//                      although some attempt held the target
//  grasp failure       the target was never held at any step up to T, or
//                      it was held and accepted but slipped in the lift
// A policy that does not read a classifier (fixed-open-loop) has no
// prediction failures: every failure of it is a grasp failure.
void classify_outcome(TrialResult& r, bool uses_classifier);

struct TrialOptions {
  int max_attempts = 10;  // T
  int vote = 160;         // predictions the mode is taken over (the whole hold)
};

// One attempt at a height, whatever the sense: run_attempt or
// run_image_attempt bound to their classifier.
using AttemptFn = std::function<Evidence(SimGripper& world, double height_mm)>;

// One trial: the policy against the world, each attempt through `attempt`.
TrialResult run_trial(Policy& pol, SimGripper& world, const AttemptFn& attempt, int target, const TrialOptions& opt,
                      Rng& policy_rng);
// The same through the engine (a tactile policy, or one that reads nothing).
TrialResult run_trial(Policy& pol, SimGripper& world, const TrialWorldParams& wp, Engine& eng, Vote& vote,
                      const std::vector<int>& layers_of_class, int target, const TrialOptions& opt, Rng& policy_rng,
                      LoopRecorder& rec);

}  // namespace plies::policy
