// plies evaluate model data.h5 [--json FILE]
#include <cstdio>
#include <fstream>
#include <numeric>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/splits.hpp"
#include "train/cv.hpp"
#include "train/deep_eval.hpp"
#include "train/image_trainer.hpp"

namespace plies::cli {

void add_evaluate(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "evaluate",
      "Evaluate a trained model (classical or deep) on every labelled reading of a dataset: balanced accuracy at\n"
      "reading and episode level (episodes decided by --rule; every rule is in --json), normalised confusion\n"
      "matrix, per-class accuracy.\n"
      "Example:\n"
      "  plies evaluate knn.plies test.h5 --json eval.json\n"
      "A resnet18 (image) model scores the dataset's camera frames: frame level first, then episodes decided over\n"
      "their labelled frames.");
  auto model = std::make_shared<std::string>();
  auto data = std::make_shared<std::string>();
  auto json = std::make_shared<std::string>();
  sub->add_option("MODEL", *model, "Model file from 'plies train'")->required();
  sub->add_option("DATA", *data, "Dataset file (.h5)")->required();
  sub->add_option("--json", *json, "Write the result as JSON to FILE")->check(json_file());
  auto rule = std::make_shared<EpisodeRule>(kDefaultEpisodeRule);
  add_rule_option(sub, *rule);
  auto vote = std::make_shared<std::size_t>(0);
  add_vote_option(sub, *vote);
  sub->callback([=] {
    check_outputs_spare_inputs({{"--json", *json}}, {*model, *data});
    const ModelFile mf = read_model_file(*model);
    const Dataset ds = read_dataset(*data);
    const bool image = mf.kind == kImageModelKind;
    if (image) require_frames(ds, *data);
    refuse_vote_for_image(image, *vote);
    // The samples scored: labelled readings, or labelled frames for an image model.
    const auto sizes = image ? labelled_frame_counts(ds) : labelled_sizes(ds);
    const std::string unit = image ? "frame" : "reading";
    if (std::accumulate(sizes.begin(), sizes.end(), std::size_t(0)) == 0)
      throw Error(*data + ": no labelled " + unit + "s to evaluate on");
    std::vector<std::size_t> all(ds.num_episodes());
    for (std::size_t e = 0; e < all.size(); ++e) all[e] = e;
    Evaluation ev;
    std::string spec, weights_source;
    TrainingBaseline trained;  // a deep model's training rate, for the note (a classical one reads each reading alone)
    if (image) {
      const ImageModel m = image_model_from_file(mf);
      check_image_model_matches(m, ds, *model, *data);
      ev = evaluate_image(m, ds, all, *rule, *data);
      spec = m.spec;
      weights_source = m.weights_source;
    } else if (mf.kind == "deep") {  // streamed from each grasp's onset, as the engine does
      const DeepModel m = deep_model_from_file(mf);
      check_deep_model_matches(m, ds, *model, *data);
      ev = evaluate_deep(m, ds, all, *rule, *vote);
      spec = m.spec;
      trained = m.baseline;  // a deep model's windows and state span time: the rate matters
    } else {
      const ClassicalModel m = classical_model_from_file(mf);
      check_model_matches(m, ds, *model, *data);
      ev = evaluate_classical(m, ds, all, *rule, *vote);
      spec = m.spec;
    }
    const std::size_t K = ds.num_classes();
    const std::vector<std::size_t> unscored = unlabelled_episodes(sizes);
    std::printf("# %s on %s%s\n\n", spec.c_str(), data->c_str(), ds.is_simulated() ? "  [SIMULATED DATA]" : "");
    if (image) std::printf("weights: %s\n", weights_source.c_str());
    const std::string over = *vote ? ", last " + std::to_string(*vote) : "";
    std::printf("balanced accuracy %.3f (%ss, %lld), %.3f (episodes, %s%s, %lld)\n", ev.reading.balanced_accuracy(),
                unit.c_str(), static_cast<long long>(ev.reading.total()), ev.episode.balanced_accuracy(),
                episode_rule_name(ev.rule), over.c_str(), static_cast<long long>(ev.episode.total()));
    std::printf("accuracy %.3f (%ss), %.3f (episodes, %s)\n", ev.reading.accuracy(), unit.c_str(), ev.episode.accuracy(),
                episode_rule_name(ev.rule));
    std::printf("episodes by rule (balanced accuracy / accuracy):");
    for (EpisodeRule r : kAllEpisodeRules)
      std::printf(" %s %.3f / %.3f", episode_rule_name(r), ev.episode_by_rule[std::size_t(r)].balanced_accuracy(),
                  ev.episode_by_rule[std::size_t(r)].accuracy());
    std::printf("\n");
    if (!unscored.empty()) {
      std::printf("not scored: %zu of %zu episodes have no labelled %s: %s\n", unscored.size(), ds.num_episodes(),
                  unit.c_str(), episode_list(unscored).c_str());
    }
    std::printf("\n");
    std::printf("%s\n", confusion_markdown(ev.reading.normalised(), ds.classes).c_str());
    std::printf("| class | %ss correct / total | accuracy |\n|---|---|---|\n", unit.c_str());
    const auto rec = ev.reading.recall();
    for (std::size_t k = 0; k < K; ++k) {
      // A class with no labelled reading here has no accuracy (and no part in
      // the balanced accuracy): '-', not a 0.000 that reads as all wrong.
      char acc[16] = "-";
      if (ev.reading.support(k) > 0) std::snprintf(acc, sizeof acc, "%.3f", rec[k]);
      std::printf("| %s | %lld / %lld | %s |\n", ds.classes[k].c_str(), static_cast<long long>(ev.reading.at(k, k)),
                  static_cast<long long>(ev.reading.support(k)), acc);
    }
    if (!json->empty()) {
      nlohmann::json j;
      j["model"] = *model;
      j["spec"] = spec;
      j["data"] = *data;
      j["simulated"] = ds.is_simulated();
      j["classes"] = ds.classes;
      j["sample"] = unit;  // what "reading" (the first level) scores
      if (image) j["weights_source"] = weights_source;
      auto level = [&](const ConfusionMatrix& c) {
        nlohmann::json l;
        l["balanced_accuracy"] = c.balanced_accuracy();
        l["accuracy"] = c.accuracy();
        l["confusion_counts"] = nlohmann::json::array();
        const auto nm = c.normalised();
        l["confusion_normalised"] = nlohmann::json::array();
        for (std::size_t t = 0; t < K; ++t) {
          l["confusion_counts"].push_back(std::vector<int64_t>(c.counts.begin() + long(t * K), c.counts.begin() + long((t + 1) * K)));
          l["confusion_normalised"].push_back(std::vector<double>(nm.begin() + long(t * K), nm.begin() + long((t + 1) * K)));
        }
        return l;
      };
      j["reading"] = level(ev.reading);
      j["episode"] = level(ev.episode);
      j["episode"]["rule"] = episode_rule_name(ev.rule);
      j["episode"]["vote"] = vote_span_json(*vote);  // the span voted over
      for (EpisodeRule r : kAllEpisodeRules) {
        const auto& c = ev.episode_by_rule[std::size_t(r)];
        j["episode"]["by_rule"][episode_rule_name(r)] = {{"balanced_accuracy", c.balanced_accuracy()},
                                                         {"accuracy", c.accuracy()}};
      }
      j["episodes"] = episode_outcomes_json(ev.episodes);
      j["episodes_not_scored"] = unscored;
      write_text_atomic(*json, j.dump(2) + "\n");
    }
    note_rate_mismatch("evaluate", trained, ds.rate_hz, *model, *data);  // after the work, as every note
  });
}

}  // namespace plies::cli
