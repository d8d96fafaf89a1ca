#include "models/logreg.hpp"

// GCC 12 warns -Wmaybe-uninitialized inside its own AVX-512 intrinsics
// (avx512fintrin.h) wherever Eigen's vectorised kernels inline into this file:
// a false positive, GCC bug 105593, fixed in GCC 13.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include <Eigen/Dense>
#include <algorithm>
#include <cmath>
#include <deque>

#include "src/error.hpp"

namespace plies {

namespace {

using Mat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Vec = Eigen::VectorXd;

// Scaled objective F = mean CE + ||W||^2 / (2 C n) and its gradient; x =
// [W (K x C row-major), b (K)].
struct Objective {
  const Mat& Z;                   // [n, C]
  const std::vector<int32_t>& y;  // [n]
  std::size_t C, K;
  double inv_cn;
  Mat logits;  // [n, K] scratch

  double operator()(const Vec& x, Vec& g) {
    const std::size_t n = std::size_t(Z.rows());
    Eigen::Map<const Mat> W(x.data(), long(K), long(C));
    Eigen::Map<const Vec> b(x.data() + K * C, long(K));
    logits.noalias() = Z * W.transpose();
    logits.rowwise() += b.transpose();
    double ce = 0;
    for (std::size_t i = 0; i < n; ++i) {
      auto row = logits.row(long(i));
      const double mx = row.maxCoeff();
      double sum = 0;
      for (std::size_t k = 0; k < K; ++k) sum += std::exp(row(long(k)) - mx);
      const double lse = mx + std::log(sum);
      ce += lse - row(long(y[i]));
      for (std::size_t k = 0; k < K; ++k) row(long(k)) = std::exp(row(long(k)) - lse);  // P
      row(long(y[i])) -= 1.0;                                                         // P - Y
    }
    const double inv_n = 1.0 / double(n);
    g.resize(x.size());
    Eigen::Map<Mat> gW(g.data(), long(K), long(C));
    gW.noalias() = logits.transpose() * Z;
    gW *= inv_n;
    gW += inv_cn * W;
    Eigen::Map<Vec> gb(g.data() + K * C, long(K));
    gb = logits.colwise().sum().transpose() * inv_n;
    return ce * inv_n + 0.5 * inv_cn * W.squaredNorm();
  }
};

}  // namespace

LogregOptions logreg_options(const ModelSpec& spec) {
  if (spec.name != "logreg") throw UsageError("model '" + spec.name + "' is not logreg");
  spec.require_known({"C", "max_iter", "tol"});
  LogregOptions o;
  o.C = spec.get_double("C", 1.0);
  if (!(o.C > 0) || !std::isfinite(o.C)) throw UsageError("model 'logreg': C must be a positive number, got '" + spec.get_string("C", "") + "'");
  o.max_iter = spec.get_int("max_iter", 250);
  if (o.max_iter < 1) throw UsageError("model 'logreg': max_iter must be at least 1, got " + std::to_string(o.max_iter));
  o.tol = spec.get_double("tol", 1e-8);
  if (!(o.tol > 0) || !std::isfinite(o.tol)) throw UsageError("model 'logreg': tol must be a positive number");
  return o;
}

std::unique_ptr<LogregPredictor> fit_logreg(const LogregOptions& opt, const float* Zf, const int32_t* yp, std::size_t n,
                                            std::size_t C, std::size_t K, LogregFitInfo* info) {
  if (n == 0 || C == 0 || K == 0) throw Error("logreg: nothing to fit (no readings, channels or classes)");
  Mat Z(static_cast<long>(n), static_cast<long>(C));
  std::vector<int32_t> y(yp, yp + n);
  for (std::size_t i = 0; i < n; ++i) {
    if (y[i] < 0 || std::size_t(y[i]) >= K) throw Error("logreg: label " + std::to_string(y[i]) + " outside [0, " + std::to_string(K) + ")");
    for (std::size_t c = 0; c < C; ++c) Z(long(i), long(c)) = Zf[i * C + c];
  }
  Objective F{Z, y, C, K, 1.0 / (opt.C * double(n)), Mat(long(n), long(K))};
  const long D = long(K * (C + 1));
  Vec x = Vec::Zero(D), g(D), xn(D), gn(D);
  double f = F(x, g);

  // L-BFGS, two-loop recursion with memory m.
  const std::size_t m = 10;
  std::deque<Vec> S, Y;
  std::deque<double> rho;
  std::vector<double> alpha(m);
  long long iter = 0;
  for (; iter < opt.max_iter; ++iter) {
    if (g.lpNorm<Eigen::Infinity>() < opt.tol) break;
    Vec d = -g;
    for (std::size_t k = S.size(); k-- > 0;) {
      alpha[k] = rho[k] * S[k].dot(d);
      d -= alpha[k] * Y[k];
    }
    if (!S.empty()) d *= S.back().dot(Y.back()) / Y.back().squaredNorm();
    for (std::size_t k = 0; k < S.size(); ++k) {
      const double beta = rho[k] * Y[k].dot(d);
      d += (alpha[k] - beta) * S[k];
    }
    double gd = g.dot(d);
    if (!(gd < 0)) {  // not a descent direction: restart from steepest descent
      S.clear(), Y.clear(), rho.clear();
      d = -g;
      gd = g.dot(d);
    }
    double step = S.empty() ? std::min(1.0, 1.0 / g.lpNorm<Eigen::Infinity>()) : 1.0;
    double fn = 0;
    bool accepted = false;
    for (int ls = 0; ls < 60; ++ls, step *= 0.5) {
      xn = x + step * d;
      fn = F(xn, gn);
      if (std::isfinite(fn) && fn <= f + 1e-4 * step * gd) {
        accepted = true;
        break;
      }
    }
    if (!accepted) break;  // no decrease left at double precision
    Vec s = xn - x, yv = gn - g;
    const double sy = s.dot(yv);
    if (sy > 1e-16 * s.norm() * yv.norm()) {
      if (S.size() == m) S.pop_front(), Y.pop_front(), rho.pop_front();
      S.push_back(std::move(s));
      Y.push_back(std::move(yv));
      rho.push_back(1.0 / sy);
    }
    x.swap(xn);
    g.swap(gn);
    const double f_old = f;
    f = fn;
    if (f_old - f <= 1e-16 * std::max(1.0, std::fabs(f)) && g.lpNorm<Eigen::Infinity>() < 1e3 * opt.tol) break;
  }
  if (info) {
    info->iterations = iter;
    info->max_abs_grad = g.lpNorm<Eigen::Infinity>();
    info->objective = f;
  }
  std::vector<double> W(x.data(), x.data() + K * C), b(x.data() + K * C, x.data() + K * (C + 1));
  return std::make_unique<LogregPredictor>(C, K, std::move(W), std::move(b));
}

}  // namespace plies
