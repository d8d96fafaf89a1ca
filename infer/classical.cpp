#include "infer/classical.hpp"

#include <cmath>

#include "infer/forest_predictor.hpp"
#include "infer/knn_predictor.hpp"
#include "infer/logreg_predictor.hpp"
#include "infer/svm_predictor.hpp"
#include "src/error.hpp"

namespace plies {

void ClassicalPredictor::predict_proba_batch(const float* Z, std::size_t n, float* P) const {
  const std::size_t C = num_features(), K = num_classes();
  for (std::size_t i = 0; i < n; ++i) predict_proba(Z + i * C, P + i * K);
}

void ClassicalPredictor::predict_batch(const float* Z, std::size_t n, int* out) const {
  const std::size_t C = num_features();
  for (std::size_t i = 0; i < n; ++i) out[i] = predict(Z + i * C);
}


namespace {
// Stack scratch keeps predict() allocation-free; a model with more classes
// must override predict() (and predict_with_proba()).
constexpr std::size_t kMaxK = 256;

// The default predict() rule: the first class with the largest probability
// (0 where K is 0 or above kMaxK, as predict() answers there).
int first_argmax(const float* p, std::size_t K) noexcept {
  if (K > kMaxK || K == 0) return 0;
  int best = 0;
  for (std::size_t c = 1; c < K; ++c)
    if (p[c] > p[std::size_t(best)]) best = int(c);
  return best;
}
}  // namespace

int ClassicalPredictor::predict(const float* z) const noexcept {
  const std::size_t K = num_classes();
  float p[kMaxK];
  if (K > kMaxK || K == 0) return 0;
  predict_proba(z, p);
  return first_argmax(p, K);
}

int ClassicalPredictor::predict_with_proba(const float* z, float* proba) const noexcept {
  predict_proba(z, proba);
  return first_argmax(proba, num_classes());
}

bool is_classical_kind(const std::string& kind) {
  return kind == "knn" || kind == "svm" || kind == "logreg" || kind == "forest";
}

void require_classical_file(const ModelFile& f) {
  const std::string path = f.path.empty() ? std::string("classical model") : f.path;
  if (!is_classical_kind(f.kind))
    throw Error(path + ": a " + f.kind + " model, expected a classical model (knn, svm, logreg, forest)");
  const std::string family = f.config.value("family", std::string());
  if (family != "classical")
    throw Error(path + ": a " + f.kind + " model whose config names the family '" + family +
                "', expected 'classical' (the file is damaged; train it again)");
}

std::unique_ptr<ClassicalPredictor> load_classical_predictor(const ModelFile& m) {
  if (m.kind == "knn") return KnnPredictor::load(m);
  if (m.kind == "svm") return load_svm_predictor(m);
  if (m.kind == "logreg") return load_logreg_predictor(m);
  if (m.kind == "forest") return load_forest_predictor(m);
  throw Error((m.path.empty() ? std::string("model") : m.path) + ": a " + m.kind +
              " model, expected a classical model (knn, svm, logreg, forest)");
}

void save_classical_model(const ClassicalModel& m, const std::string& path) {
  if (!m.predictor) throw Error(path + ": no fitted predictor to save");
  const std::size_t C = m.predictor->num_features(), K = m.predictor->num_classes();
  if (m.scaler.mean.size() != C || m.scaler.scale.size() != C)
    throw Error(path + ": scaler has " + std::to_string(m.scaler.mean.size()) + " channels, the model " +
                std::to_string(C));
  ModelFile f;
  f.kind = m.predictor->kind();
  f.config["family"] = "classical";
  f.config["spec"] = m.spec;
  f.config["classes"] = m.classes;
  f.config["channels"] = m.channels;
  f.put_f32("scaler.mean", m.scaler.mean.data(), {int64_t(C)});
  f.put_f32("scaler.scale", m.scaler.scale.data(), {int64_t(C)});
  m.predictor->save(f);
  if (!m.baseline.empty()) f.config["baseline"] = m.baseline.to_json();
  if (m.classes.size() != K)
    throw Error(path + ": " + std::to_string(m.classes.size()) + " class names for a " + std::to_string(K) +
                "-class model");
  write_model_file(f, path);
}

ClassicalModel load_classical_model(const std::string& path) {
  return classical_model_from_file(read_model_file(path));
}

Scaler read_scaler(const ModelFile& f, int64_t C) {
  Scaler s;
  s.mean = f.get_f32("scaler.mean", {C});
  s.scale = f.get_f32("scaler.scale", {C});
  for (std::size_t c = 0; c < s.mean.size(); ++c) {
    const float mean = s.mean[c], scale = s.scale[c];
    // 1 / scale is what standardising multiplies by: a denormal scale (1e-40)
    // would make it Inf and every reading NaN.
    if (!std::isfinite(mean) || !(std::isfinite(scale) && scale > 0 && std::isfinite(1.0f / scale)))
      throw Error((f.path.empty() ? std::string("model") : f.path) + ": scaler channel " + std::to_string(c) +
                  " has mean " + std::to_string(mean) + " and scale " + std::to_string(scale) +
                  "; expected a finite mean and a finite scale > 0 (with a finite inverse)");
  }
  return s;
}

ClassicalModel classical_model_from_file(const ModelFile& f) {
  const std::string& path = f.path.empty() ? std::string("classical model") : f.path;
  require_classical_file(f);
  ClassicalModel m;
  try {
    m.spec = f.config.at("spec").get<std::string>();
    m.classes = f.config.at("classes").get<std::vector<std::string>>();
    m.channels = f.config.at("channels").get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": model config lacks spec, classes or channels (" + e.what() + ")");
  }
  const int64_t C = int64_t(m.channels.size());
  m.scaler = read_scaler(f, C);
  try {
    m.baseline = TrainingBaseline::from_config(f.config, std::size_t(C));
  } catch (const std::exception& e) {
    throw Error(path + ": " + e.what());
  }
  m.predictor = load_classical_predictor(f);
  if (m.predictor->num_features() != m.channels.size() || m.predictor->num_classes() != m.classes.size())
    throw Error(path + ": the " + f.kind + " predictor has " + std::to_string(m.predictor->num_features()) +
                " channels and " + std::to_string(m.predictor->num_classes()) + " classes, the file names " +
                std::to_string(m.channels.size()) + " and " + std::to_string(m.classes.size()));
  return m;
}

}  // namespace plies
