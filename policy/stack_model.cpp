#include "policy/stack_model.hpp"

#include <cmath>
#include <limits>

namespace plies::policy {

double Band::center() const {
  if (std::isinf(lo)) return hi - 2.0;
  if (std::isinf(hi)) return lo + 2.0;
  return 0.5 * (lo + hi);
}

double normal_cdf(double x) { return 0.5 * std::erfc(-x * 0.7071067811865476); }

std::vector<Band> capture_bands(const std::vector<double>& t, double base_mm, double c) {
  const std::size_t N = t.size();
  // Gap heights: g[k] = base + sum of the layers below gap k (g[N] = base).
  std::vector<double> g(N + 1);
  g[N] = base_mm;
  for (std::size_t k = N; k-- > 0;) g[k] = g[k + 1] + t[k];
  constexpr double inf = std::numeric_limits<double>::infinity();
  std::vector<Band> b(N + 1);
  for (std::size_t k = 0; k <= N; ++k) {
    b[k].lo = k == N ? -inf : g[k] - (1.0 - c) * t[k];      // upper part of layer k+1 (t[k], 0-based)
    b[k].hi = k == 0 ? inf : g[k] + c * t[k - 1];           // lower part of layer k
  }
  return b;
}

std::vector<Band> capture_bands_uniform(int layers, double thickness_mm, double base_mm, double fold_capture) {
  return capture_bands(std::vector<double>(std::size_t(layers), thickness_mm), base_mm, fold_capture);
}

void pinch_probabilities(const std::vector<Band>& bands, double h, double sd, double* p) {
  for (std::size_t k = 0; k < bands.size(); ++k) {
    const double hi = std::isinf(bands[k].hi) ? 1.0 : normal_cdf((bands[k].hi - h) / sd);
    const double lo = std::isinf(bands[k].lo) ? 0.0 : normal_cdf((bands[k].lo - h) / sd);
    p[k] = hi - lo;
  }
}

}  // namespace plies::policy
