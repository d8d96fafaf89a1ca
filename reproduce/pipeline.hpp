// `plies reproduce`: the main job. From nothing, in this process: simulate
// the training cloth and the two unseen cloths (with the webcam), Table 3.1
// (kNN cross-validation, cross-cloth), Tables 3.4-3.6 (deep ablation
// sweeps), the deployed kNN, the image baseline (ResNet-18 on the same
// training episodes), Tables 3.2 / 3.3 (every grasp policy through the
// engine or the image classifier), and DIR/report.md with its figures, every
// table beside the reference work's. Everything is on SIMULATED data and
// says so.
//
//   plies::reproduce::Options o;  o.quick = true;  o.out = "out/repro";
//   plies::reproduce::run(o);     // prints "[k/7] step: what (s)" per step
//
// Output is staged in DIR/.work and moved into DIR when every step has
// succeeded (report.md last). A failed run leaves DIR/.work; the same
// command again resumes the sweeps from their results.jsonl, and so does a
// rerun on a finished DIR (same grid, same data fingerprint; fresh: never).
#pragma once

#include <cstdint>
#include <string>

namespace plies::reproduce {

// --quick's image baseline: a 160-pixel-wide webcam (crop 90, network input
// 56 x 56) and a few epochs; full: the reference recipe (640 x 480, input
// 224, 30 epochs, batch 64).
inline constexpr int kQuickCameraWidth = 160, kFullCameraWidth = 640;
inline constexpr int kQuickImageEpochs = 6, kFullImageEpochs = 30;
inline constexpr int kImageBatch = 64;

struct Options {
  bool quick = false;
  std::string out;
  uint64_t seed = 1;
  int trials = 100;
  int threads = 0;   // 0 = all cores
  bool quiet = false;
  bool fresh = false;        // ignore sweep rows of earlier runs
  bool skip_sweeps = false;  // leave Tables 3.4-3.6 out (the report says so)
  bool skip_images = false;  // no camera, no ResNet-18, no image methods (the report says so)
  int camera_width = 0;      // 0: kQuickCameraWidth under quick, kFullCameraWidth otherwise
  int image_epochs = 0;      // 0: kQuickImageEpochs under quick, kFullImageEpochs otherwise
  std::string image_weights; // torchvision ResNet-18 weights to start from ("" = from scratch)

  int camera_width_used() const { return camera_width > 0 ? camera_width : quick ? kQuickCameraWidth : kFullCameraWidth; }
  int image_epochs_used() const { return image_epochs > 0 ? image_epochs : quick ? kQuickImageEpochs : kFullImageEpochs; }
  // The command line that gives this run.
  std::string command() const;
};

// UsageError naming the option for a value out of range (trials, threads,
// camera width, epochs, an empty output folder).
void check_options(const Options& o);

// Runs every step and publishes DIR. UsageError for bad use (DIR is a file);
// Error for a failure, its message ending with where the partial work is.
void run(const Options& o);

// The subcommand's help: the steps, the folder, the timing.
const char* help_text();

}  // namespace plies::reproduce
