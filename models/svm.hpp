// Train side of the RBF support-vector machine (predict side:
// infer/svm_predictor.hpp). libsvm's C-SVC solver fits each one-vs-one pair,
// pairs in parallel (each pair is an independent problem, so the result is
// the one libsvm's own multi-class svm_train gives, whatever the thread
// count); the pairs are then assembled exactly as svm_train assembles them.
//
// Spec: svm[:C=1][,gamma=scale|auto|<number>][,probability=0|1][,seed=S]
//   gamma=scale: 1 / (C_features * var(Z)) as scikit-learn (var over every
//   value of Z); auto: 1 / C_features.
//   probability=1: Platt sigmoid per pair fitted on 5-fold cross-validated
//   decision values (libsvm's svm_binary_svc_probability, with plies' seeded
//   shuffle instead of rand()), coupled at predict time.
//
//   auto p = fit_svm(svm_options(spec), Z, y, n, C, K, seed, threads);
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>

#include "infer/svm_predictor.hpp"
#include "models/spec.hpp"

namespace plies {

struct SvmOptions {
  double C = 1.0;
  std::string gamma = "scale";  // "scale", "auto" or a number (gamma_value)
  double gamma_value = 0.0;
  bool probability = false;
  double tol = 1e-3;            // libsvm eps (scikit-learn's default tol)
};

// Parses and checks an "svm" spec; UsageError on unknown or bad parameters.
SvmOptions svm_options(const ModelSpec& spec);

// The gamma `opt` resolves to on Z [n, C].
double svm_gamma(const SvmOptions& opt, const float* Z, std::size_t n, std::size_t C);

// Z [n, C] standardised, y [n] in [0, K). seed drives the probability folds.
std::unique_ptr<SvmPredictor> fit_svm(const SvmOptions& opt, const float* Z, const int32_t* y, std::size_t n,
                                      std::size_t C, std::size_t K, uint64_t seed, int threads);

}  // namespace plies
