// What the two LibTorch trainers share (deep_trainer.cpp, image_trainer.cpp):
// the episode-grouped validation split, checkpoints that refuse another
// run's file, and the metrics log cut back to a resumed run's epochs. It
// includes LibTorch: only those two translation units include it.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "src/dataset.hpp"

namespace plies::detail {

// Stratified, episode-grouped validation split of `episodes`: per class,
// round(frac * n) episodes validate (at least 1 from 4 episodes on, always
// leaving 2 to fit), drawn with `seed`. fit and val come out sorted.
// `groups` (per dataset episode; null or all distinct: each episode its
// own) keeps a group on one side: whole groups, in a seeded order, go to
// validation while they fit in round(frac * n) episodes, each skipped that
// would leave a class fewer than 2 episodes to fit; if no group fits, the
// smallest that leaves two and holds at most twice the share, else none.
// Not stratified: a class may have no
// validation episode (the record's val_episodes says how many there are).
// Early stopping on a validation split that shares sessions with the fit
// would reward what the cross-validation around it grouped away. The image
// trainer calls it without groups.
void split_validation(const Dataset& ds, const std::vector<std::size_t>& episodes, double frac, uint64_t seed,
                      std::vector<std::size_t>& fit, std::vector<std::size_t>& val,
                      const std::vector<int64_t>* groups = nullptr);

// A run's progress, as a checkpoint keeps it.
struct Progressed {
  int epoch = 0;  // epochs completed
  double best = -1.0;
  int best_epoch = -1;
  int since_best = 0;
  nlohmann::json history = nlohmann::json::array();
};

// Model, optimizer, best weights and progress, written atomically. `identity`
// names the run (spec, seed, sizes...): load_checkpoint refuses a file of
// another run, naming what differs, and a damaged one; false if none exists.
void save_checkpoint(const std::string& path, torch::nn::Module& net, torch::optim::Adam& opt, torch::nn::Module& best,
                     const Progressed& p, const nlohmann::json& identity);
bool load_checkpoint(const std::string& path, torch::nn::Module& net, torch::optim::Adam& opt, torch::nn::Module& best,
                     Progressed& p, const nlohmann::json& identity);

// Keeps the metrics log's rows of the first `epochs` epochs (a resumed run
// reruns the epoch it was killed in), and cuts a torn last line.
void cut_metrics_log(const std::string& path, int epochs);

}  // namespace plies::detail
