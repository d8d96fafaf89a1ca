#include "models/scaler.hpp"

#include <cmath>
#include <limits>
#include <vector>

#include "src/error.hpp"

namespace plies {

Scaler fit_scaler(const float* X, std::size_t n, std::size_t C) {
  if (n == 0) throw Error("scaler: no training readings");
  std::vector<double> mean(C, 0.0), var(C, 0.0);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t c = 0; c < C; ++c) mean[c] += X[i * C + c];
  for (auto& m : mean) m /= double(n);
  // Two-pass variance with scikit-learn's correction term.
  std::vector<double> corr(C, 0.0);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t c = 0; c < C; ++c) {
      const double d = X[i * C + c] - mean[c];
      var[c] += d * d;
      corr[c] += d;
    }
  Scaler s;
  s.mean.resize(C);
  s.scale.resize(C);
  for (std::size_t c = 0; c < C; ++c) {
    const double v = std::max(0.0, (var[c] - corr[c] * corr[c] / double(n)) / double(n));
    double sd = std::sqrt(v);
    if (sd < 10.0 * std::numeric_limits<double>::epsilon()) sd = 1.0;
    s.mean[c] = float(mean[c]);
    s.scale[c] = float(sd);
  }
  return s;
}

void apply_scaler(const Scaler& s, const float* X, std::size_t n, float* Z) {
  const std::size_t C = s.mean.size();
  for (std::size_t i = 0; i < n; ++i) s.apply(X + i * C, Z + i * C);
}

}  // namespace plies
