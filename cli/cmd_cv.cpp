// plies cv --model SPEC data.h5 [--folds N] [--scheme ...] [--json FILE] [--report DIR]
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "cli/commands.hpp"
#include "cli/deep_options.hpp"
#include "models/classical.hpp"
#include "models/deep_spec.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/metrics.hpp"
#include "src/plot.hpp"
#include "train/cv.hpp"
#include "train/fold.hpp"
#include "train/image_trainer.hpp"

namespace plies::cli {

void add_cv(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "cv",
      "Cross-validate a model (classical or deep) with episode-grouped splits (no reading of a test episode reaches\n"
      "training or the scaler). Prints balanced accuracy (mean +- std over folds) at reading and episode level\n"
      "(every --rule; the chosen one marked \"reported\"), the average normalised confusion matrix, per-class accuracy and the\n"
      "episodes decided wrong.\n"
      "Examples:\n"
      "  plies cv --model knn:k=10,weights=distance data.h5 --folds 100 --scheme paper\n"
      "  plies cv --model knn data.h5 --scheme group-kfold --folds 5 --group-column cloth --json cv.json\n"
      "  plies cv --model knn:k=10,weights=distance data.h5 --report reports/knn\n"
      "  plies cv --model knn data.h5 --rule mode --vote 160   (episodes decided as plies run and the policy do)\n"
      "  plies cv --model cnn-lstm:conv=4,hidden=256,rnn=2 data.h5 --scheme stratified-group-kfold --folds 5\n"
      "  plies cv --model resnet18:input=56 camera.h5 --folds 3 --epochs 6\n"
      "resnet18 (the image baseline) scores camera frames (the first level) and episodes on the same episode-grouped\n"
      "splits as the tactile models: same --seed and --scheme, same test episodes (docs/image-baseline.md).");
  auto data = std::make_shared<std::string>();
  auto opt = std::make_shared<CvOptions>();
  auto scheme = std::make_shared<std::string>("paper");
  auto folds = std::make_shared<std::size_t>(0);
  auto json = std::make_shared<std::string>();
  auto report = std::make_shared<std::string>();
  auto deep = std::make_shared<DeepTrainOptions>();
  sub->add_option("--model", opt->spec,
                  "Model SPEC: knn[:k=5,weights=uniform|distance,algorithm=auto|brute|tree], svm, logreg, forest,\n"
                  "mlp, cnn, lstm, bilstm, gru, cnn-lstm, cnn-gru (docs/deep-models.md),\n"
                  "resnet18[:input=224,epochs=30,batch=64,lr=0.001,weights=FILE] (camera frames; docs/image-baseline.md)")
      ->required();
  sub->add_option("DATA", *data, "Dataset file (.h5)")->required();
  sub->add_option("--folds", *folds, "Folds (paper: random splits); default 100 for paper, 5 otherwise")
      ->check(whole_number(1, kMaxFolds));
  sub->add_option("--scheme", *scheme, "paper | group-kfold | stratified-group-kfold")->capture_default_str();
  sub->add_option("--train-frac", opt->split.train_frac, "paper: fraction of each class's episodes (groups) to train on")
      ->capture_default_str();
  sub->add_option("--seed", opt->split.seed, "Seed of the splits and the models")->capture_default_str()->check(whole_number(0));
  sub->add_option("--group-column", opt->group_column,
                  "Group episodes by: episode, groups (stored), or a per-episode metadata column; default: the stored "
                  "groups if the data has them, else episode");
  sub->add_option("--threads", opt->threads, "Worker threads (folds run in parallel); 0 = all cores")
      ->capture_default_str()->check(thread_count());
  sub->add_option("--json", *json, "Write the full result as JSON to FILE")->check(json_file());
  sub->add_option("--report", *report, "Write report.md, cv.json and confusion heatmaps (PNG) into DIR")->check(non_empty_path());
  add_rule_option(sub, opt->rule);
  add_vote_option(sub, opt->vote_window);
  add_deep_train_options(sub, *deep, false);
  auto weights = std::make_shared<std::string>();
  add_image_train_options(sub, *weights);
  sub->callback([=] {
    std::vector<NamedPath> outputs = {{"--json", *json}};
    if (!report->empty()) {
      check_output_folder("--report", *report);
      for (const char* f : {"report.md", "cv.json", "confusion.png", "confusion_episode.png"})
        outputs.push_back({"--report", (std::filesystem::path(*report) / f).string()});
    }
    check_outputs_spare_inputs(outputs, {*data, *weights}, false);  // --report DIR is made
    check_outputs_spare_inputs({{"--json", *json}}, {});             // --json's folder must exist
    opt->split.scheme = parse_split_scheme(*scheme);
    opt->split.folds = *folds ? *folds : (opt->split.scheme == SplitScheme::Paper ? 100 : 5);
    check_model_spec(opt->spec);
    if (opt->threads < 0) throw UsageError("--threads must be >= 0");
    const ModelSpec ms = ModelSpec::parse(opt->spec);
    if (!weights->empty() && !is_image_model(ms.name))
      throw UsageError("--weights is for resnet18 (torchvision weights); " + ms.name + " has none to load");
    const bool image = is_image_model(ms.name);
    refuse_vote_for_image(image, opt->vote_window);
    const auto io = std::make_shared<ImageTrainOptions>(image ? image_train_options(sub, ms, *deep, *weights)
                                                              : ImageTrainOptions{});
    if (!image && !is_deep_model(ms.name)) refuse_deep_options(sub, ms.name);
    const Dataset ds = read_dataset(*data);
    if (image) {
      require_frames(ds, *data);
      opt->sample = "frame";
      io->progress = opt->progress;
      const int threads = opt->threads;
      const std::string spec = opt->spec;
      const EpisodeRule rule = opt->rule;
      opt->fold_fn = [&ds, spec, threads, io, rule](const Split& s, uint64_t seed) {
        return run_fold(ds, spec, s, seed, threads, DeepTrainOptions{}, rule, io.get()).eval;
      };
    } else if (is_deep_spec(opt->spec)) {
      deep->progress = opt->progress;
      deep->group_column = opt->group_column;  // early stopping grouped as the CV around it
      const int threads = opt->threads;
      const std::string spec = opt->spec;
      const EpisodeRule rule = opt->rule;
      const std::size_t vote = opt->vote_window;
      opt->fold_fn = [&ds, spec, threads, deep, rule, vote](const Split& s, uint64_t seed) {
        return run_fold(ds, spec, s, seed, threads, *deep, rule, nullptr, vote).eval;
      };
    }
    CvResult r = run_cv(ds, *opt);
    r.data = *data;
    note_classes_in_one_group("cv", ds, opt->group_column);
    const std::string md = cv_markdown(r);
    std::fputs(md.c_str(), stdout);
    const auto j = cv_json(r);
    if (!json->empty()) write_text_atomic(*json, j.dump(2) + "\n");
    if (!report->empty()) {
      std::error_code ec;
      std::filesystem::create_directories(*report, ec);
      if (ec) throw Error(*report + ": cannot create report folder (" + ec.message() + ")");
      // report.md goes first and comes back last: a report.md is never beside
      // the figures or cv.json of another run (a killed run leaves none).
      std::filesystem::remove(*report + "/report.md", ec);
      const std::size_t K = ds.num_classes();
      const std::string tag = r.simulated ? " [SIMULATED]" : "";
      plot::write_heatmap(*report + "/confusion.png", matrix_rows(r.confusion, K), ds.classes, ds.classes,
                          r.options.spec + ": " + r.options.sample + "s, mean of " + std::to_string(r.folds.size()) + " folds" + tag);
      plot::write_heatmap(*report + "/confusion_episode.png", matrix_rows(r.episode_confusion, K), ds.classes,
                          ds.classes, r.options.spec + ": episodes (" + episode_rule_name(r.options.rule) + ")" + tag);
      write_text_atomic(*report + "/cv.json", j.dump(2) + "\n");
      write_text_atomic(*report + "/report.md",
                 md + "\n![" + r.options.sample + "-level confusion](confusion.png)\n\n![episode-level confusion](confusion_episode.png)\n");
      std::printf("\nreport: %s/report.md\n", report->c_str());
    }
  });
}

}  // namespace plies::cli
