// The grasp-policy module: the capture geometry, each policy's decisions on
// scripted classifier outputs, the reference work's failure taxonomy, the
// trial world, determinism by seed, the realtime loop and `plies trials`
// (`plies reproduce`: tests/reproduce).
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "../cli/cli_test_util.hpp"
#include "infer/classical.hpp"
#include "policy/experiment.hpp"
#include "src/error.hpp"
#include "src/splits.hpp"
#include "train/cv.hpp"

namespace plies::policy {
namespace {

Evidence said(int mode, std::vector<float> proba) {
  Evidence e;
  e.mode = mode;
  e.mean_proba = std::move(proba);
  e.predictions = 160;
  return e;
}

// Evidence of a confident classifier that says `k` (of classes 0..3).
Evidence confident(int k, float p = 0.94f) {
  std::vector<float> pr(4, (1.0f - p) / 3.0f);
  pr[std::size_t(k)] = p;
  return said(k, pr);
}

PolicyParams gray_params() {
  const SimConfig cfg = load_sim_config();
  return policy_params_for(cfg, TrialWorldParams{});
}

TEST(StackModel, BandsOfAUniformStack) {
  // 4 layers of 4 mm on the table: gaps at 12, 8, 4; folds capture the lower half.
  const auto b = capture_bands_uniform(4, 4.0, 0.0, 0.5);
  ASSERT_EQ(b.size(), 5u);
  EXPECT_DOUBLE_EQ(b[0].lo, 14.0);
  EXPECT_TRUE(std::isinf(b[0].hi));
  EXPECT_DOUBLE_EQ(b[1].lo, 10.0);
  EXPECT_DOUBLE_EQ(b[1].hi, 14.0);
  EXPECT_DOUBLE_EQ(b[2].lo, 6.0);
  EXPECT_DOUBLE_EQ(b[2].hi, 10.0);
  EXPECT_TRUE(std::isinf(b[4].lo));
  EXPECT_DOUBLE_EQ(b[4].hi, 2.0);
  EXPECT_DOUBLE_EQ(b[1].center(), 12.0);
  // Unequal layers, a raised base, a fold that captures less.
  const auto c = capture_bands({3.0, 5.0, 4.0}, 1.0, 0.25);
  EXPECT_DOUBLE_EQ(c[1].lo, 10.0 - 0.75 * 5.0);  // gap 1 at 1 + 4 + 5 = 10
  EXPECT_DOUBLE_EQ(c[1].hi, 10.0 + 0.25 * 3.0);
  std::vector<double> p(b.size());
  pinch_probabilities(b, 12.0, 0.8, p.data());
  double sum = 0;
  for (double x : p) sum += x;
  EXPECT_NEAR(sum, 1.0, 1e-12);
  EXPECT_GT(p[1], 0.98);
  pinch_probabilities(b, 10.0, 0.8, p.data());  // on the boundary: an even split
  EXPECT_NEAR(p[1], p[2], 1e-9);
}

TEST(Policies, TunedHeightsAreTheTrainingStacksBandCentres) {
  const PolicyParams p = gray_params();  // gray towel, 4 mm, 4 layers
  EXPECT_DOUBLE_EQ(p.d1_mm, 12.0);
  EXPECT_DOUBLE_EQ(p.d2_mm, 8.0);
}

TEST(Policies, FixedOpenLoopGraspsOnceAtTheTunedHeight) {
  const PolicyParams p = gray_params();
  auto pol = make_policy("fixed-open-loop", p);
  Rng rng(1);
  EXPECT_FALSE(pol->uses_classifier());
  pol->begin(1, rng);
  EXPECT_DOUBLE_EQ(pol->next_height_mm(), p.d1_mm);
  EXPECT_EQ(pol->observe(p.d1_mm, confident(3), 0, 10), Decision::Accept);  // no feedback: whatever it "feels"
  pol->begin(2, rng);
  EXPECT_DOUBLE_EQ(pol->next_height_mm(), p.d2_mm);
}

TEST(Policies, RandomTactileSamplesTheReferenceRangeUntilTheModeAgrees) {
  const PolicyParams p = gray_params();
  auto pol = make_policy("random-tactile", p);
  Rng rng(7);
  pol->begin(2, rng);
  std::vector<double> hs;
  for (int i = 0; i < 200; ++i) {
    const double h = pol->next_height_mm();
    EXPECT_GE(h, p.d2_mm - 2.0);
    EXPECT_LE(h, p.d1_mm + 2.0);
    hs.push_back(h);
  }
  EXPECT_NE(hs[0], hs[1]);
  EXPECT_EQ(pol->observe(9, confident(1), 0, 10), Decision::Retry);
  EXPECT_EQ(pol->observe(9, confident(3), 1, 10), Decision::Retry);
  EXPECT_EQ(pol->observe(9, confident(2), 2, 10), Decision::Accept);
  // The same stream gives the same heights.
  Rng a(3), b(3);
  auto p1 = make_policy("random-tactile", p), p2 = make_policy("random-tactile", p);
  p1->begin(1, a);
  p2->begin(1, b);
  for (int i = 0; i < 5; ++i) EXPECT_DOUBLE_EQ(p1->next_height_mm(), p2->next_height_mm());
}

TEST(Policies, FeedbackTactileStartsAboveD1AndStepsTwoMillimetres) {
  const PolicyParams p = gray_params();
  auto pol = make_policy("feedback-tactile", p);
  Rng rng(1);
  pol->begin(2, rng);
  double h = pol->next_height_mm();
  EXPECT_DOUBLE_EQ(h, p.d1_mm + 2.0);
  EXPECT_EQ(pol->observe(h, confident(0), 0, 10), Decision::Retry);  // too few: lower
  EXPECT_DOUBLE_EQ(pol->next_height_mm(), h - 2.0);
  EXPECT_EQ(pol->observe(h - 2, confident(1), 1, 10), Decision::Retry);  // still too few
  EXPECT_DOUBLE_EQ(pol->next_height_mm(), h - 4.0);
  EXPECT_EQ(pol->observe(h - 4, confident(3), 2, 10), Decision::Retry);  // too many: raise
  EXPECT_DOUBLE_EQ(pol->next_height_mm(), h - 2.0);
  EXPECT_EQ(pol->observe(h - 2, Evidence{}, 3, 10), Decision::Retry);  // no valid prediction: same height
  EXPECT_DOUBLE_EQ(pol->next_height_mm(), h - 2.0);
  EXPECT_EQ(pol->observe(h - 2, confident(2), 4, 10), Decision::Accept);
}

TEST(Policies, BeliefTactileMovesAwayFromWhatItFeltAndAcceptsOnConfidence) {
  const PolicyParams p = gray_params();
  auto pol = make_policy("belief-tactile", p);
  Rng rng(1);
  pol->begin(1, rng);
  const double h0 = pol->next_height_mm();
  EXPECT_GT(h0, p.d2_mm);
  EXPECT_LT(h0, p.d1_mm + 6.0);
  // "Too many layers": the next grasp is higher.
  EXPECT_EQ(pol->observe(h0, confident(2), 0, 10), Decision::Retry);
  const double h1 = pol->next_height_mm();
  EXPECT_GT(h1, h0 + 1.0);
  // "Nothing": the next grasp is lower than that.
  EXPECT_EQ(pol->observe(h1, confident(0), 1, 10), Decision::Retry);
  const double h2 = pol->next_height_mm();
  EXPECT_LT(h2, h1 - 0.5);
  EXPECT_NE(h2, h0);
  // A confident "1 layer" between them is accepted.
  EXPECT_EQ(pol->observe(h2, confident(1, 0.97f), 2, 10), Decision::Accept);

  // It reads probabilities, not only the mode: the same mode with a split
  // vote is not enough at first ...
  pol->begin(1, rng);
  const double g0 = pol->next_height_mm();
  EXPECT_EQ(pol->observe(g0, said(1, {0.02f, 0.40f, 0.38f, 0.20f}), 0, 10), Decision::Retry);
  // ... but at the last allowed attempt it accepts a likely target (failing is certain otherwise).
  pol->begin(1, rng);
  EXPECT_EQ(pol->observe(g0, said(1, {0.02f, 0.40f, 0.38f, 0.20f}), 9, 10), Decision::Accept);
}

TEST(Policies, UnknownMethodIsAUsageError) {
  EXPECT_THROW(make_policy("random-camera", PolicyParams{}), UsageError);
  PolicyParams bad;
  bad.step_mm = 0;
  EXPECT_THROW(make_policy("feedback-tactile", bad), UsageError);
}

AttemptRecord att(int pinched, int vote) {
  AttemptRecord a;
  a.pinched = pinched;
  a.vote = vote;
  return a;
}

TEST(Outcome, TheReferenceWorksFailureTaxonomy) {
  TrialResult r;
  r.target = 2;
  // Accepted, held 2 through the lift.
  r.attempts = {att(1, 1), att(2, 2)};
  r.accepted = true;
  r.held_after_lift = 2;
  classify_outcome(r, true);
  EXPECT_EQ(r.outcome, Outcome::Success);
  // The classifier said 2 when the tips held 1 and ended the trial: a prediction failure.
  r.attempts = {att(1, 2)};
  r.held_after_lift = 1;
  classify_outcome(r, true);
  EXPECT_EQ(r.outcome, Outcome::PredictionFailure);
  // Held 2, accepted, one slipped in the lift: a grasp failure.
  r.attempts = {att(2, 2)};
  r.held_after_lift = 1;
  r.slipped = true;
  classify_outcome(r, true);
  EXPECT_EQ(r.outcome, Outcome::GraspFailure);
  // Reached T although attempt 3 held the target: the classifier kept it going (prediction failure).
  r.accepted = false;
  r.slipped = false;
  r.held_after_lift = 0;
  r.attempts.assign(10, att(1, 1));
  r.attempts[3] = att(2, 3);
  classify_outcome(r, true);
  EXPECT_EQ(r.outcome, Outcome::PredictionFailure);
  // Reached T never holding 2: a grasp failure.
  r.attempts.assign(10, att(3, 3));
  classify_outcome(r, true);
  EXPECT_EQ(r.outcome, Outcome::GraspFailure);
  // Fixed-open-loop (no classifier): a wrong grasp is a grasp failure, never a prediction failure.
  r.attempts = {att(1, 1)};
  r.accepted = true;
  r.held_after_lift = 1;
  classify_outcome(r, false);
  EXPECT_EQ(r.outcome, Outcome::GraspFailure);
}

TEST(TrialWorld, PinchesWhatTheGeometrySaysAndStreamsTheHold) {
  const SimConfig cfg = load_sim_config();
  TrialWorldParams wp;
  wp.position_sd_mm = 0.01;
  wp.push_apart = 0;
  wp.squeeze_mm = 0;
  wp.slip = 0;
  SimGripper w(cfg, wp, "gray_towel", 42);
  ASSERT_EQ(w.stack().thickness_mm.size(), 4u);
  EXPECT_LE(std::abs(w.stack().base_mm), 0.75);
  for (int k = 0; k <= 3; ++k) {
    const double h = w.stack().bands[std::size_t(k)].center();
    w.move_to_start();
    w.lower(kStartHeightMm - h);
    w.slide(wp.d_slide_mm);
    w.lift(wp.d_lift_mm);
    w.close();
    EXPECT_EQ(w.pinched(), k) << "height " << h;
    std::vector<float> r(w.channels());
    int n = 0;
    while (w.next_reading(r.data())) {
      ++n;
      for (float v : r) ASSERT_TRUE(std::isfinite(v));
    }
    EXPECT_EQ(n, 160);  // 0.4 s at 400 Hz
    w.final_lift(kFinalLiftMm);
    EXPECT_EQ(w.pinched(), k);  // slip = 0
  }
  // A squeeze closes the 2-layer band's edges: near its edge the tip ends a gap away.
  wp.squeeze_mm = 1.5;
  SimGripper s(cfg, wp, "gray_towel", 42);
  const Band b2 = s.stack().bands[2];
  s.move_to_start();
  s.lower(kStartHeightMm - (b2.hi - 0.3));
  s.slide(wp.d_slide_mm);
  EXPECT_EQ(s.pinched(), 1);
  EXPECT_THROW(apply_world_overrides(wp, "position_sd_mm=-1"), UsageError);
  EXPECT_THROW(apply_world_overrides(wp, "nonsense=1"), UsageError);
  EXPECT_THROW(apply_world_overrides(wp, "slip"), UsageError);
  EXPECT_THROW(apply_world_overrides(wp, "sweep_tau_s=-0.1"), UsageError);
  apply_world_overrides(wp, "slip=0.05,stack_layers=5,sweep_tau_s=0.15");
  EXPECT_DOUBLE_EQ(wp.slip, 0.05);
  EXPECT_EQ(wp.stack_layers, 5);
  EXPECT_DOUBLE_EQ(wp.sweep_tau_s, 0.15);
}

TEST(World, PolicyParameterOverrides) {
  // A key given twice kept only its last value.
  TrialWorldParams wp;
  try {
    apply_world_overrides(wp, "slip=0.05,slip=0.5");
    ADD_FAILURE() << "a key given twice was taken";
  } catch (const UsageError& e) {
    EXPECT_STREQ(e.what(), "--world: slip is given twice; give each parameter once");
  }
  PolicyParams p;
  try {
    apply_policy_overrides(p, "step_mm=1.5,step_mm=2");
    ADD_FAILURE() << "a key given twice was taken";
  } catch (const UsageError& e) {
    EXPECT_STREQ(e.what(), "--policy: step_mm is given twice; give each parameter once");
  }
  EXPECT_NO_THROW(check_policy_params(p));  // the defaults are valid
  apply_policy_overrides(p, "step_mm=1.5,stack_layers=5,accept_posterior=0.9");
  EXPECT_DOUBLE_EQ(p.step_mm, 1.5);
  EXPECT_EQ(p.stack_layers, 5);
  EXPECT_DOUBLE_EQ(p.accept_posterior, 0.9);
  const PolicyParams before = p;
  for (const char* bad : {"stepmm=1", "step_mm", "step_mm=0", "step_mm=abc", "stack_layers=4.5",
                          "thickness_step_mm=1e-6", "accept_posterior=1.5", "height_lo_mm=40,height_hi_mm=30"}) {
    try {
      apply_policy_overrides(p, bad);
      ADD_FAILURE() << bad << " was accepted";
    } catch (const UsageError& e) {
      const std::string what = e.what();
      EXPECT_TRUE(what.rfind("--policy: ", 0) == 0 || what.rfind("policy: ", 0) == 0) << what;
    }
    EXPECT_DOUBLE_EQ(p.step_mm, before.step_mm) << bad;  // unchanged by a refused override
    EXPECT_DOUBLE_EQ(p.height_lo_mm, before.height_lo_mm) << bad;
  }
}

TEST(Metrics, WilsonInterval) {
  const Interval a = wilson_interval(8, 10);
  EXPECT_NEAR(a.lo, 0.4902, 1e-4);
  EXPECT_NEAR(a.hi, 0.9433, 1e-4);
  const Interval z = wilson_interval(0, 100);
  EXPECT_DOUBLE_EQ(z.lo, 0.0);
  EXPECT_NEAR(z.hi, 0.0370, 1e-4);
}

// A kNN trained on a small simulated gray-towel set, saved and loaded as the engine would.
class TrialCells : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    cfg_ = new SimConfig(load_sim_config());
    SimOptions so;
    so.episodes_per_class = 5;
    so.seed = 11;
    so.progress = false;
    const Dataset ds = simulate_dataset(*cfg_, so);
    std::vector<std::size_t> all(ds.num_episodes());
    for (std::size_t e = 0; e < all.size(); ++e) all[e] = e;
    path_ = new std::string((std::filesystem::temp_directory_path() /
                             ("plies_policy_knn_" + std::to_string(::getpid()) + ".plies"))
                                .string());
    save_classical_model(fit_classical_model(ds, all, "knn:k=10,weights=distance", 1), *path_);
    model_ = new std::shared_ptr<const EngineModel>(EngineModel::load(*path_));
  }
  static void TearDownTestSuite() {
    std::filesystem::remove(*path_);
    delete model_;
    delete path_;
    delete cfg_;
  }
  static CellResult cell(const std::string& method, int layers, int trials, uint64_t seed, int threads,
                         bool realtime = false) {
    CellSpec s;
    s.method = method;
    s.layers = layers;
    s.trials = trials;
    s.seed = seed;
    s.threads = threads;
    s.realtime = realtime;
    s.progress = false;
    TrialWorldParams wp;
    return run_cell(s, *model_, *cfg_, wp, policy_params_for(*cfg_, wp));
  }
  static SimConfig* cfg_;
  static std::string* path_;
  static std::shared_ptr<const EngineModel>* model_;
};
SimConfig* TrialCells::cfg_ = nullptr;
std::string* TrialCells::path_ = nullptr;
std::shared_ptr<const EngineModel>* TrialCells::model_ = nullptr;

TEST_F(TrialCells, TheSameSeedGivesTheSameTrialsForAnyThreadCount) {
  const CellResult a = cell("belief-tactile", 2, 12, 5, 1), b = cell("belief-tactile", 2, 12, 5, 2);
  const CellResult c = cell("belief-tactile", 2, 12, 6, 2);
  ASSERT_EQ(a.trials.size(), 12u);
  bool differs = false;
  for (std::size_t i = 0; i < a.trials.size(); ++i) {
    ASSERT_EQ(a.trials[i].attempts.size(), b.trials[i].attempts.size()) << "trial " << i;
    EXPECT_EQ(a.trials[i].outcome, b.trials[i].outcome);
    for (std::size_t j = 0; j < a.trials[i].attempts.size(); ++j) {
      EXPECT_DOUBLE_EQ(a.trials[i].attempts[j].actual_mm, b.trials[i].attempts[j].actual_mm);
      EXPECT_EQ(a.trials[i].attempts[j].vote, b.trials[i].attempts[j].vote);
    }
    differs |= a.trials[i].attempts[0].actual_mm != c.trials[i].attempts[0].actual_mm;
  }
  EXPECT_TRUE(differs);  // another seed, other worlds
  EXPECT_EQ(a.successes + a.prediction_failures + a.grasp_failures, 12);
  EXPECT_GE(a.rate(), a.ci_lo);
  EXPECT_LE(a.rate(), a.ci_hi);
}

TEST_F(TrialCells, MethodsMeetTheSameWorlds) {
  // Trial i's stack depends on (seed, cloth, layers, i), not on the method.
  EXPECT_EQ(trial_world_seed(1, "gray_towel", 1, 3), trial_world_seed(1, "gray_towel", 1, 3));
  EXPECT_NE(trial_world_seed(1, "gray_towel", 1, 3), trial_world_seed(1, "white_towel", 1, 3));
  EXPECT_NE(trial_world_seed(1, "gray_towel", 1, 3), trial_world_seed(1, "gray_towel", 2, 3));
  const CellResult f = cell("fixed-open-loop", 1, 20, 1, 2);
  for (const auto& t : f.trials) {
    EXPECT_EQ(t.attempts.size(), 1u);
    EXPECT_NE(t.outcome, Outcome::PredictionFailure);
  }
  const CellResult fb = cell("feedback-tactile", 1, 20, 1, 2);
  EXPECT_GE(fb.successes, 14);  // the training cloth, one layer: feedback mostly succeeds
  for (const auto& t : fb.trials) EXPECT_LE(t.attempts.size(), 10u);
}

TEST_F(TrialCells, RealtimePacesEveryReadingAndCountsThem) {
  const CellResult r = cell("fixed-open-loop", 1, 2, 1, 1, true);
  EXPECT_EQ(r.loop.stats.ticks, 2u * 160u);
  EXPECT_EQ(r.loop.stats.compute.count(), 320u);
  EXPECT_GT(r.wall_s, 2 * 0.4 * 0.9);  // 160 readings at 400 Hz per attempt
}

TEST_F(TrialCells, BadCellsAreUsageErrors) {
  EXPECT_THROW(cell("feedback-tactile", 0, 5, 1, 1), UsageError);
  EXPECT_THROW(cell("feedback-tactile", 4, 5, 1, 1), UsageError);
  EXPECT_THROW(cell("feedback-tactile", 1, 0, 1, 1), UsageError);
  EXPECT_THROW(cell("nope", 1, 5, 1, 1), UsageError);
}

TEST_F(TrialCells, PliesTrialsPrintsTheRowAndWritesJson) {
  using plies::test::run;
  const auto dir = plies::test::fresh_dir("trials");
  const std::string json = (dir / "cell.json").string();
  const auto ok = run(plies::test::plies_bin() + " trials --method feedback-tactile --layers 1 --cloth white_towel" +
                      " --trials 8 --model " + *path_ + " --json " + json);
  ASSERT_EQ(ok.exit_code, 0) << ok.output;
  EXPECT_NE(ok.output.find("| white_towel | feedback-tactile | "), std::string::npos) << ok.output;
  EXPECT_NE(ok.output.find("SIMULATED"), std::string::npos);
  EXPECT_NE(ok.output.find("reference (physical, 10 trials): 8/10"), std::string::npos) << ok.output;
  std::ifstream f(json);
  const auto j = nlohmann::json::parse(f);
  EXPECT_EQ(j["trials"], 8);
  EXPECT_EQ(j["trial_log"].size(), 8u);
  EXPECT_EQ(j["data"], "simulated");
  EXPECT_EQ(int(j["successes"]) + int(j["prediction_failures"]) + int(j["grasp_failures"]), 8);

  const auto bad_method = run(plies::test::plies_bin() + " trials --method random-camera --layers 1 --model " + *path_);
  EXPECT_EQ(bad_method.exit_code, 2) << bad_method.output;
  EXPECT_NE(bad_method.output.find("unknown method 'random-camera'"), std::string::npos);
  // An image method without an image model: exit 2 naming the option, in the plies binary (no LibTorch).
  const auto no_image = run(plies::test::plies_bin() + " trials --method feedback-image --layers 1 --model " + *path_);
  EXPECT_EQ(no_image.exit_code, 2) << no_image.output;
  EXPECT_NE(no_image.output.find("give --image-model"), std::string::npos) << no_image.output;
  const auto bad_world = run(plies::test::plies_bin() + " trials --method feedback-tactile --layers 1 --model " +
                             *path_ + " --world slipp=0.1");
  EXPECT_EQ(bad_world.exit_code, 2);
  EXPECT_NE(bad_world.output.find("unknown parameter 'slipp'"), std::string::npos);
  const auto bad_policy = run(plies::test::plies_bin() + " trials --method feedback-tactile --layers 1 --model " +
                              *path_ + " --policy step_mm=-1");
  EXPECT_EQ(bad_policy.exit_code, 2) << bad_policy.output;
  EXPECT_NE(bad_policy.output.find("step_mm must be in (0, 20] mm"), std::string::npos) << bad_policy.output;
  // --policy reaches the policy: feedback-tactile's step changes the heights it tries.
  const std::string trials = " trials --method feedback-tactile --layers 1 --trials 4 --threads 1 --log --model " + *path_;
  const auto plain = run(plies::test::plies_bin() + trials);
  const auto stepped = run(plies::test::plies_bin() + trials + " --policy step_mm=0.7");
  ASSERT_EQ(stepped.exit_code, 0) << stepped.output;
  EXPECT_NE(stepped.output.find("policy: step_mm=0.7"), std::string::npos);
  const auto heights = [](const std::string& out) {
    std::string h;
    for (std::size_t at = out.find("heights"); at != std::string::npos; at = out.find("heights", at + 1))
      h += out.substr(at, out.find('\n', at) - at) + "\n";
    return h;
  };
  EXPECT_FALSE(heights(plain.output).empty()) << plain.output;
  EXPECT_NE(heights(plain.output), heights(stepped.output));
  const std::string missing_json = (dir / "never.json").string();
  const auto no_model = run(plies::test::plies_bin() + " trials --method feedback-tactile --layers 1 --model " +
                            (dir / "absent.plies").string() + " --json " + missing_json);
  EXPECT_EQ(no_model.exit_code, 1) << no_model.output;
  EXPECT_FALSE(std::filesystem::exists(missing_json));
}

}  // namespace
}  // namespace plies::policy
