// Training the deep time-series classifiers with LibTorch, and predicting
// with them over whole sequences (cross-validation, evaluate). This header
// is LibTorch-free: only deep_trainer.cpp and torchscript_export.cpp see it.
//
// Letters: B batch, T window length, C channels, K classes.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "infer/deep_model.hpp"
#include "src/dataset.hpp"

namespace plies {

struct DeepTrainOptions {
  int epochs = 30;
  int batch = 32;               // windows per batch
  double lr = 2e-3;             // Adam; cosine-annealed to lr/20 over the epochs
  double weight_decay = 0.0;
  double clip = 1.0;            // max gradient L2 norm (0 = off)
  // Readings per training window (T) and between window starts; 0 = chosen
  // from the episodes (datasets/sequences.hpp choose_windowing: the longest
  // labelled segment up to 128, a quarter of it). An episode shorter than the
  // window trains whole.
  int window = 0;
  int stride = 0;
  // Readings at the start of each training window that does not begin at
  // its segment's onset which feed the network but are not scored: there the
  // causal convs see zero padding and the recurrent state is zero, which the
  // streaming engine only ever sees at onset (0 = score every step).
  int burn_in = 0;
  int patience = 8;             // epochs without a better validation score before stopping
  double val_frac = 0.15;       // of each class's training episodes, for early stopping
  // How the validation split groups episodes (src/splits.hpp episode_groups:
  // "" = the stored groups if the data has them, else each episode its own;
  // "episode", "groups" or a per-episode column such as a session): a group
  // validates whole or fits whole. cv and sweep pass their CV's grouping.
  std::string group_column;
  bool balanced = true;         // class-weighted loss (inverse reading frequency)
  // Augmentation of each training window, in standardised units (0 = off):
  // a per-channel offset ~ N(0, aug_offset) and gain ~ 1 + N(0, aug_gain)
  // held over the window (a board's baseline and sensitivity drift between
  // sessions), plus white noise ~ N(0, aug_noise) on every value.
  double aug_offset = 0.0;
  double aug_gain = 0.0;
  double aug_noise = 0.0;
  uint64_t seed = 0;
  int threads = 0;              // intra-op threads; 0 = all cores
  std::string checkpoint;       // file to checkpoint to after every epoch ("" = none)
  bool resume = false;          // continue from `checkpoint` if it exists
  int stop_after = 0;           // train at most this many epochs in this call, then return (0 = no limit);
                                // with a checkpoint, a later call with resume goes on where it stopped
  std::string metrics_log;      // JSON lines, one per epoch ("" = none)
  bool progress = true;         // terminal progress bar
  std::string label;            // progress bar label
};

// Throws UsageError naming the first out-of-range option: as the CLI flag
// (`--stride`) or, with `config_keys`, as the sweep config key (`train.stride`).
// train_deep calls it; a sweep calls it when it reads its config.
void check_deep_train_options(const DeepTrainOptions& o, bool config_keys = false);

// Trains `arch` on the labelled segments of `train_episodes`, early-stopping
// on the reading-level balanced accuracy of a stratified, episode-grouped
// validation split drawn from them (none if val_frac = 0 or too few
// episodes: then the last epoch is kept). The scaler is fitted on the
// training episodes only. Same seed and threads: same weights.
// Throws UsageError (window longer than every episode...) or Error.
DeepModel train_deep(const Dataset& ds, const std::vector<std::size_t>& train_episodes, const DeepArch& arch,
                     const DeepTrainOptions& opt, const std::string& spec);

// Adds `episodes` to m's training record (`episodes_left_out`, sorted)
// beside those train_deep left out itself: train_split drops the episodes
// with no labelled reading before the trainer sees them, and the file says
// so all the same (plies train, plies.train).
void record_left_out(DeepModel& m, const std::vector<std::size_t>& episodes);

// LibTorch inference over whole sequences from grasp onset: for causal
// models exactly what the streaming engine gives; for bilstm each step sees
// the trailing arch.window readings (as the engine).
class DeepSequencePredictor {
 public:
  explicit DeepSequencePredictor(const DeepModel& m);
  ~DeepSequencePredictor();
  DeepSequencePredictor(const DeepSequencePredictor&) = delete;
  DeepSequencePredictor& operator=(const DeepSequencePredictor&) = delete;
  // raw: [T, C] unnormalised readings; proba: [T, K] softmax outputs.
  void predict(const float* raw, std::size_t T, float* proba) const;
  // Per-step logits, for tests: [T, K].
  void logits(const float* raw, std::size_t T, float* out) const;
  const DeepModel& model() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Sets LibTorch's intra-op threads (0 = all cores) and returns the count.
int set_torch_threads(int threads);

}  // namespace plies
