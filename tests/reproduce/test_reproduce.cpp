// The reproduce library: the paired test and the verdicts on cells whose
// outcomes are set by hand (so every answer, yes, no, partly, not answered,
// is reached), the trial tables beside the reference's cells, the interval
// plots; and `plies reproduce --quick` end to end on a tiny webcam.
#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "../cli/cli_test_util.hpp"
#include "reproduce/pipeline.hpp"
#include "reproduce/report.hpp"
#include "src/error.hpp"

namespace plies::reproduce {
namespace {

// A cell of `n` trials whose trial i succeeded when i < successes (paired
// cells therefore share their first successes).
policy::CellResult cell(const std::string& cloth, const std::string& method, int layers, int successes, int n = 100,
                        int offset = 0) {
  policy::CellResult r;
  r.spec.cloth = cloth;
  r.spec.method = method;
  r.spec.layers = layers;
  r.spec.trials = n;
  r.sense = method == "fixed-open-loop" ? policy::Sense::None
            : method.find("image") != std::string::npos ? policy::Sense::Image
                                                         : policy::Sense::Tactile;
  r.uses_classifier = r.sense != policy::Sense::None;
  r.trials.resize(std::size_t(n));
  for (int i = 0; i < n; ++i) {
    const bool ok = (i + offset) % n < successes;
    r.trials[std::size_t(i)].outcome = ok ? policy::Outcome::Success : policy::Outcome::PredictionFailure;
    r.trials[std::size_t(i)].attempts.resize(2);
    r.successes += ok;
    r.prediction_failures += !ok;
  }
  r.attempts_mean = 2;
  const Interval w = wilson_interval(r.successes, n);
  r.ci_lo = w.lo;
  r.ci_hi = w.hi;
  return r;
}

// Tables of feedback-tactile and feedback-image on every cloth: `t[c][l]`
// and `i[c][l]` successes (c: cloth 0..2, l: 1 or 2 layers -> 0, 1).
std::vector<TrialTable> tables(const int t[3][2], const int im[3][2]) {
  std::vector<TrialTable> out;
  for (int l = 0; l < 2; ++l) {
    TrialTable tab;
    tab.layers = l + 1;
    for (int c = 0; c < 3; ++c) {
      tab.cells.push_back(cell(reproduce_cloths()[std::size_t(c)], "feedback-tactile", l + 1, t[c][l]));
      if (im[c][l] >= 0) tab.cells.push_back(cell(reproduce_cloths()[std::size_t(c)], "feedback-image", l + 1, im[c][l]));
    }
    out.push_back(std::move(tab));
  }
  return out;
}

TEST(ReproduceReport, ExactMcNemar) {
  EXPECT_DOUBLE_EQ(mcnemar_p(0, 0), 1.0);
  EXPECT_DOUBLE_EQ(mcnemar_p(0, 5), 2.0 / 32.0);   // both tails of binomial(5, 1/2) at 0
  EXPECT_DOUBLE_EQ(mcnemar_p(6, 0), 2.0 / 64.0);
  EXPECT_NEAR(mcnemar_p(2, 8), 2.0 * (1 + 10 + 45) / 1024.0, 1e-12);
  EXPECT_DOUBLE_EQ(mcnemar_p(4, 4), 1.0);  // capped at 1
  const PairedComparison c = compare_cells(cell("white_towel", "a", 1, 80), cell("white_towel", "b", 1, 30));
  EXPECT_EQ(c.only_a, 50);
  EXPECT_EQ(c.only_b, 0);
  EXPECT_TRUE(c.paired);
  EXPECT_TRUE(c.a_above);
  EXPECT_FALSE(c.b_above);
  EXPECT_LT(c.p, 1e-10);
  // Not the same trials: no pairing, p = 1.
  EXPECT_FALSE(compare_cells(cell("w", "a", 1, 8, 10), cell("w", "b", 1, 3, 12)).paired);
}

TEST(ReproduceReport, TheImageVerdictSaysYesNoOrPartlyPlainly) {
  const int tactile[3][2] = {{95, 80}, {85, 60}, {80, 40}};
  {
    const int image[3][2] = {{97, 85}, {30, 5}, {20, 2}};
    const Verdict v = image_verdict(tables(tactile, image));
    EXPECT_EQ(v.json["answer"], "yes") << v.markdown;
    EXPECT_NE(v.markdown.find("**Does tactile feedback generalise to the unseen cloths better than images?** **Yes**"),
              std::string::npos)
        << v.markdown;
    EXPECT_NE(v.markdown.find("- **white_towel, 1 layer**: feedback-tactile 85/100"), std::string::npos) << v.markdown;
    EXPECT_NE(v.markdown.find("From gray_towel: tactile 0.95 -> 0.85, images 0.97 -> 0.30."), std::string::npos)
        << v.markdown;
    EXPECT_NE(v.markdown.find("tactile-only successes 55, image-only 0"), std::string::npos) << v.markdown;
    ASSERT_EQ(v.json["cells"].size(), 4u);
    EXPECT_EQ(v.json["cells"][0]["better"], "tactile");
    EXPECT_NEAR(v.json["cells"][0]["drop_from_training_cloth"]["image"].get<double>(), 0.67, 1e-12);
  }
  {
    const int image[3][2] = {{97, 85}, {85, 60}, {82, 40}};  // the same or within chance
    const Verdict v = image_verdict(tables(tactile, image));
    EXPECT_EQ(v.json["answer"], "no") << v.markdown;
    EXPECT_NE(v.markdown.find("**No** (SIMULATED trials): in none of the 4 unseen cells"), std::string::npos)
        << v.markdown;
    EXPECT_NE(v.markdown.find("They succeed equally often: **no difference**."), std::string::npos) << v.markdown;
    EXPECT_NE(v.markdown.find("Images succeed more often, but **not by more than chance**"), std::string::npos)
        << v.markdown;
  }
  {
    const int image[3][2] = {{97, 85}, {30, 60}, {80, 70}};  // tactile wins one, images one
    const Verdict v = image_verdict(tables(tactile, image));
    EXPECT_EQ(v.json["answer"], "partly") << v.markdown;
    EXPECT_NE(v.markdown.find("**Partly** (SIMULATED trials): tactile is better in 1 of 4 unseen cells "
                              "(white_towel, 1 layer), images in patterned_cloth, 2 layers; no difference beyond "
                              "chance in patterned_cloth, 1 layer and white_towel, 2 layers."),
              std::string::npos)
        << v.markdown;
    EXPECT_EQ(v.json["cells"][3]["better"], "image");
  }
  {
    const int image[3][2] = {{-1, -1}, {-1, -1}, {-1, -1}};  // --skip-images
    const Verdict v = image_verdict(tables(tactile, image));
    EXPECT_EQ(v.json["answer"], "not answered");
    EXPECT_NE(v.markdown.find("feedback-image was not run; no comparison."), std::string::npos) << v.markdown;
  }
}

TEST(ReproduceReport, BeliefVerdictKeepsItsWords) {
  std::vector<TrialTable> t(2);
  t[0].layers = 1;
  t[1].layers = 2;
  t[1].cells = {cell("white_towel", "belief-tactile", 2, 90), cell("white_towel", "feedback-tactile", 2, 40),
                cell("patterned_cloth", "belief-tactile", 2, 50), cell("patterned_cloth", "feedback-tactile", 2, 45)};
  const Verdict v = belief_verdict(t);
  EXPECT_NE(v.markdown.find("Only on white_towel; on patterned_cloth it does not."), std::string::npos) << v.markdown;
  EXPECT_NE(v.markdown.find("Belief-tactile is better by a margin **outside** the 95 % intervals"), std::string::npos);
  EXPECT_NE(v.markdown.find("belief-only successes 5, feedback-only 0, exact McNemar p = 0.062."), std::string::npos)
      << v.markdown;
  ASSERT_EQ(v.json.size(), 2u);
  EXPECT_EQ(v.json[0]["intervals_separate"], true);
  EXPECT_EQ(v.json[1]["mcnemar"]["belief_only"], 5);
}

TEST(ReproduceReport, TrialTablesSitBesideTheReferenceAndSayWhatWasNotRun) {
  TrialTable t;
  t.layers = 1;
  t.cells = {cell("gray_towel", "fixed-open-loop", 1, 7, 10), cell("white_towel", "feedback-tactile", 1, 9, 10)};
  const std::vector<std::string> methods = {"fixed-open-loop", "feedback-tactile"};
  const std::string md = trial_table_markdown(t, methods, "--skip-images: no webcam, no image classifier");
  EXPECT_NE(md.find("| gray_towel | fixed-open-loop | 7/10 (0.40-0.89) | - | 0/10 | 1 (fixed) | 6/10 (0.31-0.83) | - "
                    "| 4/10 | 1 (fixed) |"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("| white_towel | feedback-tactile | 9/10 (0.60-0.98) | 1/10 | 0/10 | 2.0 +- 0.0 | 8/10"),
            std::string::npos)
      << md;
  EXPECT_NE(md.find("Reference rows not run here (--skip-images: no webcam, no image classifier):"), std::string::npos);
  EXPECT_NE(md.find("| patterned_cloth | feedback-image | 2/10 (0.06-0.51) | 8/10 | 0/10 | 5.1 +- 4.3 |"),
            std::string::npos)
      << md;
  EXPECT_EQ(md.find("plies simulates no camera"), std::string::npos);
  // Every reference method run: no such section.
  const std::vector<std::string> all = {"fixed-open-loop", "random-image", "random-tactile", "feedback-image",
                                        "feedback-tactile"};
  EXPECT_EQ(trial_table_markdown(t, all).find("not run here"), std::string::npos);

  const plot::Panel ours = interval_panel(t, all, false), ref = interval_panel(t, all, true);
  ASSERT_EQ(ours.series.size(), all.size() + 1);  // + the 0 / 100 % lines
  EXPECT_EQ(ours.series[1].name, "random-image (not in plies)");
  EXPECT_EQ(ours.series[0].name, "fixed-open-loop");
  EXPECT_EQ(ours.series[0].x.size(), 6u);  // one cloth: the interval and the tick
  EXPECT_EQ(ref.series[1].name, "random-image");  // the reference ran it on gray_towel
  EXPECT_EQ(ref.series[3].x.size(), 3u * 6u);      // feedback-image on all three cloths
  EXPECT_NE(ours.title.find("10 SIMULATED trials per cell"), std::string::npos);
}

TEST(ReproduceOptions, BadValuesAreUsageErrors) {
  Options o;
  o.out = "/tmp/x";
  EXPECT_NO_THROW(check_options(o));
  Options bad = o;
  bad.camera_width = 16;
  EXPECT_THROW(check_options(bad), UsageError);
  bad = o;
  bad.skip_images = true;
  bad.image_epochs = 3;
  EXPECT_THROW(check_options(bad), UsageError);
  bad = o;
  bad.trials = 0;
  EXPECT_THROW(check_options(bad), UsageError);
  o.quick = true;
  EXPECT_EQ(o.camera_width_used(), kQuickCameraWidth);
  EXPECT_EQ(o.image_epochs_used(), kQuickImageEpochs);
  o.quick = false;
  EXPECT_EQ(o.camera_width_used(), 640);
  EXPECT_EQ(o.image_epochs_used(), 30);
  o.camera_width = 64;
  EXPECT_NE(o.command().find("--camera-width 64"), std::string::npos);
}

// The whole pipeline, small: a 32-pixel webcam, one ResNet-18 epoch, 2 trials per cell.
TEST(PliesReproduce, SmallRunWritesTheReportAndLeavesNoStaging) {
  using plies::test::run;
  namespace fs = std::filesystem;
  const auto dir = plies::test::fresh_dir("reproduce");
  const std::string out = (dir / "r").string();
  // LibTorch's OpenMP threads spin while they wait: on a 2-core machine
  // running other tests beside this one that made the ResNet-18 epoch 3-4
  // times slower (measured: 29 s against 8 s); passive waiting gives the cores back.
  const auto r = run("OMP_WAIT_POLICY=passive " + plies::test::plies_bin() +
                     " reproduce --quick --skip-sweeps --trials 2 --camera-width 32 --image-epochs 1 -q -o " + out);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("[5/7] images: resnet18 on "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("[7/7] report"), std::string::npos) << r.output;
  for (const char* f : {"report.md", "trials.json", "summary.json", "models/knn.plies", "models/resnet18.plies",
                        "data/gray_towel.h5", "data/white_towel.h5", "data/patterned_cloth.h5", "figures/confusion.png",
                        "figures/confusion_resnet18_white_towel.png", "figures/success_1layer.png",
                        "figures/success_2layer.png", "table3.1/cv.json"})
    EXPECT_TRUE(fs::exists(fs::path(out) / f)) << f;
  EXPECT_FALSE(fs::exists(fs::path(out) / ".work"));
  EXPECT_FALSE(fs::exists(fs::path(out) / "models" / "resnet18.checkpoint"));
  std::ifstream rep(fs::path(out) / "report.md");
  const std::string md((std::istreambuf_iterator<char>(rep)), std::istreambuf_iterator<char>());
  EXPECT_NE(md.find("SIMULATED"), std::string::npos);
  EXPECT_NE(md.find("Table 3.1"), std::string::npos);
  EXPECT_NE(md.find("### Table 3.3: 2 layers"), std::string::npos);
  for (const char* row : {"| patterned_cloth | belief-tactile | ", "| white_towel | feedback-image | ",
                          "| gray_towel | random-image | "})
    EXPECT_NE(md.find(row), std::string::npos) << row;
  EXPECT_NE(md.find("webcam 32 x 24"), std::string::npos);
  EXPECT_NE(md.find("**Does tactile feedback generalise to the unseen cloths better than images?**"), std::string::npos);
  EXPECT_EQ(md.find("plies simulates no camera"), std::string::npos);
  EXPECT_NE(md.find("Skipped"), std::string::npos);  // the sweeps, and it says so
  std::ifstream tj(fs::path(out) / "trials.json");
  const auto j = nlohmann::json::parse(tj);
  EXPECT_EQ(j["cells"].size(), 2u * 3u * 6u);  // 1 and 2 layers x 3 cloths x 6 methods
  EXPECT_EQ(j["cells"][0]["trials"], 2);
  EXPECT_EQ(j["image_model"], "models/resnet18.plies");
  std::ifstream sj(fs::path(out) / "summary.json");
  const auto s = nlohmann::json::parse(sj);
  EXPECT_TRUE(s["tactile_vs_image_unseen"]["answer"].is_string());
  EXPECT_GT(s["image_classifier_in_the_loop"]["frames"].get<int>(), 0);
  EXPECT_EQ(s["image_baseline"]["camera_width"], 32);

  // The image model it wrote runs in `plies trials` (handed to plies-torch,
  // which has LibTorch), on the camera it was trained on.
  const auto t = run("OMP_WAIT_POLICY=passive " + plies::test::plies_bin() +
                     " trials --method random-image --layers 2 --cloth patterned_cloth --trials 2 --image-model " + out +
                     "/models/resnet18.plies");
  ASSERT_EQ(t.exit_code, 0) << t.output;
  EXPECT_NE(t.output.find("| patterned_cloth | random-image | "), std::string::npos) << t.output;
  EXPECT_NE(t.output.find("(32 x 24 webcam)"), std::string::npos) << t.output;
  const auto wrong = run(plies::test::plies_bin() + " trials --method feedback-image --layers 1 --image-model " + out +
                         "/models/knn.plies");
  EXPECT_EQ(wrong.exit_code, 1) << wrong.output;
  EXPECT_NE(wrong.output.find("expected resnet18"), std::string::npos) << wrong.output;

  // Bad use: exit 2 with the reason, nothing written.
  const std::string file = (dir / "a_file").string();
  std::ofstream(file) << "x";
  const auto bad = run(plies::test::plies_bin() + " reproduce --quick -o " + file);
  EXPECT_EQ(bad.exit_code, 2) << bad.output;
  EXPECT_NE(bad.output.find("not a folder"), std::string::npos) << bad.output;
  const auto zero = run(plies::test::plies_bin() + " reproduce --trials 0 -o " + (dir / "z").string());
  EXPECT_EQ(zero.exit_code, 2);
  const auto narrow = run(plies::test::plies_bin() + " reproduce --camera-width 8 -o " + (dir / "z").string());
  EXPECT_EQ(narrow.exit_code, 2) << narrow.output;
  EXPECT_NE(narrow.output.find("--camera-width"), std::string::npos) << narrow.output;
  EXPECT_FALSE(fs::exists(dir / "z"));
}

}  // namespace
}  // namespace plies::reproduce
