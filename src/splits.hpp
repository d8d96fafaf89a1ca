// Episode-grouped splits for cross-validation. A split is a set of training
// and test EPISODES; every reading of an episode goes where its episode goes,
// and episodes of one group (session, cloth, ...) always go together, so no
// reading of a test episode reaches training or the scaler.
//
// Schemes:
//   paper                  the reference protocol: each of `folds` random
//                          splits draws, per class, round(train_frac * n)
//                          of that class's groups for training (at least 1,
//                          at most n - 1), the rest test. Groups that hold
//                          several classes are drawn together instead.
//   group-kfold            scikit-learn's GroupKFold: groups, largest first,
//                          go to the fold with the fewest readings so far.
//   stratified-group-kfold scikit-learn's StratifiedGroupKFold (groups in a
//                          seeded order): each group goes to the fold that
//                          keeps the class distribution most even.
// Letters: E episodes, K classes, G groups.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "src/dataset.hpp"

namespace plies {

enum class SplitScheme { Paper, GroupKFold, StratifiedGroupKFold };
SplitScheme parse_split_scheme(const std::string& name);  // UsageError on an unknown name
const char* split_scheme_name(SplitScheme s);

// More folds than this is a typo (100 is the reference's protocol), not a study.
inline constexpr std::size_t kMaxFolds = 100000;

struct SplitOptions {
  SplitScheme scheme = SplitScheme::Paper;
  std::size_t folds = 100;  // at most kMaxFolds
  double train_frac = 0.8;  // paper only
  uint64_t seed = 0;
};

struct Split {
  std::vector<std::size_t> train, test;  // episode indices, ascending
};

// labels [E] class of each episode; groups [E]; sizes [E] labelled readings
// per episode (episodes of size 0 take part in no split; the k-fold schemes
// balance readings, as scikit-learn balances samples). `classes` names the
// classes in messages. Throws UsageError for impossible options (folds < 1,
// more folds than groups, train_frac outside (0, 1)) and Error when the data
// cannot satisfy them ("class '3 layers' has 1 episode, ...").
std::vector<Split> make_splits(const std::vector<int32_t>& labels, const std::vector<int64_t>& groups,
                               const std::vector<std::size_t>& sizes, const std::vector<std::string>& classes,
                               const SplitOptions& opt);

// Group id of every episode from `column`: "" = the dataset's stored groups
// if it has them (docs/dataset-format.md: absent, one group per episode),
// else one group per episode; "episode" = one group per episode; "groups" =
// the stored groups; otherwise a per-episode metadata column (its distinct
// values numbered in order of appearance). UsageError naming the column and
// listing the available ones.
std::vector<int64_t> episode_groups(const Dataset& ds, const std::string& column);
// What `column` groups DS by, as reports name it: "groups", "episode" or the column.
std::string grouping_name(const Dataset& ds, const std::string& column);

// A note for each class whose labelled episodes all sit in one group: a fold that tests that group trains on none of the class, so its
// episodes there cannot be decided right, and the scores average over the
// other classes where it is not tested. For `plies cv` and `plies sweep` to
// say once the splits are made; legal, so not refused.
std::vector<std::string> classes_in_one_group(const Dataset& ds, const std::vector<int64_t>& groups,
                                              const std::vector<std::size_t>& sizes);

// make_splits over the episodes of `ds`; an Error about the data (too few
// groups, a class in too few groups) names the file `ds` was read from.
std::vector<Split> dataset_splits(const Dataset& ds, const std::vector<int64_t>& groups,
                                  const std::vector<std::size_t>& sizes, const SplitOptions& opt);

// The split `plies train` makes: train_frac of each class's episodes for
// training, the rest for testing (the paper scheme, one fold), or, when
// train_frac >= 1, every episode with a labelled reading and no test.
// `sizes` from labelled_sizes. Throws as make_splits.
// `column` groups the episodes as episode_groups does.
Split train_split(const Dataset& ds, const std::vector<std::size_t>& sizes, double train_frac, uint64_t seed,
                  const std::string& column = "");

// The most classes plies learns: what the engine's Prediction and the
// episode vote hold (infer/engine.hpp's kMaxClasses; train/cv.cpp checks the
// two agree). A 42-class set had trained and then been refused by the engine.
inline constexpr std::size_t kMostClassesLearned = 32;

// A classifier learns to tell classes apart: throws Error unless labelled
// readings of at least 2 classes are in `ds` and it names at most
// kMostClassesLearned (train_split, run_cv and the sweep call it; with one
// class every score would be 1.000 and mean nothing).
void require_two_classes(const Dataset& ds);

// Labelled readings (reading_label >= 0) per episode.
std::vector<std::size_t> labelled_sizes(const Dataset& ds);
// The episodes without a labelled reading (`sizes` from labelled_sizes):
// what train, cv and evaluate say they leave out.
std::vector<std::size_t> unlabelled_episodes(const std::vector<std::size_t>& sizes);
// "3, 7, 12": the first 10 of `episodes`, then ", ..." if there are more.
std::string episode_list(const std::vector<std::size_t>& episodes);

}  // namespace plies
