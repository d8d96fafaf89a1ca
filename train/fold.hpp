// One fold: fit a model (classical or deep) on a split's training episodes
// and score it on the test episodes. The unit of work that `plies cv`,
// `plies train` and `plies sweep` share, so every path measures a model the
// same way.
#pragma once

#include <cstdint>
#include <string>

#include "src/dataset.hpp"
#include "src/splits.hpp"
#include "train/cv.hpp"
#include "train/deep_trainer.hpp"
#include "train/image_trainer.hpp"

namespace plies {

// Classical (knn, svm, logreg, forest) or deep (mlp ... cnn-gru) name?
bool is_deep_spec(const std::string& spec);
// The image model (resnet18, trained on camera frames)?
bool is_image_spec(const std::string& spec);
// Checks a SPEC of either family; UsageError naming what is wrong.
void check_model_spec(const std::string& spec, int channels = 15, int classes = 4);

struct FoldResult {
  Evaluation eval;
  double fit_seconds = 0, predict_seconds = 0;
  int epochs_run = 0;  // deep and image only
};

// threads: classical fitting threads / LibTorch intra-op threads. `deep`
// configures deep training (its seed is replaced by `seed`). resnet18 folds
// train with `image` if given, else with the recipe and the SPEC's
// parameters (seed, threads, progress and label as for deep folds), and
// score frames (Evaluation::reading) and episodes. Tactile models decide
// each episode over its last `vote_window` labelled predictions (0: all);
// resnet18 decides over an episode's frames.
FoldResult run_fold(const Dataset& ds, const std::string& spec, const Split& split, uint64_t seed, int threads,
                    DeepTrainOptions deep, EpisodeRule rule = kDefaultEpisodeRule,
                    const ImageTrainOptions* image = nullptr, std::size_t vote_window = 0);

}  // namespace plies
