// A cell of the reference work's Tables 3.2 / 3.3: one method, one cloth,
// one target layer count, N trials, scored and summarised with a 95 %
// Wilson interval on the success rate. `plies trials` prints one cell;
// `plies reproduce` runs every cell. A tactile method reads the engine
// (CellSensors::tactile); an image method the frame classifier on the trial
// world's webcam frames (CellSensors::image, one per worker thread).
//
// Trials are paired across methods: trial i of (cloth, layers) is the same
// stack (same seed) for every method, so methods are compared on the same
// worlds. Deterministic by seed for any thread count.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "datasets/camera.hpp"
#include "datasets/simulator.hpp"
#include "infer/engine.hpp"
#include "policy/controller.hpp"
#include "policy/frame_classifier.hpp"
#include "policy/policies.hpp"
#include "policy/trial_world.hpp"

namespace plies::policy {

struct CellSpec {
  std::string method = "feedback-tactile";
  std::string cloth = "gray_towel";
  int layers = 1;
  int trials = 100;
  uint64_t seed = 1;
  TrialOptions trial;
  bool realtime = false;  // pace readings at 400 Hz (then one thread)
  double spin_us = 0;     // realtime: busy-wait this long before each release
  int threads = 0;        // 0 = all cores (simulation time only)
  bool progress = true;
};

// What the methods read. A tactile method needs `tactile`, an image method
// `image` (and the camera its classifier was trained on); fixed-open-loop
// reads nothing but checks the tactile model when given.
struct CellSensors {
  std::shared_ptr<const EngineModel> tactile;  // the engine's model (a native model file)
  FrameClassifierFactory image;                // makes one frame classifier per worker thread
  CameraOptions camera;                        // the trial world's webcam (frame size = the classifier's)
};

struct CellResult {
  CellSpec spec;
  Sense sense = Sense::Tactile;
  bool uses_classifier = true;  // a classifier ends the trials (fixed-open-loop: none, so no prediction failures)
  int successes = 0, prediction_failures = 0, grasp_failures = 0;
  double attempts_mean = 0, attempts_std = 0;  // population std, like the reference's +-
  double ci_lo = 0, ci_hi = 0;                 // 95 % Wilson interval on the success rate
  std::vector<TrialResult> trials;
  LoopRecorder loop;                           // realtime: latency and misses
  FrameStats frames;                           // image methods: frames classified, ms per frame
  std::string image_classifier;                // its name (FrameClassifier::name)
  int camera_width = 0;                        // image methods: the webcam's frame width
  double wall_s = 0;
  double rate() const { return spec.trials ? double(successes) / spec.trials : 0.0; }
};

// The seed of trial i's world in (cloth, layers) under `seed` (shared by every method).
uint64_t trial_world_seed(uint64_t seed, const std::string& cloth, int layers, int trial);

// The policy parameters for a world: the hand-tuned heights from the
// training cloth, the stack's layer count.
PolicyParams policy_params_for(const SimConfig& cfg, const TrialWorldParams& wp);

// plies::UsageError for bad use before any trial: an unknown method, an
// image method without `sensors.image` or with --realtime (the 400 Hz
// pacing is the tactile loop's), a tactile method without `sensors.tactile`.
CellResult run_cell(const CellSpec& spec, const CellSensors& sensors, const SimConfig& cfg, const TrialWorldParams& wp,
                    const PolicyParams& pp);
// Tactile methods (and fixed-open-loop) only.
CellResult run_cell(const CellSpec& spec, std::shared_ptr<const EngineModel> model, const SimConfig& cfg,
                    const TrialWorldParams& wp, const PolicyParams& pp);

// The row as the reference prints it, e.g.
// "| gray_towel | feedback-tactile | 97/100 (0.92-0.99) | 2/100 | 1/100 | 3.1 +- 1.0 |";
// `more_columns` (e.g. "a | b") are appended as further cells.
std::string cell_markdown_row(const CellResult& r, const std::string& more_columns = "");
// JSON object of a cell (counts, rate, interval, attempts, per-trial
// outcomes, latency when realtime, frames and ms per frame for an image method).
std::string cell_json(const CellResult& r, bool with_trials);

}  // namespace plies::policy
