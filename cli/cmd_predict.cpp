// plies predict model data.h5 -o predictions.csv
#include <algorithm>
#include <cstdio>
#include <vector>

#include "cli/commands.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/progress.hpp"
#include "train/cv.hpp"
#include "train/deep_eval.hpp"

namespace plies::cli {

// Deep models: one sequence per episode from its grasp onset to its end.
static void predict_deep_csv(const ModelFile& file, const std::string& model, const std::string& data,
                             const std::string& out) {
  const DeepModel m = deep_model_from_file(file);
  const Dataset ds = read_dataset(data);
  if (ds.num_readings() == 0) throw Error(data + ": holds no readings to predict");
  check_deep_model_matches(m, ds, model, data);
  const std::size_t K = ds.num_classes();
  DeepSequencePredictor pred(m);
  AtomicOutput ao(out);
  std::FILE* f = std::fopen(ao.temp_path().c_str(), "w");
  if (!f) throw Error(out + ": cannot write");
  std::fprintf(f, "episode,index,predicted");
  for (const auto& c : m.classes) std::fprintf(f, ",p_%s", c.c_str());
  std::fprintf(f, "\n");
  std::vector<float> p;
  Progress bar("predict", ds.num_readings(), "readings");
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
    const std::size_t b = std::size_t(ds.episode_offsets[e]), n = ds.episode_length(e);
    std::size_t onset = 0;
    while (onset < n && ds.reading_label(b + onset, e) < 0) ++onset;
    if (onset == n) onset = 0;  // no labelled reading: stream the whole episode
    p.resize((n - onset) * K);
    pred.predict(ds.reading(b + onset), n - onset, p.data());
    for (std::size_t i = 0; i < n; ++i) {
      if (i < onset) {
        std::fprintf(f, "%zu,%zu,-1", e, i);
        for (std::size_t k = 0; k < K; ++k) std::fputc(',', f);
      } else {
        const float* q = p.data() + (i - onset) * K;
        std::fprintf(f, "%zu,%zu,%d", e, i, int(std::max_element(q, q + K) - q));
        for (std::size_t k = 0; k < K; ++k) std::fprintf(f, ",%.6g", double(q[k]));
      }
      std::fputc('\n', f);
    }
    bar.advance(n);
  }
  bar.finish();
  const bool ok = std::fflush(f) == 0 && !std::ferror(f);
  std::fclose(f);
  if (!ok) throw Error(out + ": write failed");
  ao.commit();
  std::printf("wrote %s: %zu readings\n", out.c_str(), ds.num_readings());
}

void add_predict(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "predict",
      "Predict every reading of a dataset with a trained model. Writes CSV, one row per reading:\n"
      "episode, index (within the episode), predicted class, one probability column per class.\n"
      "Deep models stream each episode from its grasp onset (first labelled reading), as the engine does;\n"
      "readings before the onset get class -1 and empty probabilities.\n"
      "Example:\n"
      "  plies predict knn.plies data.h5 -o predictions.csv");
  auto model = std::make_shared<std::string>();
  auto data = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  sub->add_option("MODEL", *model, "Model file from 'plies train'")->required();
  sub->add_option("DATA", *data, "Dataset file (.h5)")->required();
  sub->add_option("-o,--output", *out, "CSV file to write")->check(non_empty_path())->required();
  sub->callback([=] {
    check_outputs_spare_inputs({{"-o", *out}}, {*model, *data});
    const ModelFile mf = read_model_file(*model);  // read once; the kind picks the path
    if (mf.kind == "deep") return predict_deep_csv(mf, *model, *data, *out);
    const ClassicalModel m = classical_model_from_file(mf);
    const Dataset ds = read_dataset(*data);
    if (ds.num_readings() == 0) throw Error(*data + ": holds no readings to predict");
    check_model_matches(m, ds, *model, *data);
    const std::size_t C = ds.num_channels(), K = ds.num_classes();
    AtomicOutput ao(*out);
    std::FILE* f = std::fopen(ao.temp_path().c_str(), "w");
    if (!f) throw Error(*out + ": cannot write");
    std::fprintf(f, "episode,index,predicted");
    for (const auto& c : m.classes) std::fprintf(f, ",p_%s", c.c_str());
    std::fprintf(f, "\n");
    std::vector<float> z(C), p(K);
    Progress bar("predict", ds.num_readings(), "readings");
    for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
      for (int64_t i = ds.episode_offsets[e]; i < ds.episode_offsets[e + 1]; ++i) {
        m.scaler.apply(ds.reading(std::size_t(i)), z.data());
        m.predictor->predict_proba(z.data(), p.data());
        const int cls = m.predictor->predict(z.data());
        std::fprintf(f, "%zu,%lld,%d", e, static_cast<long long>(i - ds.episode_offsets[e]), cls);
        for (std::size_t k = 0; k < K; ++k) std::fprintf(f, ",%.6g", double(p[k]));
        std::fputc('\n', f);
      }
      bar.advance(ds.episode_length(e));
    }
    bar.finish();
    const bool ok = std::fflush(f) == 0 && !std::ferror(f);
    std::fclose(f);
    if (!ok) throw Error(*out + ": write failed");
    ao.commit();
    std::printf("wrote %s: %zu readings\n", out->c_str(), ds.num_readings());
  });
}

}  // namespace plies::cli
