// Train side of multinomial logistic regression with an L2 penalty
// (predict side: infer/logreg_predictor.hpp). Minimises scikit-learn's
// objective for LogisticRegression(multi_class='multinomial', penalty='l2'):
//
//   0.5 ||W||^2 + C * sum_i CE(softmax(W z_i + b), y_i)      (b unpenalised)
//
// with L-BFGS (memory 10, Armijo backtracking) in double, scaled by 1/(C n)
// so the tolerance does not depend on n. It stops when the max-abs gradient
// of the scaled objective is below `tol` (1e-8: far tighter than
// scikit-learn's tol=1e-4, so probabilities match a tightly converged
// scikit-learn fit to 1e-3 even on ill-conditioned data), or at max_iter.
//
// Spec: logreg[:C=1][,max_iter=250][,tol=1e-8]
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>

#include "infer/logreg_predictor.hpp"
#include "models/spec.hpp"

namespace plies {

struct LogregOptions {
  double C = 1.0;
  long long max_iter = 250;
  double tol = 1e-8;
};

LogregOptions logreg_options(const ModelSpec& spec);

struct LogregFitInfo {
  long long iterations = 0;
  double max_abs_grad = 0;  // of the scaled objective, at the end
  double objective = 0;     // scaled objective at the end
};

// Z [n, C] standardised, y [n] in [0, K).
std::unique_ptr<LogregPredictor> fit_logreg(const LogregOptions& opt, const float* Z, const int32_t* y, std::size_t n,
                                            std::size_t C, std::size_t K, LogregFitInfo* info = nullptr);

}  // namespace plies
