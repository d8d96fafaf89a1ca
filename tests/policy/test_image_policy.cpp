// The image policies and the trial world's webcam: random-image and
// feedback-image decide as their tactile twins do; each attempt's frames are
// rendered from the grasp the readings came from, seeded per trial and
// attempt; run_cell runs an image method through a small real frame
// classifier (nearest class-mean colour of the sensor crop, fitted on
// simulated frames) on a tiny camera; the truth after the close is what a
// lift would carry (a swept top layer has left the pinch).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include "datasets/camera.hpp"
#include "datasets/frames.hpp"
#include "policy/experiment.hpp"
#include "src/error.hpp"

namespace plies::policy {
namespace {

constexpr int kWidth = 64;  // the tiny camera of these tests: 64 x 48, crop 36

Evidence said(int mode, std::vector<float> proba) {
  Evidence e;
  e.mode = mode;
  e.mean_proba = std::move(proba);
  e.predictions = 21;
  return e;
}

PolicyParams gray_params() {
  const SimConfig cfg = load_sim_config();
  return policy_params_for(cfg, TrialWorldParams{});
}

// A small real classifier: the mean colour over a 6 x 6 grid of the sensor
// crop; the class whose training mean is nearest wins; probabilities are a
// softmax of minus the squared distance over its spread.
class NearestMeanColour final : public FrameClassifier {
 public:
  static constexpr int kGrid = 6;
  NearestMeanColour(std::vector<std::string> classes, std::vector<std::vector<double>> means, int crop, double scale)
      : classes_(std::move(classes)), means_(std::move(means)), crop_(crop), scale_(scale) {}

  static std::vector<double> features(const Image& im, double sx, double sy, int crop) {
    const Image g = crop_resize(im, sx, sy, crop, kGrid);
    return std::vector<double>(g.bgr.begin(), g.bgr.end());
  }

  // Fitted on every labelled frame of `ds`.
  static NearestMeanColour fit(const Dataset& ds) {
    const std::size_t K = ds.num_classes(), D = std::size_t(kGrid * kGrid * 3);
    std::vector<std::vector<double>> sum(K, std::vector<double>(D, 0.0));
    std::vector<std::size_t> n(K, 0);
    std::vector<std::pair<int, std::vector<double>>> all;
    for (std::size_t e = 0; e < ds.num_episodes(); ++e)
      for (int64_t f = ds.frames.episode_offsets[e]; f < ds.frames.episode_offsets[e + 1]; ++f) {
        const int y = ds.reading_label(std::size_t(ds.frames.reading[std::size_t(f)]), e);
        if (y < 0) continue;
        const auto x = features(dataset_frame(ds, std::size_t(f), "test data"), ds.frames.sensor_x,
                                ds.frames.sensor_y, ds.frames.crop);
        for (std::size_t d = 0; d < D; ++d) sum[std::size_t(y)][d] += x[d];
        ++n[std::size_t(y)];
        all.push_back({y, x});
      }
    for (std::size_t k = 0; k < K; ++k)
      for (auto& v : sum[k]) v /= double(std::max<std::size_t>(1, n[k]));
    double spread = 0;  // mean squared distance to the own class mean
    for (const auto& [y, x] : all) spread += sq(x, sum[std::size_t(y)]);
    return NearestMeanColour(ds.classes, sum, ds.frames.crop, std::max(1.0, spread / double(all.size())));
  }

  std::vector<std::string> classes() const override { return classes_; }
  std::string name() const override { return "nearest-mean colour"; }
  void predict_proba(const Image* frames, std::size_t n, double sx, double sy, float* proba) override {
    const std::size_t K = classes_.size();
    for (std::size_t f = 0; f < n; ++f) {
      if (frames[f].width != kWidth) throw Error(name() + ": frame of width " + std::to_string(frames[f].width));
      const auto x = features(frames[f], sx, sy, crop_);
      std::vector<double> d(K);
      for (std::size_t k = 0; k < K; ++k) d[k] = sq(x, means_[k]);
      const double lo = *std::min_element(d.begin(), d.end());
      double z = 0;
      for (std::size_t k = 0; k < K; ++k) z += (d[k] = std::exp(-(d[k] - lo) / scale_));
      for (std::size_t k = 0; k < K; ++k) proba[f * K + k] = float(d[k] / z);
    }
    ++calls;
  }
  int calls = 0;

 private:
  static double sq(const std::vector<double>& a, const std::vector<double>& b) {
    double s = 0;
    for (std::size_t i = 0; i < a.size(); ++i) s += (a[i] - b[i]) * (a[i] - b[i]);
    return s;
  }
  std::vector<std::string> classes_;
  std::vector<std::vector<double>> means_;
  int crop_;
  double scale_;
};

TEST(ImagePolicies, AreTheirTactileTwinsReadingTheCamera) {
  const PolicyParams p = gray_params();
  EXPECT_EQ(policy_names(), (std::vector<std::string>{"fixed-open-loop", "random-image", "random-tactile",
                                                      "feedback-image", "feedback-tactile", "belief-tactile"}));
  EXPECT_EQ(policy_sense("random-image"), Sense::Image);
  EXPECT_EQ(policy_sense("feedback-image"), Sense::Image);
  EXPECT_EQ(policy_sense("feedback-tactile"), Sense::Tactile);
  EXPECT_EQ(policy_sense("fixed-open-loop"), Sense::None);
  EXPECT_THROW(policy_sense("feedback-camera"), UsageError);
  for (const char* name : {"random-image", "feedback-image"}) EXPECT_TRUE(make_policy(name, p)->uses_classifier());
  EXPECT_FALSE(make_policy("fixed-open-loop", p)->uses_classifier());

  // Feedback: the same heights and decisions as feedback-tactile on the same verdicts.
  auto fi = make_policy("feedback-image", p), ft = make_policy("feedback-tactile", p);
  Rng r1(3), r2(3);
  fi->begin(2, r1);
  ft->begin(2, r2);
  EXPECT_EQ(fi->name(), "feedback-image");
  EXPECT_DOUBLE_EQ(fi->next_height_mm(), p.d1_mm + p.start_above_mm);
  const std::vector<Evidence> verdicts = {said(1, {0.1f, 0.6f, 0.2f, 0.1f}), said(1, {0.1f, 0.6f, 0.2f, 0.1f}),
                                          said(3, {0.0f, 0.1f, 0.3f, 0.6f}), said(-1, {}),
                                          said(2, {0.0f, 0.1f, 0.8f, 0.1f})};
  const std::vector<double> heights = {p.d1_mm + 2, p.d1_mm, p.d1_mm - 2, p.d1_mm, p.d1_mm};
  for (std::size_t a = 0; a < verdicts.size(); ++a) {
    const double hi = fi->next_height_mm(), ht = ft->next_height_mm();
    EXPECT_DOUBLE_EQ(hi, heights[a]) << "attempt " << a;  // too few: lower 2 mm; too many: raise; none: again
    EXPECT_DOUBLE_EQ(hi, ht);
    const Decision di = fi->observe(hi, verdicts[a], int(a), 10), dt = ft->observe(ht, verdicts[a], int(a), 10);
    EXPECT_EQ(di, dt);
    EXPECT_EQ(di, a + 1 == verdicts.size() ? Decision::Accept : Decision::Retry) << "attempt " << a;
  }

  // Random: uniform in [d2 - 2, d1 + 2] from its own stream, the same draws as random-tactile's.
  auto ri = make_policy("random-image", p), rt = make_policy("random-tactile", p);
  Rng s1(9), s2(9);
  ri->begin(1, s1);
  rt->begin(1, s2);
  double lo = 1e9, hi = -1e9;
  for (int a = 0; a < 200; ++a) {
    const double h = ri->next_height_mm();
    EXPECT_DOUBLE_EQ(h, rt->next_height_mm());
    lo = std::min(lo, h), hi = std::max(hi, h);
    EXPECT_EQ(ri->observe(h, said(2, {0.f, 0.2f, 0.7f, 0.1f}), a, 1000), Decision::Retry);
  }
  EXPECT_GE(lo, p.d2_mm - 2.0);
  EXPECT_LE(hi, p.d1_mm + 2.0);
  EXPECT_LT(lo, p.d2_mm - 1.5);
  EXPECT_GT(hi, p.d1_mm + 1.5);
  EXPECT_EQ(ri->observe(10, said(1, {0.f, 0.9f, 0.1f, 0.f}), 0, 10), Decision::Accept);
}

TEST(TrialWorldCamera, FramesOfTheHoldAreTheGraspsAndSeededPerTrialAndAttempt) {
  const SimConfig cfg = load_sim_config();
  const TrialWorldParams wp;
  CameraOptions cam;
  cam.width = kWidth;
  auto attempt = [&](SimGripper& w, double h) {
    w.move_to_start();
    w.lower(kStartHeightMm - h);
    w.slide(wp.d_slide_mm);
    w.lift(wp.d_lift_mm);
    w.close();
    return w.frames_of_hold(cam);
  };
  SimGripper a(cfg, wp, "white_towel", 77), b(cfg, wp, "white_towel", 77), c(cfg, wp, "white_towel", 78);
  EXPECT_THROW(a.frames_of_hold(cam), Error);  // nothing held yet
  const RenderedFrames fa = attempt(a, 12.0), fb = attempt(b, 12.0), fc = attempt(c, 12.0);
  // 0.4 s of hold at 400 / 7.5 = 53.3 frames per second: 21 or 22 frames.
  EXPECT_GE(fa.size(), 21u);
  EXPECT_LE(fa.size(), 22u);
  ASSERT_EQ(fa.images.size(), fa.size());
  EXPECT_EQ(fa.images[0].width, kWidth);
  EXPECT_EQ(fa.images[0].height, kWidth * 3 / 4);
  for (std::size_t f = 0; f < fa.size(); ++f) {
    EXPECT_GE(fa.reading[f], a.grasp_signal().grasp_begin);
    EXPECT_LT(fa.reading[f], a.grasp_signal().grasp_end);
  }
  EXPECT_EQ(fa.encoded, fb.encoded);  // the same trial and attempt: the same frames
  EXPECT_NE(fa.encoded, fc.encoded);  // another trial
  // The next attempt at the same height: another grasp, other frames.
  a.open();
  const RenderedFrames fa2 = attempt(a, 12.0);
  EXPECT_NE(fa.encoded, fa2.encoded);
}

TEST(TrialWorldCamera, AfterTheCloseThePinchIsWhatALiftWouldCarry) {
  // Three 4 mm gray layers make a 12 mm stack: the squeeze often sweeps the
  // top fold distally, sometimes past the skin. Then the simulator labels the
  // grasp (and renders it) as two layers held, and so must the world's truth.
  const SimConfig cfg = load_sim_config();
  TrialWorldParams wp;
  wp.position_sd_mm = 0.01;
  wp.push_apart = 0;
  wp.squeeze_mm = 0;
  wp.slip = 0;
  int swept = 0, kept = 0;
  for (uint64_t seed = 1; seed <= 60; ++seed) {
    SimGripper w(cfg, wp, "gray_towel", seed);
    w.move_to_start();
    w.lower(kStartHeightMm - w.stack().bands[3].center());
    w.slide(wp.d_slide_mm);
    ASSERT_EQ(w.pinched(), 3) << "seed " << seed;  // the slide went under three layers
    w.lift(wp.d_lift_mm);
    w.close();
    const EpisodeSignal& s = w.grasp_signal();
    EXPECT_EQ(w.grasp_spec().layers_pinched, 3);
    EXPECT_EQ(w.grasp_spec().stack_layers, wp.stack_layers);
    EXPECT_EQ(w.pinched(), s.layers_held) << "seed " << seed;
    (s.layers_held < 3 ? swept : kept) += 1;
    w.final_lift(kFinalLiftMm);
    EXPECT_EQ(w.pinched(), s.layers_held);  // slip = 0: the lift carries what was held
  }
  EXPECT_GT(swept, 0);  // the rule was exercised ...
  EXPECT_GT(kept, 0);   // ... and is not "always one fewer"
  std::printf("[swept] %d of 60 three-layer grasps held two layers\n", swept);
}

// Trials of an image method with the nearest-mean classifier fitted on
// simulated 64 x 48 frames of the gray towel.
class ImageCells : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    cfg_ = new SimConfig(load_sim_config());
    SimOptions so;
    so.episodes_per_class = 3;
    so.seed = 21;
    so.progress = false;
    so.camera = true;
    so.camera_options.width = kWidth;
    const Dataset ds = simulate_dataset(*cfg_, so);
    ASSERT_FALSE(ds.frames.empty());
    clf_ = new NearestMeanColour(NearestMeanColour::fit(ds));
  }
  static void TearDownTestSuite() {
    delete clf_;
    delete cfg_;
  }
  static CellSensors sensors() {
    CellSensors s;
    s.image = [] { return std::make_unique<NearestMeanColour>(*clf_); };
    s.camera.width = kWidth;
    return s;
  }
  static CellResult cell(const std::string& method, int trials, int threads, const CellSensors& s = sensors()) {
    CellSpec spec;
    spec.method = method;
    spec.layers = 1;
    spec.trials = trials;
    spec.seed = 4;
    spec.threads = threads;
    spec.progress = false;
    const TrialWorldParams wp;
    return run_cell(spec, s, *cfg_, wp, policy_params_for(*cfg_, wp));
  }
  static SimConfig* cfg_;
  static NearestMeanColour* clf_;
};
SimConfig* ImageCells::cfg_ = nullptr;
NearestMeanColour* ImageCells::clf_ = nullptr;

TEST_F(ImageCells, FeedbackImageRunsTheClassifierOnEveryAttemptsFrames) {
  const CellResult a = cell("feedback-image", 6, 2), b = cell("feedback-image", 6, 1);
  EXPECT_EQ(a.sense, Sense::Image);
  EXPECT_TRUE(a.uses_classifier);
  std::size_t attempts = 0;
  for (std::size_t i = 0; i < a.trials.size(); ++i) {
    attempts += a.trials[i].attempts.size();
    ASSERT_EQ(a.trials[i].attempts.size(), b.trials[i].attempts.size()) << "trial " << i;  // any thread count
    EXPECT_EQ(a.trials[i].outcome, b.trials[i].outcome);
    for (std::size_t j = 0; j < a.trials[i].attempts.size(); ++j) {
      EXPECT_EQ(a.trials[i].attempts[j].vote, b.trials[i].attempts[j].vote);
      EXPECT_GE(a.trials[i].attempts[j].vote, 0);  // every hold had frames, every frame a verdict
    }
  }
  EXPECT_EQ(a.frames.attempts, attempts);
  EXPECT_GE(a.frames.frames, 21 * attempts);
  EXPECT_LE(a.frames.frames, 22 * attempts);
  EXPECT_GT(a.frames.classify_ms_per_frame(), 0.0);  // measured inside the loop
  EXPECT_GT(a.frames.render_ms_per_frame(), 0.0);
  EXPECT_EQ(a.successes + a.prediction_failures + a.grasp_failures, 6);
  EXPECT_EQ(a.camera_width, kWidth);
  EXPECT_EQ(a.image_classifier, "nearest-mean colour");
  const auto j = nlohmann::json::parse(cell_json(a, false));
  EXPECT_EQ(j["sense"], "image");
  EXPECT_EQ(j["image"]["frames"], a.frames.frames);
  EXPECT_GT(j["image"]["classify_ms_per_frame"].get<double>(), 0.0);

  // Paired with every other method: trial i's first grasp has the same tip
  // error (actual - asked) whatever the method asked for.
  const CellResult f = cell("fixed-open-loop", 6, 2);
  for (std::size_t i = 0; i < a.trials.size(); ++i) {
    const auto &x = a.trials[i].attempts[0], &y = f.trials[i].attempts[0];
    EXPECT_NEAR(x.actual_mm - x.height_mm, y.actual_mm - y.height_mm, 1e-9) << "trial " << i;
  }
  const CellResult r = cell("random-image", 4, 2);
  EXPECT_EQ(r.spec.method, "random-image");
  EXPECT_GT(r.frames.frames, 0u);
}

TEST_F(ImageCells, AnImageMethodWithoutItsClassifierIsAUsageError) {
  CellSensors none;
  none.camera.width = kWidth;
  try {
    cell("feedback-image", 2, 1, none);
    FAIL() << "no UsageError";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("needs an image classifier"), std::string::npos) << e.what();
  }
  EXPECT_THROW(cell("feedback-tactile", 2, 1, sensors()), UsageError);  // no tactile model
  CellSpec rt;
  rt.method = "random-image";
  rt.trials = 1;
  rt.realtime = true;
  rt.progress = false;
  const TrialWorldParams wp;
  EXPECT_THROW(run_cell(rt, sensors(), *cfg_, wp, policy_params_for(*cfg_, wp)), UsageError);
  // A camera the classifier was not made for: its error, naming it, from the worker.
  CellSensors wide = sensors();
  wide.camera.width = 96;
  try {
    cell("feedback-image", 2, 2, wide);
    FAIL() << "no Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("nearest-mean colour: frame of width 96"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace plies::policy
