// The CV runner: no reading of a test episode reaches training, unlabelled
// readings take no part, results do not depend on the thread count, and the
// fit/evaluate helpers behave as `plies train` / `plies evaluate` need.
#include <gtest/gtest.h>

#include <algorithm>

#include "src/error.hpp"
#include "src/rng.hpp"
#include "train/cv.hpp"

using namespace plies;

namespace {

// Every episode sits at its own point (plus tiny noise) with a random label:
// a 1-NN scores ~1.0 only if test episodes leak into training, ~chance if not.
Dataset leaky_if_wrong(std::size_t episodes, uint64_t seed) {
  Dataset ds;
  ds.classes = {"a", "b", "c"};
  ds.channels = {"x", "y", "z"};
  ds.rate_hz = 100;
  Rng rng(seed);
  for (std::size_t e = 0; e < episodes; ++e) {
    const int32_t label = int32_t(e % 3);
    const double cx = rng.normal() * 10, cy = rng.normal() * 10, cz = rng.normal() * 10;
    std::vector<float> rows;
    std::vector<int32_t> rl;
    for (int i = 0; i < 40; ++i) {
      rows.push_back(float(cx + 1e-3 * rng.normal()));
      rows.push_back(float(cy + 1e-3 * rng.normal()));
      rows.push_back(float(cz + 1e-3 * rng.normal()));
      rl.push_back(i < 5 ? kUnlabelled : label);  // approach readings are unlabelled
    }
    ds.add_episode(rows.data(), 40, label, nullptr, rl.data());
  }
  return ds;
}

// Each reading sits near one of three class centres: its episode's with
// probability 0.6, another's otherwise. A reading's prediction is the centre
// it is near, so a whole episode's vote is mostly right and a vote over its
// last few readings often is not.
Dataset mixed_readings(std::size_t episodes, uint64_t seed) {
  Dataset ds;
  ds.classes = {"a", "b", "c"};
  ds.channels = {"x", "y"};
  ds.rate_hz = 100;
  Rng rng(seed);
  for (std::size_t e = 0; e < episodes; ++e) {
    const int32_t label = int32_t(e % 3);
    std::vector<float> rows;
    for (int i = 0; i < 30; ++i) {
      const int centre = rng.uniform() < 0.6 ? label : int(label + 1 + (rng.uniform() < 0.5)) % 3;
      rows.push_back(float(10 * centre + 0.1 * rng.normal()));
      rows.push_back(float(0.1 * rng.normal()));
    }
    ds.add_episode(rows.data(), 30, label);
  }
  return ds;
}

}  // namespace

TEST(Cv, NoTestReadingReachesTraining) {
  const Dataset ds = leaky_if_wrong(60, 1);
  CvOptions o;
  o.spec = "knn:k=1";
  o.split.folds = 10;
  o.progress = false;
  const CvResult r = run_cv(ds, o);
  EXPECT_LT(r.balanced_accuracy.mean, 0.7);  // chance is 1/3; leakage would give 1.0
  for (const auto& f : r.folds) {
    EXPECT_EQ(f.train_episodes + f.test_episodes, 60u);
    EXPECT_EQ(f.test_readings, f.test_episodes * 35u);  // labelled readings only
    EXPECT_EQ(f.reading.total(), int64_t(f.test_readings));
    EXPECT_EQ(f.episode.total(), int64_t(f.test_episodes));
  }
  // Each fold names its test episodes' outcomes, and they add up to its matrices.
  for (const auto& f : r.folds) {
    ASSERT_EQ(f.episodes.size(), f.test_episodes);
    ConfusionMatrix votes(3);
    double correct = 0;
    for (const auto& o : episode_outcomes_json(f.episodes)) {
      const auto e = o["episode"].get<std::size_t>();
      EXPECT_NE(std::find(f.test_episode_ids.begin(), f.test_episode_ids.end(), e), f.test_episode_ids.end());
      EXPECT_EQ(o["label"].get<int>(), ds.labels[e]);
      votes.add(ds.labels[e], o["vote"].get<int>());
      correct += o["reading_accuracy"].get<double>() * 35;
    }
    EXPECT_EQ(votes.counts, f.episode.counts);
    EXPECT_NEAR(correct, double(f.reading.accuracy() * double(f.reading.total())), 1e-6);
  }
  // The report names the episodes voted wrong, most often wrong first.
  const std::string md = cv_markdown(r);
  const auto at = md.find("## Episodes voted wrong (");
  ASSERT_NE(at, std::string::npos);
  EXPECT_NE(md.find("| episode | class | folds wrong / tested | votes | mean reading accuracy |", at), std::string::npos);
  // Sanity of the probe: evaluating on the training episodes themselves is perfect.
  std::vector<std::size_t> all(60);
  for (std::size_t e = 0; e < 60; ++e) all[e] = e;
  const ClassicalModel m = fit_classical_model(ds, all, "knn:k=1", 0);
  EXPECT_DOUBLE_EQ(evaluate_classical(m, ds, all).reading.balanced_accuracy(), 1.0);
}

TEST(Cv, SameResultForAnyThreadCount) {
  const Dataset ds = leaky_if_wrong(45, 2);
  CvOptions o;
  o.spec = "knn:k=5,weights=distance";
  o.split.folds = 12;
  o.progress = false;
  o.threads = 1;
  const CvResult a = run_cv(ds, o);
  o.threads = 2;
  const CvResult b = run_cv(ds, o);
  for (std::size_t f = 0; f < a.folds.size(); ++f) {
    EXPECT_EQ(a.folds[f].reading.counts, b.folds[f].reading.counts);
    EXPECT_EQ(a.folds[f].test_episode_ids, b.folds[f].test_episode_ids);
  }
  EXPECT_EQ(a.balanced_accuracy.mean, b.balanced_accuracy.mean);
  const auto j = cv_json(a);
  EXPECT_EQ(j["folds"], 12);
  EXPECT_EQ(j["reading"]["confusion_normalised_mean"].size(), 3u);
  EXPECT_NE(cv_markdown(a).find("| true \\ predicted | a | b | c |"), std::string::npos);
}

TEST(Cv, KFoldSchemesTestEveryEpisodeOnce) {
  const Dataset ds = leaky_if_wrong(30, 3);
  for (auto scheme : {SplitScheme::GroupKFold, SplitScheme::StratifiedGroupKFold}) {
    CvOptions o;
    o.spec = "knn:k=3";
    o.split.scheme = scheme;
    o.split.folds = 5;
    o.progress = false;
    const CvResult r = run_cv(ds, o);
    std::size_t tested = 0;
    for (const auto& f : r.folds) tested += f.test_episodes;
    EXPECT_EQ(tested, 30u);
  }
}

TEST(Cv, ModelChannelsMustMatchTheData) {
  const Dataset ds = leaky_if_wrong(9, 4);
  const ClassicalModel m = fit_classical_model(ds, {0, 1, 2, 3, 4, 5}, "knn:k=3", 0);
  Dataset other = ds;
  other.channels = {"x", "y", "w"};
  EXPECT_THROW(check_model_matches(m, other, "m.plies", "other.h5"), Error);
  EXPECT_NO_THROW(check_model_matches(m, ds, "m.plies", "ds.h5"));
}

// CvOptions::vote_window (plies cv --vote M): each fold decides its test
// episodes over their last M labelled predictions, exactly as
// evaluate_classical with that window decides on the fold's own split.
TEST(Cv, VoteWindowDecidesEachFoldAsEvaluateDoes) {
  const Dataset ds = mixed_readings(30, 5);
  CvOptions o;
  o.spec = "knn:k=3";
  o.split.scheme = SplitScheme::GroupKFold;
  o.split.folds = 3;
  o.rule = EpisodeRule::Mode;
  o.progress = false;
  o.vote_window = 3;
  const CvResult last3 = run_cv(ds, o);
  o.vote_window = 0;
  const CvResult whole = run_cv(ds, o);
  std::size_t differ = 0;
  for (std::size_t f = 0; f < last3.folds.size(); ++f) {
    const auto& test = last3.folds[f].test_episode_ids;
    std::vector<std::size_t> train;
    for (std::size_t e = 0; e < ds.num_episodes(); ++e)
      if (std::find(test.begin(), test.end(), e) == test.end()) train.push_back(e);
    const ClassicalModel m = fit_classical_model(ds, train, o.spec, derive_seed(o.split.seed, f));
    const Evaluation ev = evaluate_classical(m, ds, test, EpisodeRule::Mode, 3);
    ASSERT_EQ(ev.episodes.size(), last3.folds[f].episodes.size());
    for (std::size_t i = 0; i < ev.episodes.size(); ++i) {
      EXPECT_EQ(ev.episodes[i].episode, last3.folds[f].episodes[i].episode);
      EXPECT_EQ(ev.episodes[i].vote, last3.folds[f].episodes[i].vote) << "fold " << f << ", episode " << i;
      differ += last3.folds[f].episodes[i].vote != whole.folds[f].episodes[i].vote;
    }
  }
  EXPECT_GT(differ, 0u);  // the window reached the folds
  EXPECT_EQ(cv_json(last3)["episode"]["vote"], 3);
  EXPECT_EQ(cv_json(whole)["episode"]["vote"], "episode");
  EXPECT_NE(cv_markdown(last3).find("over their last 3 labelled predictions"), std::string::npos);
}
