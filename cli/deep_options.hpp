// Training options of the deep models, shared by `plies train` and `plies cv`.
#pragma once

#include <CLI/CLI.hpp>

#include "models/spec.hpp"
#include "src/error.hpp"
#include "train/deep_trainer.hpp"
#include "train/image_trainer.hpp"

namespace plies::cli {

// Adds --epochs, --batch, --lr, --window, --stride, --burn-in, --patience, --val-frac,
// --clip, --weight-decay, --aug-offset/gain/noise, --no-balance under a "Deep models" group; with
// `checkpointing`, also --checkpoint, --resume and --metrics.
inline constexpr const char* kDeepOptionsGroup =
    "Deep models (mlp, cnn, lstm, bilstm, gru, cnn-lstm, cnn-gru; resnet18 where noted)";
inline void add_deep_train_options(CLI::App* sub, DeepTrainOptions& o, bool checkpointing) {
  const std::string g = kDeepOptionsGroup;
  sub->add_option("--epochs", o.epochs, "Maximum epochs (resnet18: 30, every one run unless --patience is given)")->capture_default_str()->group(g);
  sub->add_option("--batch", o.batch, "Windows per batch (resnet18: images, default 64)")->capture_default_str()->group(g);
  sub->add_option("--lr", o.lr, "Adam learning rate (cosine-annealed to lr/20; resnet18: constant, default 1e-3)")->capture_default_str()->group(g);
  sub->add_option("--window", o.window,
                  "Readings per training window; default (or 0): the longest episode's labelled readings, at most 128.\n"
                  "An episode no longer than the window trains whole and from every --stride readings on, down to\n"
                  "the shortest episode's length or a quarter of the window, whichever is longer; the run prints what\n"
                  "it chose (docs/deep-models.md, Windows)")
      ->group(g);
  sub->add_option("--stride", o.stride,
                  "Readings between window starts; default (or 0): a quarter of the shortest suffix (128 -> 32)")
      ->group(g);
  sub->add_option("--burn-in", o.burn_in,
                  "Unscored readings at the start of each window that begins after its segment's onset")
      ->capture_default_str()->group(g);
  sub->add_option("--patience", o.patience, "Epochs without a better validation score before stopping (resnet18: default 0 = never)")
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
  auto* checkpoint =
      sub->add_option("--checkpoint", o.checkpoint, "Checkpoint FILE after every epoch")->check(non_empty_path())->group(g);
  sub->add_flag("--resume", o.resume, "Continue from --checkpoint if it exists")->needs(checkpoint)->group(g);
  sub->add_option("--metrics", o.metrics_log, "Write one JSON line per epoch to FILE")->check(non_empty_path())->group(g);
}

// Adds --weights FILE under an "Image model (resnet18)" group.
inline void add_image_train_options(CLI::App* sub, std::string& weights) {
  sub->add_option("--weights", weights,
                  "resnet18: start from torchvision ResNet-18 weights in FILE: a state dict saved by Python\n"
                  "(torch.save(model.state_dict(), FILE)) or a TorchScript file. A head of another size (ImageNet's\n"
                  "1000 classes) loads all but fc, which is re-initialised. Default: train from scratch (no weights\n"
                  "are downloaded); the model file and the report say which")
      ->check(CLI::ExistingFile)
      ->group("Image model (resnet18, on camera frames)");
}

// The options of a resnet18 run: the reference recipe (Adam 1e-3, batch 64,
// 30 epochs, no early stopping), then the SPEC's parameters, then the deep
// flags that apply to it where given (--epochs, --batch, --lr, --patience,
// --val-frac, --checkpoint, --resume, --metrics) and --weights. A deep flag
// that does not apply (--window, --aug-noise, ...) is a usage error, never
// silently ignored.
inline ImageTrainOptions image_train_options(const CLI::App* sub, const ModelSpec& spec, const DeepTrainOptions& d,
                                             const std::string& weights) {
  for (const char* flag : {"--window", "--stride", "--burn-in", "--clip", "--weight-decay", "--aug-offset",
                           "--aug-gain", "--aug-noise", "--no-balance"})
    if (sub->get_option_no_throw(flag) && sub->count(flag))
      throw UsageError(std::string(flag) + " does not apply to resnet18 (an image model; docs/image-baseline.md)");
  ImageTrainOptions o = image_options_from_spec(spec);
  const auto given = [sub](const char* flag) { return sub->get_option_no_throw(flag) && sub->count(flag) > 0; };
  if (given("--epochs")) o.epochs = d.epochs;
  if (given("--batch")) o.batch = d.batch;
  if (given("--lr")) o.lr = d.lr;
  if (given("--patience")) o.patience = d.patience;
  if (given("--val-frac")) o.val_frac = d.val_frac;
  o.checkpoint = d.checkpoint;
  o.resume = d.resume;
  o.metrics_log = d.metrics_log;
  if (!weights.empty()) o.weights = weights;
  check_image_train_options(o);
  return o;
}

// A classical model (knn, svm, logreg, forest) trains no epochs: a deep
// training option given with one is a usage error, as a tactile option is for
// resnet18 above, never silently ignored.
// Every option add_deep_train_options put in its group, so a new one is covered.
inline void refuse_deep_options(const CLI::App* sub, const std::string& model) {
  for (const CLI::Option* opt : sub->get_options())
    if (opt->get_group() == kDeepOptionsGroup && opt->count())
      throw UsageError(opt->get_name() + " does not apply to " + model +
                       " (a classical model: its SPEC holds its parameters, e.g. knn:k=10)");
}

}  // namespace plies::cli
