// Train side of the random forest (predict side: infer/forest_predictor.hpp):
// CART trees with the Gini criterion on bootstrap samples, scikit-learn's
// RandomForestClassifier algorithm (best split over a fresh random subset of
// max_features features per node, drawing more while all drawn are constant;
// thresholds at midpoints; leaves hold class frequencies).
//
// Tree t draws everything from Rng(derive_seed(seed, t)), so a forest
// depends on its seed only, never on the thread count; trees are built in
// parallel.
//
// Spec: forest[:trees=100][,max_depth=0 (unlimited)][,min_samples_split=2]
//       [,max_features=sqrt|log2|all|<count>][,seed=S (overrides the run's seed)]
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>

#include "infer/forest_predictor.hpp"
#include "models/spec.hpp"

namespace plies {

struct ForestOptions {
  long long trees = 100;
  long long max_depth = 0;  // 0 = unlimited
  long long min_samples_split = 2;
  std::string max_features = "sqrt";  // sqrt, log2, all or a count
  std::optional<uint64_t> seed;       // overrides fit_forest's seed
};

ForestOptions forest_options(const ModelSpec& spec);

// The number of features tried per split for C features (UsageError if a
// count exceeds C).
std::size_t forest_max_features(const ForestOptions& opt, std::size_t C);

// Z [n, C] standardised, y [n] in [0, K).
std::unique_ptr<ForestPredictor> fit_forest(const ForestOptions& opt, const float* Z, const int32_t* y, std::size_t n,
                                            std::size_t C, std::size_t K, uint64_t seed, int threads);

}  // namespace plies
