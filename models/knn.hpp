// kNN, train side: parse `knn:k=10,weights=distance,algorithm=auto` and build
// the infer/ predictor (fitting a kNN is storing the training readings).
#pragma once

#include <cstdint>
#include <memory>

#include "infer/knn_predictor.hpp"
#include "models/spec.hpp"

namespace plies {

// Parameters: k (default 5, as scikit-learn), weights = uniform|distance
// (default uniform), algorithm = auto|brute|tree, leaf_size (tree leaves).
// Throws UsageError on an unknown parameter or a bad value.
KnnConfig knn_options(const ModelSpec& spec);

// Z [n, C] standardised, y [n] in [0, K). UsageError if k > n.
std::unique_ptr<KnnPredictor> fit_knn(const KnnConfig& cfg, const float* Z, const int32_t* y, std::size_t n,
                                      std::size_t C, std::size_t K);

}  // namespace plies
