// plies trials --method NAME --layers 1|2 --cloth NAME --trials N --model FILE [--seed S] [--json FILE] [--realtime]:
// one cell of the reference work's Tables 3.2 / 3.3 in the simulated
// cloth-stack world (policy/), through the real-time engine, or for an image
// method (--image-model FILE) through the ResNet-18 on the world's webcam.
//
// Compiled into both binaries: `plies` (no LibTorch) runs the tactile
// methods itself and hands any command line with --image-model to
// plies-torch (cli/main.cpp), which runs the image classifier.
#include <cstdio>
#include <memory>

#include "cli/commands.hpp"
#include "datasets/simulator.hpp"
#include "policy/experiment.hpp"
#include "policy/reference_tables.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#if PLIES_CLI_WITH_TORCH
#include "reproduce/image_classifier.hpp"
#include "train/image_trainer.hpp"
#endif

namespace plies::cli {

void add_trials(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "trials",
      "Run grasp trials of one method in the simulated cloth-stack world and print the reference work's Table 3.2\n"
      "(1 layer) / 3.3 (2 layers) row: success rate with its 95% Wilson interval, prediction failures, grasp\n"
      "failures, attempts mean +- std. Each attempt streams the grasp's ReSkin readings through the engine\n"
      "(reset at the close) and votes over them. Trial i is the same stack for every method (paired).\n"
      "The world and every parameter: docs/policy.md. Results are on SIMULATED data.\n"
      "Methods: fixed-open-loop, random-image, random-tactile, feedback-image, feedback-tactile (the reference\n"
      "work's), belief-tactile (plies'). The image methods render each attempt's webcam frames (the camera of\n"
      "plies simulate --camera, at the model's frame size) and vote over the ResNet-18's per-frame predictions;\n"
      "they need --image-model, the tactile ones --model.\n"
      "Examples:\n"
      "  plies trials --method feedback-tactile --layers 1 --cloth gray_towel --trials 100 --model knn.plies\n"
      "  plies trials --method feedback-image --layers 1 --cloth white_towel --trials 100 --image-model resnet18.plies\n"
      "  plies trials --method belief-tactile --layers 2 --cloth white_towel --trials 100 --model knn.plies --json cell.json\n"
      "  plies trials --method feedback-tactile --layers 2 --cloth patterned_cloth --trials 10 --model knn.plies --realtime");
  auto spec = std::make_shared<policy::CellSpec>();
  auto model = std::make_shared<std::string>();
  auto image_model = std::make_shared<std::string>();
  auto json = std::make_shared<std::string>();
  auto cloths = std::make_shared<std::string>(default_cloths_path());
  auto log = std::make_shared<bool>(false);
  auto world = std::make_shared<std::string>();
  auto policy_set = std::make_shared<std::string>();
  sub->add_option("--method", spec->method,
                  "fixed-open-loop | random-image | random-tactile | feedback-image | feedback-tactile | belief-tactile")
      ->required();
  sub->add_option("--layers", spec->layers, "Target layers to grasp (1 or 2; up to stack layers - 1)")->required();
  sub->add_option("--cloth", spec->cloth, "Cloth of the stack (a cloths.json entry: gray_towel is the training cloth)")
      ->capture_default_str();
  sub->add_option("--trials", spec->trials, "Trials")->capture_default_str();
  sub->add_option("--model", *model,
                  "Tactile model, a native model file (plies train / plies export --format native): the tactile methods");
  sub->add_option("--image-model", *image_model,
                  "Image model (plies train --model resnet18 on data simulated with --camera): the image methods");
  sub->add_option("--seed", spec->seed, "Seed of the worlds (the same seed gives the same trials)")->capture_default_str()->check(whole_number(0));
  sub->add_option("--max-attempts", spec->trial.max_attempts, "T: attempts per trial")->capture_default_str();
  sub->add_option("--vote", spec->trial.vote, "Predictions the mode is taken over")->capture_default_str();
  sub->add_option("--threads", spec->threads, "Trials in parallel (0 = all cores; --realtime: 1)")
      ->capture_default_str()
      ->check(thread_count());
  sub->add_flag("--realtime", spec->realtime,
                "Pace the readings at 400 Hz on absolute deadlines and report latency and deadline misses");
  sub->add_option("--spin-us", spec->spin_us,
                  "--realtime: busy-wait this many us before each release (hides the kernel's wake-up latency)")
      ->capture_default_str()->check(finite_number(0));
  sub->add_option("--cloths", *cloths,
                  "Cloth table (JSON, docs/simulator.md); default: the one built into plies (datasets/cloths.json)");
  sub->add_option("--world", *world,
                  "Trial-world parameters to change, key=value,... (docs/policy.md), e.g. position_sd_mm=0.8,slip=0.05");
  sub->add_option("--policy", *policy_set,
                  "Policy parameters to change, key=value,... (docs/policy.md), e.g. step_mm=1.5,accept_posterior=0.9");
  sub->add_option("--json", *json, "Write the cell (and every trial's attempts) as JSON to FILE")->check(json_file());
  sub->add_flag("--log", *log, "Print one line per trial: outcome and heights");
  sub->callback([=] {
    check_outputs_spare_inputs({{"--json", *json}}, {*model, *image_model, *cloths});
    const SimConfig cfg = load_sim_config(*cloths);
    policy::TrialWorldParams wp;
    policy::apply_world_overrides(wp, *world);
    policy::PolicyParams pp = policy::policy_params_for(cfg, wp);
    policy::apply_policy_overrides(pp, *policy_set);
    const policy::Sense sense = policy::policy_sense(spec->method);
    if (sense == policy::Sense::Image && image_model->empty())
      throw UsageError("--method " + spec->method + " reads the webcam: give --image-model FILE (a resnet18 model)");
    if (sense == policy::Sense::Tactile && model->empty())
      throw UsageError("--method " + spec->method + " reads the ReSkin: give --model FILE (a native tactile model)");
    if (sense != policy::Sense::Image && !image_model->empty())
      throw UsageError("--image-model: " + spec->method + " does not read the webcam (an image method does: "
                       "random-image, feedback-image)");
    policy::CellSensors sensors;
    if (!model->empty()) sensors.tactile = EngineModel::load(*model);
    if (!image_model->empty()) {
#if PLIES_CLI_WITH_TORCH
      auto im = std::make_shared<const ImageModel>(load_image_model(*image_model));
      sensors.camera = reproduce::camera_for(*im, *image_model);
      sensors.image = reproduce::resnet_classifier_factory(im, *image_model);
#else
      // cli/main.cpp hands every --image-model command line to plies-torch.
      throw UsageError("--image-model: this plies binary runs no image classifier; run plies-torch trials ...");
#endif
    }
    const policy::CellResult r = policy::run_cell(*spec, sensors, cfg, wp, pp);
    if (*log)
      for (std::size_t i = 0; i < r.trials.size(); ++i) {
        const auto& t = r.trials[i];
        std::printf("trial %3zu  %-18s  heights", i, policy::outcome_name(t.outcome));
        for (const auto& a : t.attempts) std::printf(" %.1f(%d:%d)", a.height_mm, a.pinched, a.vote);
        std::printf("  %s\n", t.why.c_str());
      }
    const std::string& used = sense == policy::Sense::Image ? *image_model : *model;
    std::printf("%d-layer grasps, %s, model %s, seed %llu, T = %d  [SIMULATED]\n", spec->layers, spec->cloth.c_str(),
                used.empty() ? "(none)" : used.c_str(), (unsigned long long)spec->seed, spec->trial.max_attempts);
    if (!world->empty()) std::printf("world: %s\n", world->c_str());
    if (!policy_set->empty()) std::printf("policy: %s\n", policy_set->c_str());
    std::printf("| cloth | method | success (95%% CI) | prediction failure | grasp failure | attempts |\n");
    std::printf("|---|---|---|---|---|---|\n%s\n", policy::cell_markdown_row(r).c_str());
    if (const auto* ref = policy::reference_cell(spec->cloth, spec->method, spec->layers)) {
      std::printf("reference (physical, 10 trials): %d/10 success, ", ref->successes);
      if (ref->prediction_failures >= 0) std::printf("%d/10 prediction failures, ", ref->prediction_failures);
      std::printf("%d/10 grasp failures, attempts ", ref->grasp_failures);
      if (ref->attempts_std >= 0) std::printf("%.1f +- %.1f\n", ref->attempts_mean, ref->attempts_std);
      else std::printf("1 (fixed)\n");
    }
    if (spec->realtime) {
      const auto& s = r.loop.stats;
      std::printf("400 Hz loop: %llu readings, %llu deadline misses (%llu events); push p50 %.1f us, p99 %.1f us, "
                  "p99.9 %.1f us, max %.1f us; response p99 %.1f us, max %.1f us\n",
                  (unsigned long long)s.ticks, (unsigned long long)s.misses, (unsigned long long)s.miss_events,
                  double(s.compute.percentile(0.5)) / 1e3, double(s.compute.percentile(0.99)) / 1e3,
                  double(s.compute.percentile(0.999)) / 1e3, double(s.compute.max()) / 1e3,
                  double(s.response.percentile(0.99)) / 1e3, double(s.response.max()) / 1e3);
    }
    if (sense == policy::Sense::Image)
      std::printf("image classifier in the loop: %llu frames of %llu attempts (%d x %d webcam), %.2f ms per frame "
                  "(a hold's frames in one batch, 1 thread per worker); rendering %.2f ms per frame\n",
                  (unsigned long long)r.frames.frames, (unsigned long long)r.frames.attempts, r.camera_width,
                  r.camera_width * 3 / 4, r.frames.classify_ms_per_frame(), r.frames.render_ms_per_frame());
    std::printf("%d trials in %.1f s\n", spec->trials, r.wall_s);
    if (!json->empty()) {
      write_text_atomic(*json, policy::cell_json(r, true) + "\n");
      std::printf("wrote %s\n", json->c_str());
    }
  });
}

}  // namespace plies::cli
