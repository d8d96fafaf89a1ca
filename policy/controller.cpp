#include "policy/controller.hpp"

#include <algorithm>
#include <array>
#include <atomic>
#include <cctype>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <set>

#include "src/error.hpp"

namespace plies::policy {

std::vector<int> class_layers(const std::vector<std::string>& classes, const std::string& model) {
  std::vector<int> layers;
  std::set<int> seen;
  for (const auto& c : classes) {
    std::size_t i = 0;
    while (i < c.size() && std::isspace(static_cast<unsigned char>(c[i]))) ++i;
    std::size_t j = i;
    while (j < c.size() && std::isdigit(static_cast<unsigned char>(c[j]))) ++j;
    if (j == i || j - i > 2)
      throw Error(model + ": class '" + c + "' does not start with a layer count (a grasp-policy model needs classes like \"0 layers\" .. \"3 layers\")");
    const int k = std::atoi(c.substr(i, j - i).c_str());
    if (!seen.insert(k).second) throw Error(model + ": two classes mean " + std::to_string(k) + " layers");
    layers.push_back(k);
  }
  if (layers.empty()) throw Error(model + ": no classes");
  return layers;
}

Evidence run_attempt(Gripper& g, double height_mm, const TrialWorldParams& wp, Engine& eng, Vote& vote,
                     const std::vector<int>& layers_of_class, LoopRecorder& rec) {
  if (g.channels() != eng.channels() || g.channels() > 64)
    throw Error("the model expects " + std::to_string(eng.channels()) + " channels per reading, the sensor gives " +
                std::to_string(g.channels()));
  g.move_to_start();
  g.lower(kStartHeightMm - height_mm);
  g.slide(wp.d_slide_mm);
  g.lift(wp.d_lift_mm);
  g.close();
  eng.reset();  // the classifier starts at the close
  vote.reset();
  std::array<float, 64> r{};
  Prediction p;
  if (!rec.realtime) {
    while (g.next_reading(r.data())) {
      eng.push(r.data(), p);
      vote.add(p);
    }
  } else {
    // One reading per 400 Hz tick on absolute deadlines. The reading is
    // fetched one tick ahead so that every tick does a real push.
    bool have = g.next_reading(r.data());
    std::atomic<bool> stop{!have};
    std::array<float, 64> next{};
    const LoopStats st = run_periodic(
        g.rate_hz(), ~uint64_t(0),
        [&](uint64_t) {
          eng.push(r.data(), p);
          vote.add(p);
          if (g.next_reading(next.data())) r = next;
          else stop = true;
        },
        &stop, rec.spin_ns);
    rec.stats.merge(st);
  }
  return evidence_of(vote, layers_of_class);
}

Evidence evidence_of(const Vote& vote, const std::vector<int>& layers_of_class) {
  int max_layer = 0;
  for (int l : layers_of_class) max_layer = std::max(max_layer, l);
  Evidence ev;
  ev.predictions = vote.size();
  ev.mean_proba.assign(std::size_t(max_layer) + 1, 0.0f);
  if (vote.size() > 0) {
    std::array<float, kMaxClasses> mp{};
    vote.mean_proba(mp.data());
    for (std::size_t c = 0; c < layers_of_class.size(); ++c) ev.mean_proba[std::size_t(layers_of_class[c])] = mp[c];
    ev.mode = layers_of_class[std::size_t(vote.mode())];
  }
  return ev;
}

Evidence run_image_attempt(SimGripper& g, double height_mm, const TrialWorldParams& wp, FrameClassifier& clf,
                           const CameraOptions& cam, Vote& vote, const std::vector<int>& layers_of_class,
                           FrameStats& stats) {
  using Clock = std::chrono::steady_clock;
  const std::size_t K = layers_of_class.size();
  if (vote.classes() != K)
    throw Error(clf.name() + ": the vote has " + std::to_string(vote.classes()) + " classes, the classifier " +
                std::to_string(K));
  g.move_to_start();
  g.lower(kStartHeightMm - height_mm);
  g.slide(wp.d_slide_mm);
  g.lift(wp.d_lift_mm);
  g.close();
  vote.reset();  // the classifier's verdict starts at the close, like the engine's
  const auto t0 = Clock::now();
  const RenderedFrames fr = g.frames_of_hold(cam);
  const auto t1 = Clock::now();
  std::vector<float> proba(fr.images.size() * K);
  if (!fr.images.empty()) clf.predict_proba(fr.images.data(), fr.images.size(), cam.sensor_x(), cam.sensor_y(), proba.data());
  const auto t2 = Clock::now();
  for (std::size_t f = 0; f < fr.images.size(); ++f) {
    const float* p = &proba[f * K];
    std::size_t best = 0;
    for (std::size_t k = 0; k < K; ++k) {
      if (!std::isfinite(p[k]))
        throw Error(clf.name() + ": a non-finite probability for frame " + std::to_string(f) + " of a hold");
      if (p[k] > p[best]) best = k;  // first max: ties to the smallest class, as the engine's argmax
    }
    vote.add(int(best), p);
  }
  stats.frames += fr.images.size();
  stats.attempts += 1;
  stats.render_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(t1 - t0).count();
  stats.classify_ns += std::chrono::duration_cast<std::chrono::nanoseconds>(t2 - t1).count();
  return evidence_of(vote, layers_of_class);
}

const char* outcome_name(Outcome o) {
  switch (o) {
    case Outcome::Success: return "success";
    case Outcome::PredictionFailure: return "prediction failure";
    case Outcome::GraspFailure: return "grasp failure";
  }
  return "?";
}

void classify_outcome(TrialResult& r, bool uses_classifier) {
  const int T = int(r.attempts.size());
  auto s = [](int k) { return std::to_string(k) + (k == 1 ? " layer" : " layers"); };
  if (r.accepted && T > 0) {
    const AttemptRecord& last = r.attempts.back();
    if (last.pinched != r.target) {
      r.outcome = uses_classifier ? Outcome::PredictionFailure : Outcome::GraspFailure;
      r.why = uses_classifier ? "ended at attempt " + std::to_string(T) + ": the classifier said " + s(last.vote) +
                                 ", the tips held " + s(last.pinched)
                           : "the one grasp held " + s(last.pinched);
    } else if (r.held_after_lift != r.target) {
      r.outcome = Outcome::GraspFailure;
      r.why = "held " + s(r.target) + ", " + s(r.target - r.held_after_lift) + " slipped out in the final lift";
    } else {
      r.outcome = Outcome::Success;
      r.why = "held " + s(r.target) + " through the final lift after " + std::to_string(T) + " attempt" +
              (T == 1 ? "" : "s");
    }
    return;
  }
  int held_target = 0;
  for (const auto& a : r.attempts) held_target += a.pinched == r.target;
  if (held_target > 0 && uses_classifier) {
    r.outcome = Outcome::PredictionFailure;
    r.why = "reached T = " + std::to_string(T) + ": " + std::to_string(held_target) + " attempt" +
            (held_target == 1 ? "" : "s") + " held " + s(r.target) + " but the classifier disagreed";
  } else {
    r.outcome = Outcome::GraspFailure;
    r.why = "reached T = " + std::to_string(T) + " without ever holding " + s(r.target);
  }
}

TrialResult run_trial(Policy& pol, SimGripper& world, const TrialWorldParams& wp, Engine& eng, Vote& vote,
                      const std::vector<int>& layers_of_class, int target, const TrialOptions& opt, Rng& policy_rng,
                      LoopRecorder& rec) {
  const AttemptFn attempt = [&](SimGripper& w, double h) {
    return run_attempt(w, h, wp, eng, vote, layers_of_class, rec);
  };
  return run_trial(pol, world, attempt, target, opt, policy_rng);
}

TrialResult run_trial(Policy& pol, SimGripper& world, const AttemptFn& attempt, int target, const TrialOptions& opt,
                      Rng& policy_rng) {
  if (opt.max_attempts < 1) throw UsageError("--max-attempts must be >= 1");
  TrialResult r;
  r.target = target;
  pol.begin(target, policy_rng);
  for (int a = 0; a < opt.max_attempts; ++a) {
    const double h = pol.next_height_mm();
    const Evidence ev = attempt(world, h);
    AttemptRecord rec_a;
    rec_a.height_mm = h;
    rec_a.actual_mm = world.tip_height_mm();
    rec_a.pinched = world.pinched();
    rec_a.vote = ev.mode;
    rec_a.p_target = std::size_t(target) < ev.mean_proba.size() ? ev.mean_proba[std::size_t(target)] : 0.0f;
    r.attempts.push_back(rec_a);
    if (pol.observe(h, ev, a, opt.max_attempts) == Decision::Accept) {
      world.final_lift(kFinalLiftMm);
      r.accepted = true;
      r.slipped = world.slipped();
      r.held_after_lift = world.pinched();
      break;
    }
    world.open();
  }
  classify_outcome(r, pol.uses_classifier());
  return r;
}

}  // namespace plies::policy
