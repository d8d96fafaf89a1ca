// plies reproduce [--quick] -o DIR: the main job, every table of the
// reference work on SIMULATED data. The pipeline is the reproduce library
// (reproduce/pipeline.hpp); this file only parses the options.
#include <memory>

#include "cli/commands.hpp"
#include "reproduce/pipeline.hpp"

namespace plies::cli {

void add_reproduce(CLI::App& app) {
  auto* sub = app.add_subcommand("reproduce", reproduce::help_text());
  auto o = std::make_shared<reproduce::Options>();
  sub->add_flag("--quick", o->quick,
                "Small sweeps, 20 CV splits, a 160 x 120 webcam and 6 ResNet-18 epochs (the policy trials keep --trials)");
  sub->add_option("-o,--output", o->out, "Output folder (created; this run's entries in it are replaced)")
      ->check(non_empty_path())
      ->required();
  sub->add_option("--seed", o->seed, "Seed of everything: data (cloth i: seed + i), splits, models, trials")
      ->capture_default_str()
      ->check(whole_number(0));
  sub->add_option("--trials", o->trials, "Trials per policy cell (method x cloth x layers)")->capture_default_str();
  sub->add_option("--threads", o->threads, "Worker threads (0 = all cores)")->capture_default_str()->check(thread_count());
  sub->add_flag("-q,--quiet", o->quiet, "No progress bars");
  sub->add_flag("--skip-sweeps", o->skip_sweeps,
                "Leave out Tables 3.4-3.6 (the deep sweeps, most of the time); the report says they were skipped");
  sub->add_flag("--skip-images", o->skip_images,
                "Leave out the image baseline (webcam, ResNet-18, random-image and feedback-image); the report says so");
  sub->add_option("--camera-width", o->camera_width,
                  "Webcam frame width in pixels (height 3/4 of it; crop and network input scale with it). "
                  "Default: 160 under --quick (input 56), 640 otherwise (the reference's, input 224)")
      ->check(whole_number(32, 1920));
  sub->add_option("--image-epochs", o->image_epochs, "ResNet-18 epochs. Default: 6 under --quick, 30 otherwise")
      ->check(whole_number(1, 1000));
  sub->add_option("--image-weights", o->image_weights,
                  "torchvision ResNet-18 weights to start from (a state dict saved by Python, or TorchScript; the "
                  "reference's ImageNet weights). Default: train from scratch (no weights can be downloaded here)")
      ->check(CLI::ExistingFile);
  sub->add_flag("--fresh", o->fresh,
                "Rerun every sweep job (default: jobs of an earlier or interrupted run with the same grid and data are "
                "kept)");
  sub->callback([o] { reproduce::run(*o); });
}

}  // namespace plies::cli
