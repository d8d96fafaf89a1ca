// plies train --model SPEC data.h5 [--train-frac 0.95] -o model
#include <cstdio>
#include <nlohmann/json.hpp>
#include <string>

#include "cli/commands.hpp"
#include "datasets/sequences.hpp"
#include "src/atomic_file.hpp"
#include "cli/deep_options.hpp"
#include "models/deep_spec.hpp"
#include "models/classical.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "train/baseline.hpp"
#include "train/cv.hpp"
#include "train/deep_eval.hpp"
#include "train/fold.hpp"
#include "train/image_trainer.hpp"

namespace plies::cli {

namespace {

// "best validation balanced accuracy 0.912 (epoch 7)", or what was kept when
// nothing was validated (--val-frac 0, or under 3 episodes of a class: the
// trainer keeps the last epoch).
std::string validation_summary(const nlohmann::json& training) {
  const double best = training.value("best_val_bacc", -1.0);
  const int epoch = training.value("best_epoch", 0);
  char line[160];
  if (best < 0)
    std::snprintf(line, sizeof line, "no validation episodes (--val-frac 0, too few to spare one, or no group small enough): kept the last epoch (%d)",
                  epoch);
  else {
    // The episodes of "trained on N" include these (--val-frac): say so, as the window line counted the fitted ones.
    const long long val = training.value("val_episodes", 0LL);
    char held[64] = "";
    if (val > 0) std::snprintf(held, sizeof held, "; %s of those validated, not fitted", count_of(val, "episode").c_str());
    std::snprintf(line, sizeof line, "best validation balanced accuracy %.3f (epoch %d%s)", best, epoch, held);
  }
  return line;
}

}  // namespace

void add_train(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "train",
      "Train a model (classical or deep) on a per-class random train-frac of the episodes (the scaler is fitted on those\n"
      "only), report held-out accuracy on the rest, and write the native model file.\n"
      "Examples:\n"
      "  plies train --model knn:k=10,weights=distance data.h5 -o knn.plies\n"
      "  plies train --model knn data.h5 --train-frac 1 -o knn_all.plies\n"
      "  plies train --model cnn-lstm:conv=4,hidden=256,rnn=2 data.h5 -o cnn_lstm.plies --epochs 30 \\\n"
      "      --checkpoint cnn_lstm.ckpt --resume --metrics cnn_lstm.jsonl\n"
      "  plies train --model resnet18 camera.h5 -o resnet18.plies --weights resnet18_imagenet.pt\n"
      "resnet18 trains on the camera frames of the same episodes (plies simulate --camera): the reference recipe,\n"
      "frame- and episode-level accuracy held out (docs/image-baseline.md).");
  auto spec = std::make_shared<std::string>();
  auto data = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  auto frac = std::make_shared<double>(0.95);
  auto seed = std::make_shared<uint64_t>(0);
  auto threads = std::make_shared<int>(1);
  auto deep = std::make_shared<DeepTrainOptions>();
  sub->add_option("--model", *spec, "Model SPEC, e.g. knn:k=10,weights=distance")->required();
  sub->add_option("DATA", *data, "Dataset file (.h5)")->required();
  sub->add_option("-o,--output", *out, "Model file to write")->check(non_empty_path())->required();
  sub->add_option("--train-frac", *frac, "Fraction of each class's episodes to train on (1 = all)")
      ->capture_default_str();
  sub->add_option("--seed", *seed, "Seed of the split and the model")->capture_default_str()->check(whole_number(0));
  sub->add_option("--threads", *threads,
                  "Threads for fitting; default 1 for classical models, all cores (intra-op) for deep models")
      ->check(thread_count());
  add_deep_train_options(sub, *deep, true);
  auto group = std::make_shared<std::string>();
  sub->add_option("--group-column", *group,
                  "Group episodes by: episode, groups (stored), or a per-episode metadata column (e.g. session): the "
                  "held-out share and a deep model's validation split take whole groups; default: the stored groups "
                  "if the data has them, else episode");
  auto weights = std::make_shared<std::string>();
  add_image_train_options(sub, *weights);
  sub->callback([=] {
    check_outputs_spare_inputs({{"-o", *out}, {"--metrics", deep->metrics_log}, {"--checkpoint", deep->checkpoint}},
                               {*data, *weights});
    const ModelSpec ms = ModelSpec::parse(*spec);
    check_model_spec(*spec);
    if (!(*frac > 0.0 && *frac <= 1.0)) throw UsageError("--train-frac must be in (0, 1]");
    if (!weights->empty() && !is_image_model(ms.name))
      throw UsageError("--weights is for resnet18 (torchvision weights); " + ms.name + " has none to load");
    // Usage errors before the data is read.
    const ImageTrainOptions image = is_image_model(ms.name) ? image_train_options(sub, ms, *deep, *weights)
                                                            : ImageTrainOptions{};
    if (!is_image_model(ms.name) && !is_deep_model(ms.name)) refuse_deep_options(sub, ms.name);
    const Dataset ds = read_dataset(*data);
    if (is_image_model(ms.name)) require_frames(ds, *data);
    const auto sizes = labelled_sizes(ds);
    episode_groups(ds, *group);  // an unknown column: a usage error naming the ones there are
    const Split split = train_split(ds, sizes, *frac, *seed, *group);  // first: data it refuses gets one line, no notice
    if (const auto unlabelled = unlabelled_episodes(sizes); !unlabelled.empty())
      std::fprintf(stderr, "train: %s\n", left_out_message(unlabelled, ds.num_episodes(), "no labelled reading").c_str());
    if (is_image_model(ms.name)) {
      ImageTrainOptions o = image;
      o.seed = *seed;
      o.threads = sub->count("--threads") ? *threads : 0;
      const ImageModel m = train_image_model(ds, split.train, o);
      std::printf("trained resnet18 (%d x %d input) on %s (%lld frames): %s, %s; weights %s%s\n", m.input, m.input,
                  count_of((long long)split.train.size(), "episode").c_str(), m.training.value("train_frames", 0LL),
                  count_of(m.training.value("epochs_run", 0), "epoch").c_str(), validation_summary(m.training).c_str(), m.weights_source.c_str(),
                  ds.is_simulated() ? "  [SIMULATED DATA]" : "");
      if (!split.test.empty()) {
        const Evaluation ev = evaluate_image(m, ds, split.test, kDefaultEpisodeRule, *data, o.threads);
        std::printf("held out %zu episodes: balanced accuracy %.3f (frames, %lld), %.3f (episodes, %s)\n",
                    split.test.size(), ev.reading.balanced_accuracy(), static_cast<long long>(ev.reading.total()),
                    ev.episode.balanced_accuracy(), episode_rule_name(ev.rule));
      }
      save_image_model(m, *out);
      std::printf("wrote %s\n", out->c_str());
      return;
    }
    if (is_deep_model(ms.name)) {
      DeepTrainOptions o = *deep;
      o.seed = *seed;
      o.group_column = *group;
      o.threads = sub->count("--threads") ? *threads : 0;
      const DeepArch arch = deep_arch_from_spec(ms, int(ds.num_channels()), int(ds.num_classes()));
      DeepModel m = train_deep(ds, split.train, arch, o, ms.str());
      record_left_out(m, unlabelled_episodes(sizes));
      m.baseline = training_baseline(ds, split.train);  // for the live loop's drift check
      std::printf("trained %s on %s: %s, %s%s\n", m.spec.c_str(),
                  count_of((long long)split.train.size(), "episode").c_str(),
                  count_of(m.training.value("epochs_run", 0), "epoch").c_str(), validation_summary(m.training).c_str(),
                  ds.is_simulated() ? "  [SIMULATED DATA]" : "");
      if (!split.test.empty()) {
        const Evaluation ev = evaluate_deep(m, ds, split.test);
        std::printf("held out %zu episodes: balanced accuracy %.3f (readings), %.3f (episodes, %s)\n",
                    split.test.size(), ev.reading.balanced_accuracy(), ev.episode.balanced_accuracy(),
                    episode_rule_name(ev.rule));
      }
      save_deep_model(m, *out);
      std::printf("wrote %s\n", out->c_str());
      return;
    }
    ClassicalModel m = fit_classical_model(ds, split.train, *spec, *seed, *threads);
    m.baseline = training_baseline(ds, split.train);  // for the live loop's drift check
    std::size_t n_train = 0;
    for (auto e : split.train) n_train += sizes[e];
    std::printf("trained %s on %zu episodes (%zu readings)%s\n", m.spec.c_str(), split.train.size(), n_train,
                ds.is_simulated() ? "  [SIMULATED DATA]" : "");
    if (!split.test.empty()) {
      const Evaluation ev = evaluate_classical(m, ds, split.test);
      std::printf("held out %zu episodes: balanced accuracy %.3f (readings), %.3f (episodes, %s)\n",
                  split.test.size(), ev.reading.balanced_accuracy(), ev.episode.balanced_accuracy(),
                  episode_rule_name(ev.rule));
    }
    save_classical_model(m, *out);
    std::printf("wrote %s\n", out->c_str());
  });
}

}  // namespace plies::cli
