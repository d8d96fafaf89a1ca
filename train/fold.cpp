#include "train/fold.hpp"

#include <chrono>

#include "models/classical.hpp"
#include "models/deep_spec.hpp"
#include "src/error.hpp"
#include "train/deep_eval.hpp"

namespace plies {

namespace {
double since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

bool is_deep_spec(const std::string& spec) { return is_deep_model(ModelSpec::parse(spec).name); }
bool is_image_spec(const std::string& spec) { return is_image_model(ModelSpec::parse(spec).name); }

void check_model_spec(const std::string& spec, int channels, int classes) {
  const ModelSpec s = ModelSpec::parse(spec);
  if (is_deep_model(s.name)) deep_arch_from_spec(s, channels, classes);
  else if (is_classical(s.name)) check_classical_spec(s);
  else if (is_image_model(s.name)) (void)image_options_from_spec(s);
  else
    throw UsageError("unknown model '" + s.name +
                     "' (known: knn, svm, logreg, forest, mlp, cnn, lstm, bilstm, gru, cnn-lstm, cnn-gru, resnet18)");
}

FoldResult run_fold(const Dataset& ds, const std::string& spec_text, const Split& split, uint64_t seed, int threads,
                    DeepTrainOptions deep, EpisodeRule rule, const ImageTrainOptions* image,
                    std::size_t vote_window) {
  const ModelSpec spec = ModelSpec::parse(spec_text);
  FoldResult r;
  const auto t0 = std::chrono::steady_clock::now();
  if (is_image_model(spec.name)) {
    ImageTrainOptions o = image ? *image : image_options_from_spec(spec);
    o.seed = seed;
    o.threads = threads;
    if (!image) {
      o.progress = deep.progress;
      o.label = deep.label;
    }
    const ImageModel m = train_image_model(ds, split.train, o);
    r.fit_seconds = since(t0);
    r.epochs_run = m.training.value("epochs_run", 0);
    const auto t1 = std::chrono::steady_clock::now();
    r.eval = evaluate_image(m, ds, split.test, rule, "data", threads);
    r.predict_seconds = since(t1);
  } else if (is_deep_model(spec.name)) {
    const DeepArch arch = deep_arch_from_spec(spec, int(ds.num_channels()), int(ds.num_classes()));
    deep.seed = seed;
    deep.threads = threads;
    const DeepModel m = train_deep(ds, split.train, arch, deep, spec.str());
    r.fit_seconds = since(t0);
    r.epochs_run = m.training.value("epochs_run", 0);
    const auto t1 = std::chrono::steady_clock::now();
    r.eval = evaluate_deep(m, ds, split.test, rule, vote_window);
    r.predict_seconds = since(t1);
  } else {
    const ClassicalModel m = fit_classical_model(ds, split.train, spec_text, seed, threads);
    r.fit_seconds = since(t0);
    const auto t1 = std::chrono::steady_clock::now();
    r.eval = evaluate_classical(m, ds, split.test, rule, vote_window);
    r.predict_seconds = since(t1);
  }
  return r;
}

}  // namespace plies
