// Cross-validation of the classical classifiers, and the fit/evaluate steps
// `plies train` and `plies evaluate` share with it. Every fold fits the
// scaler and the model on its training episodes only and evaluates the infer/
// predictor that the engine would deploy.
//
//   CvOptions opt;  opt.spec = "knn:k=10,weights=distance";  opt.split.folds = 100;
//   CvResult r = run_cv(ds, opt);
//   std::cout << cv_markdown(r);
//
// Reading level: every labelled reading of a test episode is one prediction.
// Episode level: the decision of an episode's reading predictions under an
// EpisodeRule (infer/vote.hpp: mode, log-proba, mean-proba, last; the same
// Vote the engine's controllers use) against the episode's label. Every rule
// is scored in every evaluation, so one run compares them.
// Letters: n readings, C channels, K classes.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "infer/classical.hpp"
#include "infer/vote.hpp"
#include "src/dataset.hpp"
#include "src/metrics.hpp"
#include "src/splits.hpp"

namespace plies {

// The labelled readings of some episodes: X [n, C], y [n], and each reading's episode.
struct ReadingSet {
  std::vector<float> X;
  std::vector<int32_t> y;
  std::vector<std::size_t> episode;
  std::size_t size() const { return y.size(); }
};
ReadingSet gather_readings(const Dataset& ds, const std::vector<std::size_t>& episodes);

// Fits scaler + model on the labelled readings of `train_episodes`.
ClassicalModel fit_classical_model(const Dataset& ds, const std::vector<std::size_t>& train_episodes,
                                   const std::string& spec, uint64_t seed, int threads = 1);

// One test episode's outcome: which episodes fail, not only how many.
struct EpisodeOutcome {
  std::size_t episode = 0;  // index in the dataset
  int label = 0;            // its class
  int vote = 0;             // its decision under the evaluation's rule
  std::array<int, kEpisodeRules> decisions{};  // under every rule, indexed by int(EpisodeRule)
  std::size_t correct = 0, readings = 0;  // labelled readings predicted right / in all
  double reading_accuracy() const { return readings ? double(correct) / double(readings) : 0.0; }
};

struct Evaluation {
  ConfusionMatrix reading, episode;  // episode: under `rule`
  std::array<ConfusionMatrix, kEpisodeRules> episode_by_rule;
  EpisodeRule rule = kDefaultEpisodeRule;
  std::vector<EpisodeOutcome> episodes;  // in evaluation order
};

// The vote that decides episodes of at most `longest` labelled predictions
// over their last `vote_window` of them (0: all), for K classes.
Vote episode_vote(std::size_t vote_window, std::size_t longest, std::size_t K);

// The span a report names for `vote_window`: M, or "episode" for 0 (all).
nlohmann::json vote_span_json(std::size_t vote_window);

// An empty evaluation of K classes deciding episodes by `rule`.
Evaluation start_evaluation(std::size_t K, EpisodeRule rule);
// Closes one episode: `vote` holds its reading predictions (every labelled
// reading, from onset); its decision under every rule goes into the
// matrices and its outcome into ev.episodes.
void close_episode(Evaluation& ev, std::size_t episode, int label, const Vote& vote);

// [{"episode", "label", "vote", "reading_accuracy"}] for reports and sweeps.
nlohmann::json episode_outcomes_json(const std::vector<EpisodeOutcome>& outcomes);
// Predicts every labelled reading of `episodes`; the model's channels must
// match the dataset's (Error naming both otherwise). Each episode is decided
// over its last `vote_window` labelled predictions (0: all of them), as
// `plies run --vote` and the grasp policy decide over the last 160.
Evaluation evaluate_classical(const ClassicalModel& m, const Dataset& ds, const std::vector<std::size_t>& episodes,
                              EpisodeRule rule = kDefaultEpisodeRule, std::size_t vote_window = 0);

// Throws Error if the model was trained on other channels or classes.
void check_model_matches(const ClassicalModel& m, const Dataset& ds, const std::string& model_path,
                         const std::string& data_path);

struct CvOptions {
  std::string spec = "knn:k=10,weights=distance";
  SplitOptions split;
  std::string group_column;  // "" = the stored groups, else episodes (episode_groups); CvResult::options: the grouping used
  EpisodeRule rule = kDefaultEpisodeRule;  // the episode decision reported first (all are scored)
  std::size_t vote_window = 0;  // decide episodes over their last M labelled predictions (0: all), as plies run --vote M
  int threads = 0;           // 0 = all cores
  bool progress = true;      // plies::Progress on a terminal
  // Fits and scores one fold of a model this runner does not fit itself (the
  // deep models: train/fold.hpp sets it); empty = the classical `spec`. Such
  // folds run one at a time, each using `threads` inside.
  std::function<Evaluation(const Split& split, uint64_t seed)> fold_fn;
  // What the first level scores: "reading", or "frame" for the image model
  // (resnet18: its fold_fn predicts camera frames). Reports name it, and
  // the folds' train/test sample counts count labelled frames.
  std::string sample = "reading";
};

struct CvFold {
  std::size_t train_episodes = 0, test_episodes = 0, train_readings = 0, test_readings = 0;
  double balanced_accuracy = 0, episode_balanced_accuracy = 0, accuracy = 0;
  std::array<double, kEpisodeRules> episode_balanced_accuracy_by_rule{};
  double fit_seconds = 0, predict_seconds = 0;
  ConfusionMatrix reading, episode;
  std::vector<std::size_t> test_episode_ids;  // the fold's test episodes (peers replay the same splits)
  std::vector<EpisodeOutcome> episodes;        // each test episode's outcome
};

struct CvResult {
  CvOptions options;
  std::string data;  // file name for reports
  bool simulated = false;
  std::vector<std::string> classes;
  std::vector<CvFold> folds;
  MeanStd balanced_accuracy, episode_balanced_accuracy, accuracy;  // over folds (std: ddof = 0)
  std::array<MeanStd, kEpisodeRules> episode_by_rule;                // episode balanced accuracy per rule
  std::vector<double> confusion, episode_confusion;  // [K, K] mean of the folds' normalised matrices
  ConfusionMatrix pooled, episode_pooled;            // counts summed over folds
  double elapsed_seconds = 0;
  int threads = 1;
  std::vector<std::size_t> unscored;  // episodes with no labelled reading: in no fold's scores
};

CvResult run_cv(const Dataset& ds, const CvOptions& opt);
nlohmann::json cv_json(const CvResult& r);
std::string cv_markdown(const CvResult& r);

}  // namespace plies
