#include "src/metrics.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "src/error.hpp"

namespace plies {

void ConfusionMatrix::add(int truth, int predicted, int64_t n) {
  if (truth < 0 || predicted < 0 || std::size_t(truth) >= K || std::size_t(predicted) >= K)
    throw Error("confusion matrix: class pair (" + std::to_string(truth) + ", " + std::to_string(predicted) +
                ") outside 0.." + std::to_string(K == 0 ? 0 : K - 1));
  counts[std::size_t(truth) * K + std::size_t(predicted)] += n;
}

int64_t ConfusionMatrix::support(std::size_t t) const {
  int64_t s = 0;
  for (std::size_t p = 0; p < K; ++p) s += at(t, p);
  return s;
}

int64_t ConfusionMatrix::total() const {
  int64_t s = 0;
  for (auto v : counts) s += v;
  return s;
}

ConfusionMatrix& ConfusionMatrix::operator+=(const ConfusionMatrix& o) {
  if (o.K != K) throw Error("confusion matrix: adding a " + std::to_string(o.K) + "-class matrix to a " +
                            std::to_string(K) + "-class one");
  for (std::size_t i = 0; i < counts.size(); ++i) counts[i] += o.counts[i];
  return *this;
}

double ConfusionMatrix::accuracy() const {
  const int64_t t = total();
  if (t == 0) return 0.0;
  int64_t d = 0;
  for (std::size_t k = 0; k < K; ++k) d += at(k, k);
  return double(d) / double(t);
}

std::vector<double> ConfusionMatrix::recall() const {
  std::vector<double> r(K, 0.0);
  for (std::size_t k = 0; k < K; ++k) {
    const int64_t s = support(k);
    if (s > 0) r[k] = double(at(k, k)) / double(s);
  }
  return r;
}

double ConfusionMatrix::balanced_accuracy() const {
  double sum = 0.0;
  std::size_t n = 0;
  for (std::size_t k = 0; k < K; ++k) {
    const int64_t s = support(k);
    if (s == 0) continue;
    sum += double(at(k, k)) / double(s);
    ++n;
  }
  return n ? sum / double(n) : 0.0;
}

std::vector<double> ConfusionMatrix::normalised() const {
  std::vector<double> m(K * K, 0.0);
  for (std::size_t t = 0; t < K; ++t) {
    const int64_t s = support(t);
    if (s == 0) continue;
    for (std::size_t p = 0; p < K; ++p) m[t * K + p] = double(at(t, p)) / double(s);
  }
  return m;
}

std::vector<double> mean_normalised(const std::vector<ConfusionMatrix>& folds) {
  if (folds.empty()) return {};
  const std::size_t K = folds[0].K;
  std::vector<double> out(K * K, 0.0);
  std::vector<std::size_t> n(K, 0);
  for (const auto& f : folds) {
    if (f.K != K) throw Error("mean_normalised: matrices of different sizes");
    const auto m = f.normalised();
    for (std::size_t t = 0; t < K; ++t) {
      if (f.support(t) == 0) continue;
      ++n[t];
      for (std::size_t p = 0; p < K; ++p) out[t * K + p] += m[t * K + p];
    }
  }
  for (std::size_t t = 0; t < K; ++t)
    for (std::size_t p = 0; n[t] && p < K; ++p) out[t * K + p] /= double(n[t]);
  return out;
}

MeanStd mean_std(const std::vector<double>& v) {
  MeanStd r;
  if (v.empty()) return r;
  for (double x : v) r.mean += x;
  r.mean /= double(v.size());
  double ss = 0.0;
  for (double x : v) ss += (x - r.mean) * (x - r.mean);
  r.std = std::sqrt(ss / double(v.size()));
  return r;
}

std::vector<std::vector<double>> matrix_rows(const std::vector<double>& m, std::size_t K) {
  std::vector<std::vector<double>> r(K);
  for (std::size_t t = 0; t < K; ++t) r[t].assign(m.begin() + long(t * K), m.begin() + long((t + 1) * K));
  return r;
}

Interval wilson_interval(int64_t successes, int64_t n, double z) {
  if (n <= 0) return {};
  const double N = double(n), p = double(successes) / N, z2 = z * z;
  const double centre = (p + z2 / (2 * N)) / (1 + z2 / N);
  const double half = z / (1 + z2 / N) * std::sqrt(p * (1 - p) / N + z2 / (4 * N * N));
  return {successes == 0 ? 0.0 : std::max(0.0, centre - half), successes == n ? 1.0 : std::min(1.0, centre + half)};
}

Interval mean_interval95(const std::vector<double>& v) {
  const MeanStd m = mean_std(v);
  if (v.size() < 2) return {m.mean, m.mean};
  // Student-t 0.975 quantiles for 1..30 degrees of freedom; beyond, the
  // Cornish-Fisher expansion around the normal quantile (within 0.001 there).
  static constexpr double kT975[30] = {12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
                                       2.201,  2.179, 2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086,
                                       2.080,  2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042};
  const double n = double(v.size()), df = n - 1, z = 1.959963984540054;
  double t = 0;
  if (v.size() - 1 <= 30) {
    t = kT975[v.size() - 2];
  } else {
    const double z3 = z * z * z, z5 = z3 * z * z, z7 = z5 * z * z;
    t = z + (z3 + z) / (4 * df) + (5 * z5 + 16 * z3 + 3 * z) / (96 * df * df) +
        (3 * z7 + 19 * z5 + 17 * z3 - 15 * z) / (384 * df * df * df);
  }
  const double half = t * m.std * std::sqrt(n / df) / std::sqrt(n);  // sample sd = population sd * sqrt(n / df)
  return {m.mean - half, m.mean + half};
}

std::string confusion_markdown(const std::vector<double>& m, const std::vector<std::string>& classes, int digits) {
  const std::size_t K = classes.size();
  std::string s = "| true \\ predicted |";
  for (std::size_t p = 0; p < K; ++p) s += " " + classes[p] + " |";
  s += "\n|---|";
  for (std::size_t p = 0; p < K; ++p) s += "---|";
  s += "\n";
  char buf[64];
  for (std::size_t t = 0; t < K; ++t) {
    s += "| " + classes[t] + " |";
    for (std::size_t p = 0; p < K; ++p) {
      std::snprintf(buf, sizeof buf, " %.*f |", digits, t * K + p < m.size() ? m[t * K + p] : 0.0);
      s += buf;
    }
    s += "\n";
  }
  return s;
}

}  // namespace plies
