#include "policy/experiment.hpp"

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <exception>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "infer/latency_json.hpp"
#include "infer/vote.hpp"
#include "src/error.hpp"
#include "src/metrics.hpp"
#include "src/progress.hpp"

namespace plies::policy {

uint64_t trial_world_seed(uint64_t seed, const std::string& cloth, int layers, int trial) {
  return derive_seed(derive_seed(derive_seed(seed, fnv1a(cloth)), uint64_t(layers)), uint64_t(trial));
}

PolicyParams policy_params_for(const SimConfig& cfg, const TrialWorldParams& wp) {
  PolicyParams p;
  p.d1_mm = tuned_height_mm(cfg, wp, 1);
  p.d2_mm = tuned_height_mm(cfg, wp, 2);
  p.stack_layers = wp.stack_layers;
  p.training_thickness_mm = cfg.cloth(wp.training_cloth).layer_thickness_mm;
  return p;
}

CellResult run_cell(const CellSpec& spec, std::shared_ptr<const EngineModel> model, const SimConfig& cfg,
                    const TrialWorldParams& wp, const PolicyParams& pp) {
  CellSensors sensors;
  sensors.tactile = std::move(model);
  return run_cell(spec, sensors, cfg, wp, pp);
}

CellResult run_cell(const CellSpec& spec, const CellSensors& sensors, const SimConfig& cfg, const TrialWorldParams& wp,
                    const PolicyParams& pp) {
  if (spec.trials < 1) throw UsageError("--trials must be >= 1");
  if (spec.layers < 1 || spec.layers >= wp.stack_layers)
    throw UsageError("--layers must be 1.." + std::to_string(wp.stack_layers - 1) + " (the stack has " +
                     std::to_string(wp.stack_layers) + ")");
  if (spec.trial.vote < 1) throw UsageError("--vote must be >= 1");
  if (spec.spin_us < 0 || spec.spin_us * 1e-6 * wp.rate_hz >= 1)
    throw UsageError("--spin-us: must be >= 0 and below the period");
  check_params(wp);
  cfg.cloth(spec.cloth);
  const Sense sense = make_policy(spec.method, pp)->sense();  // unknown method: UsageError before any work
  const bool images = sense == Sense::Image;
  if (images && !sensors.image)
    throw UsageError("--method " + spec.method +
                     " reads the webcam: it needs an image classifier (plies trials --image-model FILE, a resnet18 "
                     "model from plies train --model resnet18 on data simulated with --camera)");
  if (images && spec.realtime)
    throw UsageError("--realtime paces the tactile readings at 400 Hz; " + spec.method +
                     " classifies the webcam's frames and runs in simulation time (leave out --realtime)");
  if (!images && !sensors.tactile && sense != Sense::None)
    throw UsageError("--method " + spec.method + " reads the ReSkin: it needs a tactile model (--model FILE)");
  if (images) check_camera_options(sensors.camera, wp.rate_hz);
  std::vector<int> layers_of_class;
  if (sensors.tactile) {
    layers_of_class = class_layers(sensors.tactile->classes, sensors.tactile->path);
    if (sensors.tactile->channels.size() != std::size_t(kSimChannels))
      throw Error(sensors.tactile->path + ": the model expects " + std::to_string(sensors.tactile->channels.size()) +
                  " channels, the simulated ReSkin gives " + std::to_string(kSimChannels));
  }

  CellResult res;
  res.spec = spec;
  res.sense = sense;
  res.uses_classifier = sense != Sense::None;
  res.loop.realtime = spec.realtime;
  res.trials.resize(std::size_t(spec.trials));
  if (images) res.camera_width = sensors.camera.width;
  const auto t0 = std::chrono::steady_clock::now();
  unsigned T = spec.realtime ? 1u
                             : (spec.threads > 0 ? unsigned(spec.threads) : std::max(1u, std::thread::hardware_concurrency()));
  T = std::min<unsigned>(T, unsigned(spec.trials));
  // Frames of one hold: the vote holds them all (a hold of hold_s at the
  // camera's rate, with room for the phase and rounding).
  const std::size_t frames_per_hold =
      std::size_t(std::ceil(wp.hold_s * sensors.camera.frame_rate(wp.rate_hz))) + 2;
  std::unique_ptr<Progress> bar;
  if (spec.progress)
    bar = std::make_unique<Progress>(spec.method + " " + spec.cloth + " " + std::to_string(spec.layers) + "L",
                                     std::size_t(spec.trials), "trials");
  std::atomic<int> next{0};
  std::exception_ptr err;
  std::mutex mu;
  std::vector<LoopRecorder> recs(T);
  std::vector<FrameStats> fstats(T);
  std::vector<std::string> clf_names(T);
  auto work = [&](unsigned w) {
    try {
      auto pol = make_policy(spec.method, pp);
      std::unique_ptr<Engine> eng;
      std::unique_ptr<Vote> vote;
      std::unique_ptr<FrameClassifier> clf;
      std::vector<int> image_layers;
      AttemptFn attempt;
      recs[w].realtime = spec.realtime;
      recs[w].spin_ns = int64_t(spec.spin_us * 1e3);
      if (images) {
        clf = sensors.image();
        if (!clf) throw Error("the image classifier factory made no classifier");
        clf_names[w] = clf->name();
        image_layers = class_layers(clf->classes(), clf->name());
        vote = std::make_unique<Vote>(frames_per_hold, image_layers.size());
        attempt = [&](SimGripper& world, double h) {
          return run_image_attempt(world, h, wp, *clf, sensors.camera, *vote, image_layers, fstats[w]);
        };
      } else if (sensors.tactile) {
        eng = std::make_unique<Engine>(sensors.tactile);
        vote = std::make_unique<Vote>(std::size_t(spec.trial.vote), eng->classes());
        attempt = [&](SimGripper& world, double h) {
          return run_attempt(world, h, wp, *eng, *vote, layers_of_class, recs[w]);
        };
      } else {
        // Open loop without a model: the motions and the close, no classifier.
        attempt = [&](SimGripper& world, double h) {
          world.move_to_start();
          world.lower(kStartHeightMm - h);
          world.slide(wp.d_slide_mm);
          world.lift(wp.d_lift_mm);
          world.close();
          return Evidence{};
        };
      }
      for (int i; (i = next.fetch_add(1)) < spec.trials;) {
        const uint64_t ws = trial_world_seed(spec.seed, spec.cloth, spec.layers, i);
        SimGripper world(cfg, wp, spec.cloth, ws);
        Rng prng(derive_seed(ws, fnv1a(spec.method)));
        res.trials[std::size_t(i)] = run_trial(*pol, world, attempt, spec.layers, spec.trial, prng);
        if (bar) bar->advance();
      }
    } catch (...) {
      std::lock_guard lk(mu);
      if (!err) err = std::current_exception();
      next = spec.trials;
    }
  };
  std::vector<std::thread> pool;
  for (unsigned w = 1; w < T; ++w) pool.emplace_back(work, w);
  work(0);
  for (auto& th : pool) th.join();
  if (err) std::rethrow_exception(err);
  if (bar) bar->finish();
  for (const auto& r : recs) res.loop.stats.merge(r.stats);
  for (const auto& f : fstats) res.frames.merge(f);
  res.image_classifier = clf_names[0];

  std::vector<double> attempts;
  for (const auto& t : res.trials) {
    res.successes += t.outcome == Outcome::Success;
    res.prediction_failures += t.outcome == Outcome::PredictionFailure;
    res.grasp_failures += t.outcome == Outcome::GraspFailure;
    attempts.push_back(double(t.attempts.size()));
  }
  const MeanStd ms = mean_std(attempts);
  res.attempts_mean = ms.mean;
  res.attempts_std = ms.std;
  const Interval ci = wilson_interval(res.successes, spec.trials);
  res.ci_lo = ci.lo;
  res.ci_hi = ci.hi;
  res.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return res;
}

std::string cell_markdown_row(const CellResult& r, const std::string& more_columns) {
  const bool tactile = r.uses_classifier;
  const int n = r.spec.trials;
  char buf[512];
  std::string pred = tactile ? std::to_string(r.prediction_failures) + "/" + std::to_string(n) : "-";
  char att[64];
  if (tactile) std::snprintf(att, sizeof att, "%.1f +- %.1f", r.attempts_mean, r.attempts_std);
  else std::snprintf(att, sizeof att, "1 (fixed)");
  std::snprintf(buf, sizeof buf, "| %s | %s | %d/%d (%.2f-%.2f) | %s | %d/%d | %s |", r.spec.cloth.c_str(),
                r.spec.method.c_str(), r.successes, n, r.ci_lo, r.ci_hi, pred.c_str(), r.grasp_failures, n, att);
  return more_columns.empty() ? std::string(buf) : std::string(buf) + " " + more_columns + " |";
}

std::string cell_json(const CellResult& r, bool with_trials) {
  nlohmann::json j = {{"method", r.spec.method},
                      {"cloth", r.spec.cloth},
                      {"layers", r.spec.layers},
                      {"trials", r.spec.trials},
                      {"seed", r.spec.seed},
                      {"max_attempts", r.spec.trial.max_attempts},
                      {"vote", r.spec.trial.vote},
                      {"successes", r.successes},
                      {"success_rate", r.rate()},
                      {"success_ci95_wilson", {r.ci_lo, r.ci_hi}},
                      {"prediction_failures", r.prediction_failures},
                      {"grasp_failures", r.grasp_failures},
                      {"attempts_mean", r.attempts_mean},
                      {"attempts_std", r.attempts_std},
                      {"sense", sense_name(r.sense)},
                      {"wall_s", r.wall_s},
                      {"data", "simulated"}};
  if (r.sense == Sense::Image)
    j["image"] = {{"classifier", r.image_classifier},
                  {"camera_width", r.camera_width},
                  {"frames", r.frames.frames},
                  {"attempts", r.frames.attempts},
                  {"classify_ms_per_frame", r.frames.classify_ms_per_frame()},
                  {"render_ms_per_frame", r.frames.render_ms_per_frame()}};
  if (r.spec.realtime) {
    const auto& s = r.loop.stats;
    j["realtime"] = {{"readings", s.ticks},
                     {"deadline_misses", s.misses},
                     {"miss_events", s.miss_events},
                     {"compute", latency_json(s.compute)},
                     {"response", latency_json(s.response)}};
  }
  if (with_trials) {
    nlohmann::json ts = nlohmann::json::array();
    for (const auto& t : r.trials) {
      nlohmann::json at = nlohmann::json::array();
      for (const auto& a : t.attempts)
        at.push_back({{"height_mm", a.height_mm},
                      {"actual_mm", a.actual_mm},
                      {"pinched", a.pinched},
                      {"vote", a.vote},
                      {"p_target", a.p_target}});
      ts.push_back({{"outcome", outcome_name(t.outcome)},
                    {"why", t.why},
                    {"accepted", t.accepted},
                    {"slipped", t.slipped},
                    {"attempts", at}});
    }
    j["trial_log"] = ts;
  }
  return j.dump(2);
}

}  // namespace plies::policy
