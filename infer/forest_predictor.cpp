#include "infer/forest_predictor.hpp"

#include <cmath>

#include "src/error.hpp"

namespace plies {

namespace {
std::string where(const ModelFile& m) { return m.path.empty() ? std::string("model") : m.path; }
}  // namespace

ForestPredictor::ForestPredictor(ForestWeights w) : w_(std::move(w)) {
  const std::size_t C = w_.num_features, K = w_.num_classes, N = w_.feature.size();
  if (C == 0 || K == 0) throw Error("forest: no features or no classes");
  if (w_.offsets.size() < 2 || w_.offsets.front() != 0 || std::size_t(w_.offsets.back()) != N)
    throw Error("forest: tree offsets do not cover the " + std::to_string(N) + " nodes");
  if (w_.left.size() != N || w_.right.size() != N || w_.threshold.size() != N || w_.value.size() != N * K)
    throw Error("forest: node arrays differ in length");
  nodes_.resize(N);
  for (std::size_t t = 0; t + 1 < w_.offsets.size(); ++t) {
    const int64_t b = w_.offsets[t], e = w_.offsets[t + 1];
    if (e <= b) throw Error("forest: tree " + std::to_string(t) + " has no nodes");
    for (int64_t i = b; i < e; ++i) {
      const int32_t f = w_.feature[std::size_t(i)];
      Node& nd = nodes_[std::size_t(i)];
      nd = {w_.threshold[std::size_t(i)], f, w_.left[std::size_t(i)], w_.right[std::size_t(i)]};
      if (f < 0) continue;
      if (std::size_t(f) >= C) throw Error("forest: node " + std::to_string(i) + " splits on feature " + std::to_string(f) + " of " + std::to_string(C));
      if (nd.left <= i || nd.left >= e || nd.right <= i || nd.right >= e)
        throw Error("forest: node " + std::to_string(i) + " has children outside tree " + std::to_string(t));
      if (std::isnan(nd.threshold)) throw Error("forest: node " + std::to_string(i) + " has a NaN threshold");
    }
  }
}

void ForestPredictor::predict_proba(const float* z, float* proba) const noexcept {
  const std::size_t K = w_.num_classes, T = num_trees();
  for (std::size_t k = 0; k < K; ++k) proba[k] = 0.0f;
  for (std::size_t t = 0; t < T; ++t) {
    std::size_t i = std::size_t(w_.offsets[t]);
    while (nodes_[i].feature >= 0) {
      const Node& nd = nodes_[i];
      i = std::size_t(double(z[nd.feature]) <= nd.threshold ? nd.left : nd.right);
    }
    const float* v = w_.value.data() + i * K;
    for (std::size_t k = 0; k < K; ++k) proba[k] += v[k];
  }
  const float inv = 1.0f / float(T);
  for (std::size_t k = 0; k < K; ++k) proba[k] *= inv;
}

void ForestPredictor::save(ModelFile& m) const {
  const int64_t N = int64_t(num_nodes()), K = int64_t(w_.num_classes);
  m.config["forest"] = {{"num_features", w_.num_features}, {"num_classes", w_.num_classes}, {"trees", num_trees()}};
  m.put_i64("forest.offsets", w_.offsets.data(), {int64_t(w_.offsets.size())});
  m.put_i32("forest.feature", w_.feature.data(), {N});
  m.put_i32("forest.left", w_.left.data(), {N});
  m.put_i32("forest.right", w_.right.data(), {N});
  m.put_f64("forest.threshold", w_.threshold.data(), {N});
  m.put_f32("forest.value", w_.value.data(), {N, K});
}

std::unique_ptr<ForestPredictor> load_forest_predictor(const ModelFile& m) {
  if (m.kind != "forest")
    throw Error(where(m) + ": a " + (m.kind.empty() ? std::string("untyped") : m.kind) + " model, expected forest");
  const auto it = m.config.find("forest");
  if (it == m.config.end() || !it->is_object()) throw Error(where(m) + ": no 'forest' entry in the model config");
  ForestWeights w;
  std::size_t T = 0;
  try {
    w.num_features = it->at("num_features").get<std::size_t>();
    w.num_classes = it->at("num_classes").get<std::size_t>();
    T = it->at("trees").get<std::size_t>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(where(m) + ": bad 'forest' config (" + e.what() + ")");
  }
  w.offsets = m.get_i64("forest.offsets", {int64_t(T + 1)});
  w.feature = m.get_i32("forest.feature");
  const int64_t N = int64_t(w.feature.size()), K = int64_t(w.num_classes);
  w.left = m.get_i32("forest.left", {N});
  w.right = m.get_i32("forest.right", {N});
  w.threshold = m.get_f64("forest.threshold", {N});
  w.value = m.get_f32("forest.value", {N, K});
  try {
    return std::make_unique<ForestPredictor>(std::move(w));
  } catch (const Error& e) {
    throw Error(where(m) + ": " + e.what());
  }
}

}  // namespace plies
