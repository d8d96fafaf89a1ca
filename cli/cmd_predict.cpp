// plies predict model data.h5 -o predictions.csv
#include <algorithm>
#include <cstdio>
#include <memory>
#include <vector>

#include "cli/commands.hpp"
#include "src/atomic_file.hpp"
#include "src/csv.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/progress.hpp"
#include "src/splits.hpp"
#include "train/cv.hpp"
#include "train/deep_eval.hpp"
#include "train/image_trainer.hpp"

namespace plies::cli {

namespace {

// --episodes: one row per episode with its decision under --rule, voted over
// its labelled readings (as `plies evaluate` decides), or over every
// predicted reading of an episode without labels; then the episode's
// metadata columns (an import's file name, a simulation's cloth ...), so a
// decision can be traced to its recording.
class EpisodeDecisions {
 public:
  // `unit`: what the votes are over ("readings", or "frames" for an image model).
  EpisodeDecisions(const std::string& path, const Dataset& ds, EpisodeRule rule, const char* unit = "readings")
      : path_(path), ds_(ds), rule_(rule), sizes_(path.empty() ? std::vector<std::size_t>() : labelled_sizes(ds)),
        vote_(std::max<std::size_t>(1, longest(ds)), std::max<std::size_t>(1, ds.num_classes())) {
    if (path_.empty()) return;
    out_ = std::make_unique<AtomicOutput>(path_);
    f_ = std::fopen(out_->temp_path().c_str(), "w");
    if (!f_) throw Error(path_ + ": cannot write");
    std::fprintf(f_, "episode,label,decided,decided_name,rule,%s_voted", unit);
    // A metadata column named as one of these (a ReSkin layout's `episode`)
    // is written meta_<name>: a header with two `episode` columns reads
    // ambiguously (pandas renames one episode.1).
    const std::string fixed = std::string(",episode,label,decided,decided_name,rule,") + unit + "_voted,";
    for (const MetaColumn& m : ds_.episode_meta)
      std::fprintf(f_, ",%s",
                   csv_cell(fixed.find("," + m.name + ",") == std::string::npos ? m.name : "meta_" + m.name).c_str());
    std::fputc('\n', f_);
  }
  ~EpisodeDecisions() {
    if (f_) std::fclose(f_);
  }
  void begin(std::size_t e) {
    if (!f_) return;
    vote_.reset();
    labelled_ = sizes_[e] > 0;
  }
  // reading row i of episode e, its predicted class and probabilities [K].
  void add(std::size_t e, std::size_t i, int label, const float* proba) {
    if (f_ && (!labelled_ || ds_.reading_label(i, e) >= 0)) vote_.add(label, proba);
  }
  void end(std::size_t e) {
    if (!f_) return;
    const int d = vote_.decide(rule_);
    std::fprintf(f_, "%zu,%d,%d,%s,%s,%zu", e, ds_.labels.empty() ? -1 : ds_.labels[e], d,
                 d >= 0 ? csv_cell(ds_.classes[std::size_t(d)]).c_str() : "", episode_rule_name(rule_), vote_.size());
    for (const MetaColumn& m : ds_.episode_meta) std::fprintf(f_, ",%s", csv_cell(m.text(e)).c_str());
    std::fputc('\n', f_);
  }
  void commit() {
    if (!f_) return;
    const bool ok = std::fflush(f_) == 0 && !std::ferror(f_);
    std::fclose(f_);
    f_ = nullptr;
    if (!ok) throw Error(path_ + ": write failed");
    out_->commit();
    std::printf("wrote %s: %zu episodes, decided by %s\n", path_.c_str(), ds_.num_episodes(), episode_rule_name(rule_));
  }

 private:
  static std::size_t longest(const Dataset& ds) {
    std::size_t n = 0;
    for (std::size_t e = 0; e < ds.num_episodes(); ++e) n = std::max(n, ds.episode_length(e));
    return n;
  }
  std::string path_;
  const Dataset& ds_;
  EpisodeRule rule_;
  std::vector<std::size_t> sizes_;  // labelled readings per episode
  Vote vote_;
  bool labelled_ = false;
  std::unique_ptr<AtomicOutput> out_;
  std::FILE* f_ = nullptr;
};

}  // namespace

// Closes the per-reading (or per-frame) CSV `f` written through `ao`, then
// commits it and the episode decisions: both files appear, or neither.
static void commit_predictions(std::FILE* f, AtomicOutput& ao, EpisodeDecisions& decisions, const std::string& out) {
  const bool ok = std::fflush(f) == 0 && !std::ferror(f);
  std::fclose(f);
  if (!ok) throw Error(out + ": write failed");
  ao.commit();
  decisions.commit();
}

// Deep models: one sequence per episode from its grasp onset to its end.
static void predict_deep_csv(const ModelFile& file, const std::string& model, const std::string& data,
                             const std::string& out, const std::string& episodes_out, EpisodeRule rule) {
  const DeepModel m = deep_model_from_file(file);
  const Dataset ds = read_dataset(data);
  if (ds.num_readings() == 0) throw Error(data + ": holds no readings to predict");
  check_deep_model_matches(m, ds, model, data);
  const std::size_t K = ds.num_classes();
  DeepSequencePredictor pred(m);
  EpisodeDecisions decisions(episodes_out, ds, rule);
  AtomicOutput ao(out);
  std::FILE* f = std::fopen(ao.temp_path().c_str(), "w");
  if (!f) throw Error(out + ": cannot write");
  std::fprintf(f, "episode,index,predicted");
  for (const auto& c : m.classes) std::fprintf(f, ",%s", csv_cell("p_" + c).c_str());
  std::fprintf(f, "\n");
  std::vector<float> p;
  Progress bar("predict", ds.num_readings(), "readings");
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
    const std::size_t b = std::size_t(ds.episode_offsets[e]), n = ds.episode_length(e);
    const std::size_t onset = ds.labelled_range(e).first - b;  // no labelled reading: 0, the whole episode
    p.resize((n - onset) * K);
    pred.predict(ds.reading(b + onset), n - onset, p.data());
    decisions.begin(e);
    for (std::size_t i = 0; i < n; ++i) {
      if (i < onset) {
        std::fprintf(f, "%zu,%zu,-1", e, i);
        for (std::size_t k = 0; k < K; ++k) std::fputc(',', f);
      } else {
        const float* q = p.data() + (i - onset) * K;
        const int cls = int(std::max_element(q, q + K) - q);
        decisions.add(e, b + i, cls, q);
        std::fprintf(f, "%zu,%zu,%d", e, i, cls);
        for (std::size_t k = 0; k < K; ++k) std::fprintf(f, ",%.6g", double(q[k]));
      }
      std::fputc('\n', f);
    }
    decisions.end(e);
    bar.advance(n);
  }
  bar.finish();
  commit_predictions(f, ao, decisions, out);
  std::printf("wrote %s: %zu readings\n", out.c_str(), ds.num_readings());
  note_rate_mismatch("predict", m.baseline, ds.rate_hz, model, data);
}

// Image models: one row per camera frame, episode by episode; the frame's
// reading (its row within the episode) and time tie it to the readings.
static void predict_image_csv(const ModelFile& file, const std::string& model, const std::string& data,
                              const std::string& out, const std::string& episodes_out, EpisodeRule rule) {
  const ImageModel m = image_model_from_file(file);
  const Dataset ds = read_dataset(data);
  check_image_model_matches(m, ds, model, data);
  const Frames& fr = ds.frames;
  const std::size_t K = ds.num_classes();
  const ImageGeometry g = image_geometry(fr, m.input);  // the data's sensor position
  ImagePredictor pred(m, 0);
  EpisodeDecisions decisions(episodes_out, ds, rule, "frames");
  AtomicOutput ao(out);
  std::FILE* f = std::fopen(ao.temp_path().c_str(), "w");
  if (!f) throw Error(out + ": cannot write");
  std::fprintf(f, "episode,frame,reading,time,predicted");
  for (const auto& c : m.classes) std::fprintf(f, ",%s", csv_cell("p_" + c).c_str());
  std::fprintf(f, "\n");
  constexpr int64_t kBatch = 32;  // frames per forward pass
  std::vector<Image> batch;
  std::vector<float> proba;
  Progress bar("predict", fr.size(), "frames");
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
    decisions.begin(e);
    for (int64_t b = fr.episode_offsets[e]; b < fr.episode_offsets[e + 1]; b += kBatch) {
      const int64_t n = std::min(kBatch, fr.episode_offsets[e + 1] - b);
      batch.clear();
      for (int64_t i = b; i < b + n; ++i) batch.push_back(dataset_frame(ds, std::size_t(i), data));
      proba.resize(std::size_t(n) * K);
      pred.predict_proba(batch.data(), std::size_t(n), g.sensor_x, g.sensor_y, proba.data());
      for (int64_t i = b; i < b + n; ++i) {
        const float* p = proba.data() + std::size_t(i - b) * K;
        const int cls = int(std::max_element(p, p + K) - p);
        const auto row = std::size_t(fr.reading[std::size_t(i)]);
        decisions.add(e, row, cls, p);
        std::fprintf(f, "%zu,%lld,%lld,%.6f,%d", e, static_cast<long long>(i - fr.episode_offsets[e]),
                     static_cast<long long>(int64_t(row) - ds.episode_offsets[e]),
                     fr.timestamps.empty() ? 0.0 : fr.timestamps[std::size_t(i)], cls);
        for (std::size_t k = 0; k < K; ++k) std::fprintf(f, ",%.6g", double(p[k]));
        std::fputc('\n', f);
      }
      bar.advance(std::size_t(n));
    }
    decisions.end(e);
  }
  bar.finish();
  commit_predictions(f, ao, decisions, out);
  std::printf("wrote %s: %zu frames%s\n", out.c_str(), fr.size(), ds.is_simulated() ? "  [SIMULATED DATA]" : "");
}

void add_predict(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "predict",
      "Predict every reading of a dataset with a trained model. Writes CSV, one row per reading:\n"
      "episode, index (within the episode), predicted class, one probability column per class.\n"
      "Deep models stream each episode from its grasp onset (first labelled reading), as the engine does;\n"
      "readings before the onset get class -1 and empty probabilities. --episodes FILE also writes one row per\n"
      "episode: its decision under --rule over its labelled readings (as 'plies evaluate' decides), or over\n"
      "every predicted reading of an episode without labels, then the episode's metadata columns (an import's\n"
      "file name, a simulation's cloth and layers ...).\n"
      "Example:\n"
      "  plies predict knn.plies data.h5 -o predictions.csv\n"
      "  plies predict cnn_lstm.plies data.h5 -o readings.csv --episodes episodes.csv --rule log-proba\n"
      "A resnet18 (image) model predicts every camera frame instead: one row per frame, episode, frame (within the\n"
      "episode), reading (the frame's reading within the episode), time, predicted class, probabilities; --episodes\n"
      "decides over each episode's labelled frames.\n"
      "  plies predict resnet18.plies camera.h5 -o frames.csv --episodes episodes.csv");
  auto model = std::make_shared<std::string>();
  auto data = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  sub->add_option("MODEL", *model, "Model file from 'plies train'")->required();
  sub->add_option("DATA", *data, "Dataset file (.h5)")->required();
  sub->add_option("-o,--output", *out, "CSV file to write")->check(non_empty_path())->required();
  auto episodes = std::make_shared<std::string>();
  sub->add_option("--episodes", *episodes, "Also write each episode's decision (CSV) to FILE")->check(non_empty_path());
  auto rule = std::make_shared<EpisodeRule>(kDefaultEpisodeRule);
  add_rule_option(sub, *rule);
  sub->callback([=] {
    check_outputs_spare_inputs({{"-o", *out}, {"--episodes", *episodes}}, {*model, *data});
    const ModelFile mf = read_model_file(*model);  // read once; the kind picks the path
    if (mf.kind == "deep") return predict_deep_csv(mf, *model, *data, *out, *episodes, *rule);
    if (mf.kind == kImageModelKind) return predict_image_csv(mf, *model, *data, *out, *episodes, *rule);
    const ClassicalModel m = classical_model_from_file(mf);
    const Dataset ds = read_dataset(*data);
    if (ds.num_readings() == 0) throw Error(*data + ": holds no readings to predict");
    check_model_matches(m, ds, *model, *data);
    const std::size_t C = ds.num_channels(), K = ds.num_classes();
    EpisodeDecisions decisions(*episodes, ds, *rule);
    AtomicOutput ao(*out);
    std::FILE* f = std::fopen(ao.temp_path().c_str(), "w");
    if (!f) throw Error(*out + ": cannot write");
    std::fprintf(f, "episode,index,predicted");
    for (const auto& c : m.classes) std::fprintf(f, ",%s", csv_cell("p_" + c).c_str());
    std::fprintf(f, "\n");
    std::vector<float> z(C), p(K);
    Progress bar("predict", ds.num_readings(), "readings");
    for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
      decisions.begin(e);
      for (int64_t i = ds.episode_offsets[e]; i < ds.episode_offsets[e + 1]; ++i) {
        m.scaler.apply(ds.reading(std::size_t(i)), z.data());
        const int cls = m.predictor->predict_with_proba(z.data(), p.data());
        decisions.add(e, std::size_t(i), cls, p.data());
        std::fprintf(f, "%zu,%lld,%d", e, static_cast<long long>(i - ds.episode_offsets[e]), cls);
        for (std::size_t k = 0; k < K; ++k) std::fprintf(f, ",%.6g", double(p[k]));
        std::fputc('\n', f);
      }
      decisions.end(e);
      bar.advance(ds.episode_length(e));
    }
    bar.finish();
    commit_predictions(f, ao, decisions, *out);
    std::printf("wrote %s: %zu readings\n", out->c_str(), ds.num_readings());
  });
}

}  // namespace plies::cli
