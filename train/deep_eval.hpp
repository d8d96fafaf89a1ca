// Evaluating and cross-validating the deep models with the same machinery
// as the classical ones (train/cv.hpp): same splits, same reading- and
// episode-level confusion matrices, same reports.
#pragma once

#include <string>
#include <vector>

#include "infer/deep_model.hpp"
#include "src/dataset.hpp"
#include "train/cv.hpp"
#include "train/deep_trainer.hpp"

namespace plies {

// Streams each episode's labelled segment from grasp onset (state reset
// there, as the engine does) and scores every labelled reading, then the
// episode's decision under every rule (`rule` reported first), over its last
// `vote_window` labelled predictions (0: all). Throws Error if channels or
// classes differ.
Evaluation evaluate_deep(const DeepModel& m, const Dataset& ds, const std::vector<std::size_t>& episodes,
                         EpisodeRule rule = kDefaultEpisodeRule, std::size_t vote_window = 0);

// Throws Error naming both files if the model was trained on other channels or classes.
void check_deep_model_matches(const DeepModel& m, const Dataset& ds, const std::string& model_path,
                              const std::string& data_path);

}  // namespace plies
