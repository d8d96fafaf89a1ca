// Predict side of the random forest (trained by models/forest.hpp): each
// tree sends a reading left when z[feature] <= threshold (compared in
// double, as scikit-learn), and proba is the mean over trees of the leaf's
// class frequencies.
//
// Letters: C features, K classes, T trees, N nodes of all trees together.
#pragma once

#include <cstdint>
#include <memory>
#include <vector>

#include "infer/classical.hpp"

namespace plies {

// All trees, nodes concatenated; tree t is nodes offsets[t] .. offsets[t+1]-1
// and its root is node offsets[t]. Child indices are global; a leaf has
// feature -1. value [N, K] holds each node's class frequencies (sum 1).
struct ForestWeights {
  std::size_t num_features = 0, num_classes = 0;
  std::vector<int64_t> offsets;   // [T+1]
  std::vector<int32_t> feature;   // [N]
  std::vector<int32_t> left, right;  // [N]
  std::vector<double> threshold;  // [N]
  std::vector<float> value;       // [N, K]
};

class ForestPredictor final : public ClassicalPredictor {
 public:
  // Checks every index (children after their parent and inside their tree,
  // features < C), so a damaged file cannot loop or read out of bounds.
  explicit ForestPredictor(ForestWeights w);

  std::string kind() const override { return "forest"; }
  std::size_t num_features() const override { return w_.num_features; }
  std::size_t num_classes() const override { return w_.num_classes; }
  void predict_proba(const float* z, float* proba) const noexcept override;
  void save(ModelFile& m) const override;

  std::size_t num_trees() const { return w_.offsets.size() - 1; }
  std::size_t num_nodes() const { return w_.feature.size(); }
  const ForestWeights& weights() const { return w_; }

 private:
  struct Node {
    double threshold;
    int32_t feature, left, right;
  };
  ForestWeights w_;
  std::vector<Node> nodes_;  // [N] the hot copy of feature/threshold/children
};

std::unique_ptr<ForestPredictor> load_forest_predictor(const ModelFile& m);

}  // namespace plies
