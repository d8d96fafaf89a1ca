#include "reproduce/pipeline.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "datasets/simulator.hpp"
#include "infer/classical.hpp"
#include "infer/engine.hpp"
#include "policy/experiment.hpp"
#include "policy/policies.hpp"
#include "policy/reference_tables.hpp"
#include "policy/trial_world.hpp"
#include "reproduce/image_classifier.hpp"
#include "reproduce/report.hpp"
#include "reproduce/sweeps.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/metrics.hpp"
#include "src/plot.hpp"
#include "src/splits.hpp"
#include "train/cv.hpp"
#include "train/image_trainer.hpp"
#include "train/sweep.hpp"

namespace plies::reproduce {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr const char* kKnnSpec = "knn:k=10,weights=distance";

// Table 3.1 (REFERENCE.md; thesis Table 3.1).
constexpr double kRefBacc = 0.84, kRefBaccStd = 0.06;
const std::vector<double> kRefConfusion = {1.000, 0.000, 0.000, 0.000,  //
                                           0.000, 0.999, 0.000, 0.001,  //
                                           0.030, 0.003, 0.866, 0.100,  //
                                           0.128, 0.256, 0.138, 0.478};

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%d %H:%M:%S UTC", &tm);
  return b;
}

void make_dirs(const fs::path& p) {
  std::error_code ec;
  fs::create_directories(p, ec);
  if (ec) throw Error(p.string() + ": cannot create folder (" + ec.message() + ")");
}

nlohmann::json parse_json(const std::string& text, const char* what) {
  try {
    return nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    throw Error(std::string(what) + " gave invalid JSON: " + e.what());
  }
}

struct StepTime {
  std::string name, what;
  double seconds = 0;
};

// Prints "[k/N] name: what (12.3 s)" and records it.
class Steps {
 public:
  explicit Steps(std::size_t total) : total_(total) {}
  void done(const std::string& name, const std::string& what, Clock::time_point t0) {
    steps_.push_back({name, what, seconds_since(t0)});
    std::printf("[%zu/%zu] %s: %s (%.1f s)\n", steps_.size(), total_, name.c_str(), what.c_str(),
                steps_.back().seconds);
    std::fflush(stdout);
  }
  const std::vector<StepTime>& all() const { return steps_; }

 private:
  std::size_t total_;
  std::vector<StepTime> steps_;
};

// One run: each step a method, in the order it prints them; what a later
// step needs is a member.
class Pipeline {
 public:
  explicit Pipeline(const Options& o) : o_(o), out_(o.out), work_(out_ / ".work"), steps_(7) {}

  void run() {
    prepare_folders();
    simulate();
    table31();
    sweeps();
    deploy();
    image_baseline();
    trials();
    report();
    publish();
  }

 private:
  const Options& o_;
  const fs::path out_, work_;
  const Clock::time_point t_all_ = Clock::now();
  Steps steps_;
  nlohmann::json summary_;
  SimConfig sim_cfg_;
  std::vector<Dataset> data_;  // reproduce_cloths() order; data_[0] the training cloth
  std::string data_md_;
  CvResult cv_;
  std::string t31_md_;
  std::vector<SweepOutcome> sweeps_;
  Split deploy_split_;
  std::shared_ptr<const EngineModel> engine_model_;
  std::string cross_cloth_md_;
  CameraOptions camera_;
  std::shared_ptr<const ImageModel> image_model_;
  std::string image_md_;
  std::vector<std::string> methods_;
  std::vector<TrialTable> tables_;
  Verdict belief_, image_;
  policy::FrameStats frames_;  // the image classifier inside the trials' loop

  const Dataset& gray() const { return data_[0]; }
  bool ref_shape() const { return gray().num_classes() == 4; }

  // DIR/.work: keep only the sweeps of this run's grids (resumable); everything else is redone.
  void prepare_folders() {
    if (fs::exists(out_) && !fs::is_directory(out_)) throw UsageError("-o " + o_.out + ": exists and is not a folder");
    make_dirs(out_);
    std::set<std::string> keep_sweeps;
    for (const auto& t : sweep_tables()) keep_sweeps.insert(sweep_config(t, o_.quick, o_.seed).name);
    if (o_.fresh) fs::remove_all(work_);
    if (fs::exists(work_)) {
      for (const auto& e : fs::directory_iterator(work_))
        if (e.path().filename() != "sweeps") fs::remove_all(e.path());
      if (fs::exists(work_ / "sweeps"))
        for (const auto& e : fs::directory_iterator(work_ / "sweeps"))
          if (!keep_sweeps.count(e.path().filename().string())) fs::remove_all(e.path());
    }
    for (const char* d : {"data", "models", "figures", "table3.1", "sweeps"}) make_dirs(work_ / d);
    // The sweeps of a finished earlier run in DIR: resumed like an interrupted
    // one (only for the same grid and the same data; fresh: never).
    if (!o_.fresh)
      for (const auto& name : keep_sweeps)
        if (!fs::exists(work_ / "sweeps" / name) && fs::exists(out_ / "sweeps" / name / "results.jsonl"))
          fs::copy(out_ / "sweeps" / name, work_ / "sweeps" / name, fs::copy_options::recursive);

    std::printf("plies reproduce%s -> %s [SIMULATED DATA throughout; seed %llu, %d trials per cell]\n",
                o_.quick ? " --quick" : "", o_.out.c_str(), static_cast<unsigned long long>(o_.seed), o_.trials);
    std::fflush(stdout);
    summary_ = {{"command", o_.command()}, {"simulated", true},        {"quick", o_.quick},
                {"seed", o_.seed},         {"trials_per_cell", o_.trials}, {"started", utc_now()}};
  }

  // 1. Data: the training cloth and the two unseen cloths at the reference scale.
  void simulate() {
    const auto t0 = Clock::now();
    sim_cfg_ = load_sim_config();
    const auto& cloths = reproduce_cloths();
    camera_.width = o_.camera_width_used();
    const bool camera = !o_.skip_images;
    std::ostringstream md;
    md << "| cloth | file | episodes | readings | labelled readings | frames | command |\n|---|---|---|---|---|---|---|\n";
    for (std::size_t i = 0; i < cloths.size(); ++i) {
      SimOptions so;
      so.cloth = cloths[i];
      so.seed = o_.seed + i;  // own noise per cloth; each file is `plies simulate --cloth C --seed S+i`
      so.threads = o_.threads;
      so.progress = !o_.quiet;
      so.command = "plies simulate --cloth " + so.cloth + " --seed " + std::to_string(so.seed);
      if (camera) {
        so.camera = true;
        so.camera_options = camera_;
        so.command += " --camera --camera-width " + std::to_string(camera_.width);
      }
      data_.push_back(simulate_dataset(sim_cfg_, so));
      write_dataset(data_.back(), (work_ / "data" / (cloths[i] + ".h5")).string());
      std::size_t labelled = 0;
      for (auto n : labelled_sizes(data_.back())) labelled += n;
      md << "| " << cloths[i] << " | `data/" << cloths[i] << ".h5` | " << data_.back().num_episodes() << " | "
         << data_.back().num_readings() << " | " << labelled << " | " << data_.back().frames.size() << " | `"
         << so.command << "` |\n";
    }
    data_md_ = md.str();
    std::string what = "3 cloths, " + std::to_string(gray().num_episodes()) + " episodes each";
    if (camera)
      what += ", webcam " + std::to_string(camera_.width) + " x " + std::to_string(camera_.height()) + " (" +
              std::to_string(gray().frames.size()) + " gray frames)";
    steps_.done("simulate", what + " [SIMULATED]", t0);
  }

  // 2. Table 3.1: kNN under the paper protocol.
  void table31() {
    const auto t0 = Clock::now();
    CvOptions cvo;
    cvo.spec = kKnnSpec;
    cvo.split.scheme = SplitScheme::Paper;
    cvo.split.folds = o_.quick ? 20 : 100;
    cvo.split.train_frac = 0.8;
    cvo.split.seed = o_.seed;
    cvo.threads = o_.threads;
    cvo.progress = !o_.quiet;
    cv_ = run_cv(gray(), cvo);
    cv_.data = "data/gray_towel.h5";
    const std::size_t K = gray().num_classes();
    const auto& classes = gray().classes;
    write_text_atomic((work_ / "table3.1" / "cv.json").string(), cv_json(cv_).dump(2) + "\n");
    write_text_atomic((work_ / "table3.1" / "cv.md").string(), cv_markdown(cv_));
    plot::write_heatmap((work_ / "figures" / "confusion.png").string(), matrix_rows(cv_.confusion, K), classes, classes,
                        "plies kNN, mean of " + std::to_string(cv_.folds.size()) + " paper splits [SIMULATED]");
    if (ref_shape())
      plot::write_heatmap((work_ / "figures" / "confusion_reference.png").string(), matrix_rows(kRefConfusion, 4),
                          classes, classes, "reference work, Table 3.1 (real ReSkin data)");
    std::ostringstream t31;
    t31 << "| | balanced accuracy (readings, mean +- std over splits) | splits |\n|---|---|---|\n"
        << "| plies kNN [SIMULATED] | " << fmt2("%.3f +- %.3f", cv_.balanced_accuracy.mean, cv_.balanced_accuracy.std)
        << " | " << cv_.folds.size() << " |\n"
        << "| reference work | " << fmt2("%.2f +- %.2f", kRefBacc, kRefBaccStd) << " | 100 |\n\n"
        << "plies (average normalised confusion matrix, readings, SIMULATED):\n\n"
        << confusion_markdown(cv_.confusion, classes) << "\nReference work (Table 3.1):\n\n"
        << (ref_shape() ? confusion_markdown(kRefConfusion, classes) : std::string("(class count differs)\n"));
    t31_md_ = t31.str();
    std::printf("\n## Table 3.1: %s, paper protocol, %zu splits [SIMULATED]\n\n%s\n", kKnnSpec, cv_.folds.size(),
                t31_md_.c_str());
    summary_["table3.1"] = {
        {"balanced_accuracy", {cv_.balanced_accuracy.mean, cv_.balanced_accuracy.std}},
        {"episode_balanced_accuracy", {cv_.episode_balanced_accuracy.mean, cv_.episode_balanced_accuracy.std}},
        {"splits", cv_.folds.size()},
        {"confusion", cv_.confusion},
        {"reference", {{"balanced_accuracy", {kRefBacc, kRefBaccStd}}, {"confusion", kRefConfusion}}}};
    steps_.done("table3.1", "kNN, " + std::to_string(cv_.folds.size()) + " paper splits, balanced accuracy " +
                                fmt2("%.3f +- %.3f", cv_.balanced_accuracy.mean, cv_.balanced_accuracy.std),
                t0);
  }

  // 3. Tables 3.4-3.6: the deep ablation sweeps.
  void sweeps() {
    const auto t0 = Clock::now();
    const SweepStepOptions so{o_.quick, o_.seed, o_.threads, !o_.quiet};
    for (const auto& table : o_.skip_sweeps ? std::vector<std::string>{} : sweep_tables()) {
      sweeps_.push_back(run_table_sweep(gray(), table, so, work_ / "sweeps", sweeps_));
      const auto& sw = sweeps_.back();
      std::printf("\n%s\n(%zu jobs: %zu resumed from an earlier run, %zu taken over from an earlier table; %.1f s)\n",
                  sweep_markdown(sw.config, sw.rows, gray().is_simulated()).c_str(), sw.rows.size(), sw.resumed,
                  sw.reused, sw.seconds);
      std::fflush(stdout);
    }
    std::size_t jobs = 0, failed = 0;
    nlohmann::json js = nlohmann::json::object();
    for (const auto& sw : sweeps_) {
      jobs += sw.rows.size();
      for (const auto& r : sw.rows) failed += r.value("status", "") != "ok";
      js[sw.dir_name] = {{"config", sw.config.to_json()}, {"seconds", sw.seconds}, {"jobs", sw.rows.size()}};
    }
    summary_["sweeps"] = js;
    steps_.done("sweeps",
                o_.skip_sweeps ? std::string("skipped (--skip-sweeps)")
                               : "Tables 3.4-3.6, " + std::to_string(jobs) + " jobs (" + std::to_string(failed) + " failed)",
                t0);
  }

  // 4. The deployed kNN: 95 % of the gray episodes (paper-scheme split),
  // saved, loaded as an engine model; then on the held-out gray episodes and
  // every episode of the unseen cloths (cross-cloth).
  void deploy() {
    const auto t0 = Clock::now();
    const auto& cloths = reproduce_cloths();
    const std::size_t K = gray().num_classes();
    deploy_split_ = train_split(gray(), labelled_sizes(gray()), 0.95, o_.seed);
    const ClassicalModel knn =
        fit_classical_model(gray(), deploy_split_.train, kKnnSpec, o_.seed, o_.threads > 0 ? o_.threads : 1);
    const std::string model_path = (work_ / "models" / "knn.plies").string();
    save_classical_model(knn, model_path);
    engine_model_ = EngineModel::load(model_path);
    if (engine_model_->classes != gray().classes)
      throw Error(model_path + ": the engine read other classes than were trained");
    std::ostringstream xc;
    xc << "| data | episodes | balanced accuracy (readings) | balanced accuracy (episodes, "
       << episode_rule_name(kDefaultEpisodeRule) << "; mode) |\n"
       << "|---|---|---|---|\n";
    nlohmann::json xcj = nlohmann::json::array();
    for (std::size_t i = 0; i < data_.size(); ++i) {
      std::vector<std::size_t> eps;
      if (i == 0) {
        eps = deploy_split_.test;
      } else {
        check_model_matches(knn, data_[i], model_path, "data/" + cloths[i] + ".h5");
        const auto sizes = labelled_sizes(data_[i]);
        for (std::size_t e = 0; e < data_[i].num_episodes(); ++e)
          if (sizes[e]) eps.push_back(e);
      }
      const Evaluation ev = evaluate_classical(knn, data_[i], eps);
      const std::string name = i == 0 ? "gray_towel, held-out 5 % (training cloth)" : cloths[i] + " (unseen, all)";
      xc << "| " << name << " | " << eps.size() << " | " << fmt("%.3f", ev.reading.balanced_accuracy()) << " | "
         << fmt("%.3f", ev.episode.balanced_accuracy()) << "; "
         << fmt("%.3f", ev.episode_by_rule[std::size_t(EpisodeRule::Mode)].balanced_accuracy()) << " |\n";
      xcj.push_back({{"data", cloths[i]},
                     {"episodes", eps.size()},
                     {"reading_balanced_accuracy", ev.reading.balanced_accuracy()},
                     {"episode_balanced_accuracy", ev.episode.balanced_accuracy()},
                     {"confusion", ev.reading.normalised()}});
      if (i > 0)
        plot::write_heatmap((work_ / "figures" / ("confusion_" + cloths[i] + ".png")).string(),
                            matrix_rows(ev.reading.normalised(), K), gray().classes, gray().classes,
                            "deployed kNN (gray_towel) on " + cloths[i] + " [SIMULATED]");
    }
    cross_cloth_md_ = xc.str();
    summary_["cross_cloth"] = xcj;
    summary_["deployed_model"] = {{"path", "models/knn.plies"},
                                  {"spec", knn.spec},
                                  {"train_episodes", deploy_split_.train.size()},
                                  {"held_out_episodes", deploy_split_.test.size()}};
    std::printf("\n## Cross-cloth: the deployed kNN (95 %% of gray_towel's episodes) [SIMULATED]\n\n%s\n",
                cross_cloth_md_.c_str());
    steps_.done("deploy", "kNN on " + std::to_string(deploy_split_.train.size()) + " of " +
                              std::to_string(gray().num_episodes()) + " gray episodes, models/knn.plies, engine kind " +
                              engine_model_->kind,
                t0);
  }

  // 5. The image baseline: ResNet-18 on the gray frames of the deployed
  // kNN's training episodes (the reference trains both on the same
  // episodes), scored on the held-out gray episodes and the unseen cloths.
  void image_baseline() {
    const auto t0 = Clock::now();
    if (o_.skip_images) {
      summary_["image_baseline"] = {{"skipped", "--skip-images"}};
      steps_.done("images", "skipped (--skip-images)", t0);
      return;
    }
    const auto& cloths = reproduce_cloths();
    const std::string model_rel = "models/resnet18.plies";
    const std::string model_path = (work_ / model_rel).string();
    ImageTrainOptions io;
    io.epochs = o_.image_epochs_used();
    io.batch = kImageBatch;
    io.lr = 1e-3;
    io.weights = o_.image_weights;
    io.seed = o_.seed;
    io.threads = o_.threads;
    io.progress = !o_.quiet;
    io.label = "resnet18 (gray_towel frames)";
    // One epoch first, to say what the whole will cost; then the rest from
    // the checkpoint (the same weights as one uninterrupted run).
    io.checkpoint = (work_ / "models" / "resnet18.checkpoint").string();
    io.stop_after = 1;
    const auto t_first = Clock::now();
    ImageModel m = train_image_model(gray(), deploy_split_.train, io);
    const double first_s = seconds_since(t_first);
    const int input = m.input;
    std::printf("resnet18: epoch 1 of %d took %.1f s (%s frames, %d x %d input, %d threads); all %d epochs: about "
                "%.1f min\n",
                io.epochs, first_s, m.training.value("train_frames", nlohmann::json(0)).dump().c_str(), input, input,
                m.training.value("threads", 0), io.epochs, first_s * io.epochs / 60.0);
    std::fflush(stdout);
    if (io.epochs > 1) {
      io.stop_after = 0;
      io.resume = true;
      m = train_image_model(gray(), deploy_split_.train, io);
    }
    std::error_code ec;
    fs::remove(io.checkpoint, ec);
    const double train_s = seconds_since(t0);
    save_image_model(m, model_path);
    image_model_ = std::make_shared<const ImageModel>(load_image_model(model_path));

    std::ostringstream tab;
    tab << "| data | episodes | frames | balanced accuracy (frames) | balanced accuracy (episodes, "
        << episode_rule_name(kDefaultEpisodeRule) << "; mode) |\n|---|---|---|---|---|\n";
    nlohmann::json ej = nlohmann::json::array();
    const std::size_t K = gray().num_classes();
    for (std::size_t i = 0; i < data_.size(); ++i) {
      const std::string data_rel = "data/" + cloths[i] + ".h5";
      std::vector<std::size_t> eps;
      if (i == 0) {
        eps = deploy_split_.test;
      } else {
        check_image_model_matches(*image_model_, data_[i], model_rel, data_rel);
        const auto n = labelled_frame_counts(data_[i]);
        for (std::size_t e = 0; e < data_[i].num_episodes(); ++e)
          if (n[e]) eps.push_back(e);
      }
      const Evaluation ev = evaluate_image(*image_model_, data_[i], eps, kDefaultEpisodeRule, data_rel, o_.threads);
      const std::string name = i == 0 ? "gray_towel, held-out 5 % (training cloth)" : cloths[i] + " (unseen, all)";
      tab << "| " << name << " | " << eps.size() << " | " << ev.reading.total() << " | "
          << fmt("%.3f", ev.reading.balanced_accuracy()) << " | " << fmt("%.3f", ev.episode.balanced_accuracy())
          << "; " << fmt("%.3f", ev.episode_by_rule[std::size_t(EpisodeRule::Mode)].balanced_accuracy()) << " |\n";
      ej.push_back({{"data", cloths[i]},
                    {"episodes", eps.size()},
                    {"frame_balanced_accuracy", ev.reading.balanced_accuracy()},
                    {"episode_balanced_accuracy", ev.episode.balanced_accuracy()},
                    {"confusion", ev.reading.normalised()}});
      plot::write_heatmap((work_ / "figures" / ("confusion_resnet18_" + cloths[i] + ".png")).string(),
                          matrix_rows(ev.reading.normalised(), K), gray().classes, gray().classes,
                          "ResNet-18 (gray_towel frames) on " + cloths[i] + (i == 0 ? " held out" : "") +
                              ", frames [SIMULATED]");
    }
    const auto& tr = image_model_->training;
    const double per_epoch = train_s / std::max(1, tr.value("epochs_run", io.epochs));
    // The full recipe's cost: an epoch scales with the input's pixels (the
    // frame count does not change with the camera's width).
    const double full_scale = std::pow(224.0 / double(input), 2.0);
    std::ostringstream md;
    md << "Trained on the labelled frames of the same " << deploy_split_.train.size() << " gray_towel episodes as the "
       << "deployed kNN (" << tr.value("train_frames", 0) << " frames to fit, " << tr.value("val_frames", 0)
       << " to pick the best epoch on " << tr.value("val_episodes", 0) << " of those episodes), scored on the "
       << "held-out gray episodes and every episode of the unseen cloths. Sizes";
    if (o_.quick) md << " (**--quick: smaller than the reference's**)";
    md << ": webcam " << camera_.width << " x " << camera_.height() << " (the reference: 640 x 480), crop "
       << image_model_->crop << " px around the sensor resized to " << image_model_->resize << ", input " << input
       << " x " << input << " (the reference: 360 -> 224), " << tr.value("epochs_run", 0) << " of " << io.epochs
       << " epochs (the reference: 30; best epoch " << tr.value("best_epoch", 0) << "), batch " << io.batch
       << ", Adam lr 1e-3, random crops and horizontal flips; weights " << image_model_->weights_source
       << " (the reference: ImageNet-pretrained). Training took " << fmt("%.1f", train_s) << " s, "
       << fmt("%.1f", per_epoch) << " s per epoch ("
       // A model read back from its file has no throughput (the file keeps no
       // wall-clock figures, so a rerun writes the same bytes): none is shown.
       << (tr.contains("images_per_s") ? fmt("%.0f", tr["images_per_s"].get<double>()) + " images/s, " : std::string())
       << tr.value("threads", 0) << " threads)";
    if (input != 224)
      md << "; the reference recipe (input 224) costs about " << fmt("%.0f", full_scale)
         << " x as much per epoch, about " << fmt("%.0f", per_epoch * full_scale * 30 / 60.0)
         << " min for its 30 epochs here";
    md << ". Model: `" << model_rel << "`.\n\n" << tab.str() << "\n"
       << "| gray_towel (held out) | white_towel | patterned_cloth |\n|---|---|---|\n"
       << "| ![gray](figures/confusion_resnet18_gray_towel.png) | ![white](figures/confusion_resnet18_white_towel.png) "
          "| ![patterned](figures/confusion_resnet18_patterned_cloth.png) |\n";
    image_md_ = md.str();
    summary_["image_baseline"] = {{"model", model_rel},
                                  {"camera_width", camera_.width},
                                  {"camera_height", camera_.height()},
                                  {"crop", image_model_->crop},
                                  {"input", input},
                                  {"epochs", io.epochs},
                                  {"epochs_run", tr.value("epochs_run", 0)},
                                  {"batch", io.batch},
                                  {"weights", image_model_->weights_source},
                                  {"train_seconds", train_s},
                                  {"seconds_per_epoch", per_epoch},
                                  {"images_per_s", tr.value("images_per_s", 0.0)},
                                  {"evaluation", ej}};
    std::printf("\n## The image baseline: ResNet-18 on the webcam frames [SIMULATED]\n\n%s\n", image_md_.c_str());
    steps_.done("images",
                "resnet18 on " + std::to_string(tr.value("train_frames", 0)) + " gray frames, " +
                    std::to_string(camera_.width) + " x " + std::to_string(camera_.height()) + ", input " +
                    std::to_string(input) + ", " + std::to_string(tr.value("epochs_run", 0)) + " epochs, " +
                    fmt("%.1f", per_epoch) + " s per epoch",
                t0);
  }

  // 6. Tables 3.2 / 3.3: every method x cloth x layers.
  void trials() {
    const auto t0 = Clock::now();
    const policy::TrialWorldParams wp;
    const policy::PolicyParams pp = policy::policy_params_for(sim_cfg_, wp);
    policy::CellSensors sensors;
    sensors.tactile = engine_model_;
    if (image_model_) {
      sensors.image = resnet_classifier_factory(image_model_, "models/resnet18.plies");
      sensors.camera = camera_for(*image_model_, "models/resnet18.plies");
    }
    methods_.clear();
    for (const auto& m : policy::policy_names())
      if (image_model_ || policy::policy_sense(m) != policy::Sense::Image) methods_.push_back(m);
    nlohmann::json cells_json = nlohmann::json::array();
    for (const int layers : {1, 2}) {
      TrialTable t;
      t.layers = layers;
      for (const auto& cloth : reproduce_cloths())
        for (const auto& method : methods_) {
          policy::CellSpec spec;
          spec.method = method;
          spec.cloth = cloth;
          spec.layers = layers;
          spec.trials = o_.trials;
          spec.seed = o_.seed;
          spec.threads = o_.threads;
          spec.progress = !o_.quiet;
          policy::CellResult r = policy::run_cell(spec, sensors, sim_cfg_, wp, pp);
          std::printf("  %d layer%s, %-15s %-17s %s (%.1f s", layers, layers > 1 ? "s" : " ", cloth.c_str(),
                      method.c_str(), interval_text(r.successes, r.spec.trials).c_str(), r.wall_s);
          if (r.sense == policy::Sense::Image)
            std::printf("; %llu frames, %.2f ms per frame classified, %.2f rendered",
                        static_cast<unsigned long long>(r.frames.frames), r.frames.classify_ms_per_frame(),
                        r.frames.render_ms_per_frame());
          std::printf(")\n");
          std::fflush(stdout);
          cells_json.push_back(parse_json(policy::cell_json(r, true), "policy::cell_json"));
          t.cells.push_back(std::move(r));
        }
      std::printf("\n## Table 3.%d: grasping %d layer%s, %d trials per cell [SIMULATED]\n\n%s\n", layers + 1, layers,
                  layers > 1 ? "s" : "", o_.trials, trial_table_markdown(t, methods_, not_run_reason()).c_str());
      std::fflush(stdout);
      tables_.push_back(std::move(t));
    }
    const nlohmann::json tj = {{"command", o_.command()},
                               {"simulated", true},
                               {"seed", o_.seed},
                               {"trials_per_cell", o_.trials},
                               {"model", "models/knn.plies"},
                               {"image_model", image_model_ ? nlohmann::json("models/resnet18.plies") : nlohmann::json()},
                               {"methods", methods_},
                               {"cloths", reproduce_cloths()},
                               {"cells", cells_json}};
    write_text_atomic((work_ / "trials.json").string(), tj.dump(1) + "\n");
    image_ = image_verdict(tables_);
    belief_ = belief_verdict(tables_);
    std::printf("%s\n%s\n", image_.markdown.c_str(), belief_.markdown.c_str());
    summary_["tactile_vs_image_unseen"] = image_.json;
    summary_["belief_vs_feedback_2_layers_unseen"] = belief_.json;
    nlohmann::json cells = nlohmann::json::array();
    policy::FrameStats frames;
    for (const auto& t : tables_)
      for (const auto& r : t.cells) {
        const Interval w = wilson_interval(r.successes, r.spec.trials);
        cells.push_back({{"cloth", r.spec.cloth},
                         {"method", r.spec.method},
                         {"layers", t.layers},
                         {"successes", r.successes},
                         {"trials", r.spec.trials},
                         {"wilson95", {w.lo, w.hi}}});
        frames.merge(r.frames);
      }
    summary_["trials"] = cells;
    frames_ = frames;
    if (frames.frames)
      summary_["image_classifier_in_the_loop"] = {{"frames", frames.frames},
                                                  {"attempts", frames.attempts},
                                                  {"classify_ms_per_frame", frames.classify_ms_per_frame()},
                                                  {"render_ms_per_frame", frames.render_ms_per_frame()}};
    steps_.done("trials", std::to_string(tables_[0].cells.size() + tables_[1].cells.size()) + " cells x " +
                              std::to_string(o_.trials) + " trials",
                t0);
  }

  std::string not_run_reason() const { return "--skip-images: no webcam, no image classifier"; }

  // 6. Figures and DIR/.work/report.md.
  void report() {
    const auto t0 = Clock::now();
    std::vector<std::string> plot_methods = methods_;
    for (const auto& rc : policy::kReferenceCells)
      if (std::find(plot_methods.begin(), plot_methods.end(), rc.method) == plot_methods.end())
        plot_methods.push_back(rc.method);
    for (const auto& t : tables_) {
      const std::string f = "success_" + std::to_string(t.layers) + "layer.png";
      plot::write_line_plots((work_ / "figures" / f).string(),
                             {interval_panel(t, plot_methods, false), interval_panel(t, plot_methods, true)}, 2, 820,
                             380);
    }
    for (const auto& sw : sweeps_) {
      // The sweep library draws bars.png (ours with error bars beside the reference's bars).
      const fs::path bars = work_ / "sweeps" / sw.dir_name / "bars.png";
      if (fs::exists(bars))
        fs::copy_file(bars, work_ / "figures" / ("ablation_" + sw.dir_name + ".png"),
                      fs::copy_options::overwrite_existing);
    }
    const std::string md = report_markdown();
    steps_.done("report", "figures and report.md", t0);
    summary_["steps"] = nlohmann::json::array();
    for (const auto& s : steps_.all())
      summary_["steps"].push_back({{"step", s.name}, {"what", s.what}, {"seconds", s.seconds}});
    summary_["total_seconds"] = seconds_since(t_all_);
    write_text_atomic((work_ / "summary.json").string(), summary_.dump(2) + "\n");
    write_text_atomic((work_ / "report.md").string(), md);
  }

  std::string report_markdown() const {
    std::ostringstream md;
    md << "# plies reproduce: every table of the reference work, on SIMULATED data\n\n"
       << "> **Everything here is on SIMULATED data** (the plies physics simulator, docs/simulator.md), not the "
          "reference work's ReSkin recordings or robot. The reference columns are the reference work's real-robot "
          "figures, for orientation: data, sizes and splits differ.\n\n"
       << "- command: `" << o_.command() << "`\n"
       << "- seed: " << o_.seed << "; trials per policy cell: " << o_.trials << "; mode: "
       << (o_.quick ? "--quick (small sweeps, 20 CV splits" : "full (reference sizes, 100 CV splits");
    if (o_.skip_images)
      md << "; no image baseline";
    else
      md << "; webcam " << camera_.width << " x " << camera_.height() << ", ResNet-18 input "
         << (image_model_ ? image_model_->input : 0) << ", " << o_.image_epochs_used() << " epochs";
    md << ")\n"
       << "- started " << summary_["started"].get<std::string>() << " on " << std::thread::hardware_concurrency()
       << " cores\n\n"
       << "## Wall time per step\n\n| step | what | wall time (s) |\n|---|---|---|\n";
    for (const auto& s : steps_.all())
      md << "| " << s.name << " | " << s.what << " | " << fmt("%.1f", s.seconds) << " |\n";
    md << "| report | figures and this file | (see total) |\n"
       << "| total | | " << fmt("%.1f", seconds_since(t_all_)) << " |\n\n";

    md << "## Data [SIMULATED]\n\n" << data_md_ << "\n";

    md << "## Table 3.1: the kNN classifier (" << kKnnSpec << ")\n\n"
       << "Paper protocol: " << cv_.folds.size()
       << " random episode splits, 80 % of each class's episodes to train, scaler fitted on the training split; "
          "reading level (details: `table3.1/cv.md`).\n\n"
       << t31_md_ << "\n"
       << "| plies [SIMULATED] | reference work |\n|---|---|\n| ![plies confusion](figures/confusion.png) | "
       << (ref_shape() ? "![reference confusion](figures/confusion_reference.png)" : "-") << " |\n\n"
       << "### Cross-cloth: the deployed kNN on unseen cloths [SIMULATED]\n\n"
       << "Trained on " << deploy_split_.train.size() << " of " << gray().num_episodes()
       << " gray_towel episodes (95 %, paper-scheme split), evaluated on the held-out gray episodes and on every "
          "episode of the unseen cloths. The reference work reports no offline figure for this; its robot trials "
          "(Tables 3.2 / 3.3) are the cross-cloth test there.\n\n"
       << cross_cloth_md_ << "\n| white_towel | patterned_cloth |\n|---|---|\n"
       << "| ![white](figures/confusion_white_towel.png) | ![patterned](figures/confusion_patterned_cloth.png) |\n\n";

    md << "## Tables 3.4-3.6: deep classifiers (episode-grouped CV on gray_towel)\n\n";
    if (o_.skip_sweeps)
      md << "**Skipped** (`--skip-sweeps`): run `plies reproduce` without it, or `plies sweep --preset table3.4` "
            "(docs/sweeps.md).\n\n";
    else if (o_.quick)
      md << "**--quick sizes**: every hidden size is the reference's divided by " << kQuickHiddenDivisor
         << " (hidden " << quick_hidden(256) << " for 256; Table 3.6 " << quick_hidden(128) << "/" << quick_hidden(256)
         << "/" << quick_hidden(512) << " for 128/256/512), " << sweeps_[0].config.split.folds << " folds, "
         << sweeps_[0].config.seeds.size() << " seed, at most " << sweeps_[0].config.train.epochs
         << " epochs. These are small runs: a test fold holds 2 to 4 episodes per class, so differences under "
            "about 0.15 mean nothing.\n\n";
    if (!o_.skip_sweeps)
      md << "Our columns: balanced accuracy, mean +- std over folds and seeds. The reference column is the reference "
            "work's test accuracy at its own sizes and split (real data). A cell shared by two tables (same SPEC, "
            "same splits) is run once and its rows taken over.\n\n";
    for (const auto& sw : sweeps_) {
      std::string t = sweep_markdown(sw.config, sw.rows, gray().is_simulated());
      if (t.rfind("## ", 0) == 0) t = "#" + t;  // one level below this section
      md << t << "\n![" << sw.dir_name << " bars: ours (SIMULATED) beside the reference](figures/ablation_"
         << sw.dir_name << ".png)\n\nRaw rows: `sweeps/" << sw.dir_name << "/results.jsonl`; "
         << fmt("%.1f", sw.seconds) << " s";
      if (sw.resumed) md << "; " << sw.resumed << " of " << sw.rows.size() << " jobs resumed from an earlier run";
      md << ".\n\n";
    }

    md << "## The image baseline: ResNet-18 on the webcam frames [SIMULATED]\n\n";
    if (image_model_)
      md << image_md_ << "\n";
    else
      md << "**Skipped** (`--skip-images`): no webcam frames, no ResNet-18, no image methods in Tables 3.2 / 3.3; "
            "run `plies reproduce` without it.\n\n";

    md << "## Tables 3.2 / 3.3: grasp policies [SIMULATED trial world]\n\n"
       << "Every method of plies (" << methods_.size() << ") on every cloth, " << o_.trials
       << " simulated trials per cell, at most T = 10 attempts. The tactile methods read the engine with the "
          "deployed kNN (`models/knn.plies`), the vote's mode over the hold's 160 predictions";
    if (image_model_)
      md << "; the image methods render each attempt's webcam frames (" << camera_.width << " x " << camera_.height()
         << ", the training camera, about " << fmt("%.0f", frames_.attempts ? double(frames_.frames) / double(frames_.attempts) : 0.0)
         << " frames per hold) and take the mode of the ResNet-18's per-frame predictions (`models/resnet18.plies`; "
         << fmt("%.2f", frames_.classify_ms_per_frame()) << " ms per frame classified inside the loop, a hold's frames "
         << "in one batch on one thread per worker, " << frames_.frames << " frames in all)";
    md << ". Trials are paired: trial i is the same stack for every method. Success with its 95 % Wilson interval; "
          "the reference work ran 10 real trials per cell, so its intervals are wide. Per-trial outcomes: "
          "`trials.json`.\n\n";
    for (const auto& t : tables_) {
      md << "### Table 3." << t.layers + 1 << ": " << t.layers << " layer" << (t.layers > 1 ? "s" : "") << "\n\n"
         << trial_table_markdown(t, methods_, not_run_reason()) << "\n![success rates, " << t.layers
         << " layer(s): plies SIMULATED (left) beside the reference work (right)](figures/success_" << t.layers
         << "layer.png)\n\n";
    }
    md << "## Tactile against images on the unseen cloths (the reference work's question)\n\n"
       << image_.markdown << "\n"
       << "The reference work found tactile feedback better on both unseen cloths (white towel 8 vs 3 of 10 at 1 "
          "layer, 4 vs 0 at 2 layers; patterned cloth 7 vs 2 and 1 vs 0). Here the camera and the cloths are "
          "simulated (docs/simulator.md, \"The camera\"): the answer says how a ResNet-18 trained on one simulated "
          "cloth's frames carries over to the others' looks, not how a real webcam would.\n\n"
       << "## Belief-tactile against feedback-tactile\n\n"
       << belief_.markdown << "\n"
       << "Interval separation is a conservative test; the paired McNemar test uses that both methods met the same "
          "stacks. All of this is the simulated trial world (docs/policy.md): it says how the policies compare "
          "under the simulator's assumptions, not on a robot.\n\n"
       << "## Files\n\n"
       << "- `data/*.h5`: the simulated datasets (with the webcam's frames); `models/knn.plies`: the deployed kNN "
          "(engine file); `models/resnet18.plies`: the image baseline\n"
       << "- `table3.1/cv.json`, `table3.1/cv.md`: the full cross-validation result\n"
       << "- `sweeps/*/`: results.jsonl, results.csv, report.md, bars.png, config.json per table\n"
       << "- `trials.json`: every policy cell with per-trial outcomes; `summary.json`: the headline numbers\n"
       << "- `figures/*.png`\n";
    return md.str();
  }

  // Publish: replace this run's entries in DIR, report.md last. The old
  // report.md goes first: a report.md is never beside entries of another run
  // (a run killed while publishing leaves none; the same command again
  // publishes a whole run).
  void publish() {
    {
      std::error_code ec;
      fs::remove(out_ / "report.md", ec);
      if (ec) throw Error((out_ / "report.md").string() + ": cannot remove the earlier run's report (" + ec.message() + ")");
    }
    std::vector<fs::path> entries;
    for (const auto& e : fs::directory_iterator(work_))
      if (e.path().filename() != "report.md") entries.push_back(e.path());
    entries.push_back(work_ / "report.md");
    for (const auto& p : entries) {
      const fs::path target = out_ / p.filename();
      std::error_code ec;
      fs::remove_all(target, ec);
      fs::rename(p, target, ec);
      if (ec) throw Error(target.string() + ": cannot move the result into place (" + ec.message() + ")");
    }
    fs::remove_all(work_);
    std::printf("\nreport: %s [SIMULATED DATA], total %.1f s\n", (out_ / "report.md").c_str(), seconds_since(t_all_));
  }
};

}  // namespace

std::string Options::command() const {
  std::string c = "plies reproduce";
  if (quick) c += " --quick";
  c += " -o " + out + " --seed " + std::to_string(seed) + " --trials " + std::to_string(trials);
  if (threads) c += " --threads " + std::to_string(threads);
  if (fresh) c += " --fresh";
  if (skip_sweeps) c += " --skip-sweeps";
  if (skip_images) c += " --skip-images";
  if (camera_width) c += " --camera-width " + std::to_string(camera_width);
  if (image_epochs) c += " --image-epochs " + std::to_string(image_epochs);
  if (!image_weights.empty()) c += " --image-weights " + image_weights;
  return c;
}

void check_options(const Options& o) {
  if (o.trials < 1) throw UsageError("--trials must be at least 1, got " + std::to_string(o.trials));
  if (o.trials > 1'000'000) throw UsageError("--trials: at most 1000000");
  if (o.threads < 0) throw UsageError("--threads must be >= 0, got " + std::to_string(o.threads));
  if (o.out.empty()) throw UsageError("-o: empty folder name");
  if (o.camera_width != 0 && (o.camera_width < 32 || o.camera_width > 1920))
    throw UsageError("--camera-width must be 32..1920 pixels, got " + std::to_string(o.camera_width));
  if (o.image_epochs < 0 || o.image_epochs > 1000)
    throw UsageError("--image-epochs must be 1..1000 (0: the mode's default), got " + std::to_string(o.image_epochs));
  if (o.skip_images && (o.camera_width || o.image_epochs || !o.image_weights.empty()))
    throw UsageError("--skip-images leaves out the camera and the ResNet-18: --camera-width, --image-epochs and "
                     "--image-weights have nothing to do");
}

void run(const Options& o) {
  check_options(o);
  if (!o.image_weights.empty()) {
    try {
      check_image_weights(o.image_weights);  // before the hour of work that comes first
    } catch (const Error& e) {
      throw Error(std::string("--image-weights ") + e.what());
    }
  }
  try {
    Pipeline(o).run();
  } catch (const UsageError&) {
    throw;
  } catch (const std::exception& e) {
    throw Error(std::string(e.what()) + " (partial work kept in " + (fs::path(o.out) / ".work").string() +
                "; the same command again resumes the sweeps)");
  }
}

const char* help_text() {
  return "The main job: reproduce every table of the reference work from nothing, in this process, on SIMULATED data.\n"
         "  1. simulate gray_towel (training) and the unseen white_towel and patterned_cloth, with the webcam\n"
         "     (plies simulate --camera) -> DIR/data/*.h5\n"
         "  2. Table 3.1: kNN (knn:k=10,weights=distance) under the paper protocol (100 splits; --quick 20), and\n"
         "     the deployed kNN on the unseen cloths (cross-cloth)\n"
         "  3. Tables 3.4-3.6: the deep ablation sweeps (reference sizes; --quick: hidden / 4, 3 folds, 10 epochs)\n"
         "  4. the deployed kNN: 95 % of the gray episodes -> DIR/models/knn.plies, loaded by the engine\n"
         "  5. the image baseline: ResNet-18 on the gray webcam frames of the same episodes -> DIR/models/resnet18.plies,\n"
         "     frame and episode accuracy on held-out gray and the unseen cloths (--quick: 160 x 120 frames, crop 90,\n"
         "     input 56, 6 epochs; full: the reference recipe, 640 x 480, input 224, 30 epochs, batch 64)\n"
         "  6. Tables 3.2 / 3.3: the five reference methods (fixed-open-loop, random-image, random-tactile,\n"
         "     feedback-image, feedback-tactile) and belief-tactile x cloth x 1 / 2 layers, --trials each\n"
         "     -> DIR/trials.json, and the answer: does tactile feedback generalise to unseen cloths better than images?\n"
         "  7. DIR/report.md with figures, every table beside the reference work's figures\n"
         "Output is staged in DIR/.work and moved into DIR at the end (report.md last). The sweeps resume: the same\n"
         "command after a failure, or again on a finished DIR, reruns only sweep jobs that have no row for the same\n"
         "grid and data (--fresh: all). --quick took 12 min 41 s on this 2-core machine with a sanitizer build beside\n"
         "it: sweeps 4.6 min, ResNet-18 1.6 min, trials 6.4 min (docs/reproduce.md; plies runs LibTorch with\n"
         "OMP_WAIT_POLICY=passive, 2.5 x faster epochs beside other work);\n"
         "the full run takes many hours (the reference-size sweeps, ResNet-18 at\n"
         "224 x 224 for 30 epochs on the CPU: step 5 prints its estimate after the first epoch; `mpirun ... plies\n"
         "sweep --preset` spreads the sweeps over machines).\n"
         "Examples:\n"
         "  plies reproduce --quick -o out/repro\n"
         "  plies reproduce --quick -o out/repro --camera-width 96        (a smaller webcam: cheaper image trials)\n"
         "  plies reproduce --quick -o out/repro --skip-images            (the tactile tables only, ~3 minutes)\n"
         "  plies reproduce -o out/repro_full --seed 1 --trials 100\n"
         "  plies reproduce --quick -o /tmp/r --trials 20 --threads 2";
}

}  // namespace plies::reproduce
