// Train side of the classical classifiers: one factory that fits the model a
// SPEC names on standardised readings and returns the infer/ predictor that
// the CV runner evaluates and the engine deploys.
//
// Letters: n readings, C channels (features), K classes.
//
//   ModelSpec spec = ModelSpec::parse("knn:k=10,weights=distance");
//   check_classical_spec(spec);                      // early, before loading data
//   auto p = fit_classical(spec, Z.data(), y.data(), n, C, K, seed, threads);
//   p->predict_proba(z, proba);
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <set>
#include <string>

#include "infer/classical.hpp"
#include "models/spec.hpp"

namespace plies {

// True for the names fit_classical knows ("knn", "svm", "logreg", "forest").
bool is_classical(const std::string& name);

// Checks name and parameters (names and values) without fitting. Throws
// UsageError naming the model, the parameter and what is known.
void check_classical_spec(const ModelSpec& spec);

// Fits the model `spec` names.
//   Z: [n, C] row-major, already standardised (fit the Scaler on the training
//      split only, models/scaler.hpp); y: [n] class ids in [0, K).
//   seed: the model's randomness (forest bootstraps, ...); threads: >= 1.
// Throws UsageError for a bad spec or a spec the data cannot satisfy (k larger
// than the training set), Error for data problems.
// Simple if-chain on spec.name: each model family adds one branch.
std::unique_ptr<ClassicalPredictor> fit_classical(const ModelSpec& spec, const float* Z, const int32_t* y,
                                                  std::size_t n, std::size_t C, std::size_t K, uint64_t seed,
                                                  int threads);

}  // namespace plies
