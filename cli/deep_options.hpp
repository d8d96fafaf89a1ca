// Training options of the deep models, shared by `plies train` and `plies cv`.
#pragma once

#include <CLI/CLI.hpp>

#include "train/deep_trainer.hpp"

namespace plies::cli {

// Adds --epochs, --batch, --lr, --window, --stride, --burn-in, --patience, --val-frac,
// --clip, --weight-decay, --aug-offset/gain/noise, --no-balance under a "Deep models" group; with
// `checkpointing`, also --checkpoint, --resume and --metrics.
inline void add_deep_train_options(CLI::App* sub, DeepTrainOptions& o, bool checkpointing) {
  const std::string g = "Deep models (mlp, cnn, lstm, bilstm, gru, cnn-lstm, cnn-gru)";
  sub->add_option("--epochs", o.epochs, "Maximum epochs")->capture_default_str()->group(g);
  sub->add_option("--batch", o.batch, "Windows per batch")->capture_default_str()->group(g);
  sub->add_option("--lr", o.lr, "Adam learning rate (cosine-annealed to lr/20)")->capture_default_str()->group(g);
  sub->add_option("--window", o.window,
                  "Readings per training window; default: the longest episode's labelled readings, at most 128.\n"
                  "An episode no longer than the window trains whole and from every --stride readings on, down to\n"
                  "the shortest episode's length; the run prints what it chose (docs/deep-models.md, Windows)")
      ->group(g);
  sub->add_option("--stride", o.stride,
                  "Readings between window starts; default: a quarter of the shortest suffix (128 -> 32)")
      ->group(g);
  sub->add_option("--burn-in", o.burn_in,
                  "Unscored readings at the start of each window that begins after its segment's onset")
      ->capture_default_str()->group(g);
  sub->add_option("--patience", o.patience, "Epochs without a better validation score before stopping")
      ->capture_default_str()->group(g);
  sub->add_option("--val-frac", o.val_frac, "Share of each class's training episodes held out for early stopping")
      ->capture_default_str()->group(g);
  sub->add_option("--clip", o.clip, "Gradient L2-norm clip (0 = off)")->capture_default_str()->group(g);
  sub->add_option("--weight-decay", o.weight_decay, "Adam weight decay")->capture_default_str()->group(g);
  sub->add_option("--aug-offset", o.aug_offset,
                  "Augment: per-window, per-channel offset ~ N(0, SD) in standardised units (0 = off)")
      ->capture_default_str()->group(g);
  sub->add_option("--aug-gain", o.aug_gain, "Augment: per-window, per-channel gain ~ 1 + N(0, SD) (0 = off)")
      ->capture_default_str()->group(g);
  sub->add_option("--aug-noise", o.aug_noise, "Augment: white noise ~ N(0, SD) on every standardised value (0 = off)")
      ->capture_default_str()->group(g);
  sub->add_flag_callback("--no-balance", [&o] { o.balanced = false; },
                         "Unweighted loss (default: weighted by inverse class frequency)")
      ->group(g);
  if (!checkpointing) return;
  sub->add_option("--checkpoint", o.checkpoint, "Checkpoint FILE after every epoch")->check(non_empty_path())->group(g);
  sub->add_flag("--resume", o.resume, "Continue from --checkpoint if it exists")->group(g);
  sub->add_option("--metrics", o.metrics_log, "Write one JSON line per epoch to FILE")->check(non_empty_path())->group(g);
}

}  // namespace plies::cli
