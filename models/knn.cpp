#include "models/knn.hpp"

#include <vector>

#include "src/error.hpp"

namespace plies {

KnnConfig knn_options(const ModelSpec& spec) {
  spec.require_known({"k", "weights", "algorithm", "leaf_size"});
  KnnConfig cfg;
  const long long k = spec.get_int("k", cfg.k);
  if (k < 1 || k > 100000) throw UsageError("model 'knn': k=" + std::to_string(k) + ", expected 1 <= k <= 100000");
  cfg.k = int(k);
  const std::string w = spec.get_string("weights", "uniform");
  if (w == "uniform") cfg.weights = KnnWeights::Uniform;
  else if (w == "distance") cfg.weights = KnnWeights::Distance;
  else throw UsageError("model 'knn': weights='" + w + "' (known: uniform, distance)");
  const std::string a = spec.get_string("algorithm", "auto");
  if (a == "auto") cfg.algorithm = KnnAlgorithm::Auto;
  else if (a == "brute") cfg.algorithm = KnnAlgorithm::Brute;
  else if (a == "tree" || a == "kd_tree") cfg.algorithm = KnnAlgorithm::Tree;
  else throw UsageError("model 'knn': algorithm='" + a + "' (known: auto, brute, tree)");
  const long long leaf = spec.get_int("leaf_size", cfg.leaf_size);
  if (leaf < 1 || leaf > 100000) throw UsageError("model 'knn': leaf_size=" + std::to_string(leaf) + ", expected >= 1");
  cfg.leaf_size = int(leaf);
  return cfg;
}

std::unique_ptr<KnnPredictor> fit_knn(const KnnConfig& cfg, const float* Z, const int32_t* y, std::size_t n,
                                      std::size_t C, std::size_t K) {
  if (std::size_t(cfg.k) > n)
    throw UsageError("model 'knn': k=" + std::to_string(cfg.k) + " is larger than the training set (" +
                     std::to_string(n) + " readings)");
  return std::make_unique<KnnPredictor>(cfg, std::vector<float>(Z, Z + n * C), std::vector<int32_t>(y, y + n), C, K);
}

}  // namespace plies
