// RBF SVM training with libsvm (3.24, the solver scikit-learn wraps).
#include "models/svm.hpp"

#include <libsvm/svm.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <mutex>
#include <thread>

#include "src/error.hpp"
#include "src/interrupt.hpp"
#include "src/rng.hpp"

namespace plies {

namespace {

void quiet(const char*) {}

struct ModelDeleter {
  void operator()(svm_model* m) const { svm_free_and_destroy_model(&m); }
};
using ModelPtr = std::unique_ptr<svm_model, ModelDeleter>;

svm_parameter make_param(const SvmOptions& opt, double gamma) {
  svm_parameter p{};
  p.svm_type = C_SVC;
  p.kernel_type = RBF;
  p.degree = 3;
  p.gamma = gamma;
  p.coef0 = 0;
  p.cache_size = 200;  // MB, scikit-learn's default
  p.eps = opt.tol;
  p.C = opt.C;
  p.nr_weight = 0;
  p.weight_label = nullptr;
  p.weight = nullptr;
  p.nu = 0.5;
  p.p = 0.1;
  p.shrinking = 1;
  p.probability = 0;
  return p;
}

// Trains one binary problem (y = +1 first, then -1) and checks libsvm's verdict.
ModelPtr train(const svm_problem& prob, const svm_parameter& param) {
  if (const char* err = svm_check_parameter(&prob, &param)) throw Error(std::string("svm: libsvm: ") + err);
  return ModelPtr(svm_train(&prob, &param));
}

// Platt's sigmoid fit with Lin, Lin and Weng's Newton method, as libsvm's
// sigmoid_train: dec [l] decision values, labels [l] (+1 / -1).
void sigmoid_train(int l, const double* dec, const double* labels, double& A, double& B) {
  double prior1 = 0, prior0 = 0;
  for (int i = 0; i < l; ++i) (labels[i] > 0 ? prior1 : prior0) += 1;
  const int max_iter = 100;
  const double min_step = 1e-10, sigma = 1e-12, eps = 1e-5;
  const double hi = (prior1 + 1.0) / (prior1 + 2.0), lo = 1 / (prior0 + 2.0);
  std::vector<double> t(static_cast<std::size_t>(l));
  A = 0.0;
  B = std::log((prior0 + 1.0) / (prior1 + 1.0));
  double fval = 0.0;
  for (int i = 0; i < l; ++i) {
    t[i] = labels[i] > 0 ? hi : lo;
    const double f = dec[i] * A + B;
    fval += f >= 0 ? t[i] * f + std::log(1 + std::exp(-f)) : (t[i] - 1) * f + std::log(1 + std::exp(f));
  }
  for (int iter = 0; iter < max_iter; ++iter) {
    double h11 = sigma, h22 = sigma, h21 = 0, g1 = 0, g2 = 0;
    for (int i = 0; i < l; ++i) {
      const double f = dec[i] * A + B;
      double p, q;
      if (f >= 0) {
        p = std::exp(-f) / (1.0 + std::exp(-f));
        q = 1.0 / (1.0 + std::exp(-f));
      } else {
        p = 1.0 / (1.0 + std::exp(f));
        q = std::exp(f) / (1.0 + std::exp(f));
      }
      const double d2 = p * q;
      h11 += dec[i] * dec[i] * d2;
      h22 += d2;
      h21 += dec[i] * d2;
      const double d1 = t[i] - p;
      g1 += dec[i] * d1;
      g2 += d1;
    }
    if (std::fabs(g1) < eps && std::fabs(g2) < eps) break;
    const double det = h11 * h22 - h21 * h21;
    const double dA = -(h22 * g1 - h21 * g2) / det, dB = -(-h21 * g1 + h11 * g2) / det;
    const double gd = g1 * dA + g2 * dB;
    double step = 1;
    while (step >= min_step) {
      const double nA = A + step * dA, nB = B + step * dB;
      double nf = 0.0;
      for (int i = 0; i < l; ++i) {
        const double f = dec[i] * nA + nB;
        nf += f >= 0 ? t[i] * f + std::log(1 + std::exp(-f)) : (t[i] - 1) * f + std::log(1 + std::exp(f));
      }
      if (nf < fval + 0.0001 * step * gd) {
        A = nA;
        B = nB;
        fval = nf;
        break;
      }
      step /= 2.0;
    }
    if (step < min_step) break;  // line search fails
  }
}

// libsvm's svm_binary_svc_probability on one pair's problem, with a seeded
// Fisher-Yates shuffle: 5-fold decision values, then the sigmoid.
void binary_probability(const svm_problem& prob, const svm_parameter& param, uint64_t seed, double& A, double& B) {
  const int l = prob.l, nr_fold = 5;
  std::vector<int> perm(static_cast<std::size_t>(l));
  for (int i = 0; i < l; ++i) perm[i] = i;
  Rng rng(seed);
  for (int i = 0; i < l; ++i) std::swap(perm[i], perm[i + int(rng.below(uint64_t(l - i)))]);
  std::vector<double> dec(static_cast<std::size_t>(l));
  std::vector<svm_node*> sx;
  std::vector<double> sy;
  for (int f = 0; f < nr_fold; ++f) {
    const int begin = f * l / nr_fold, end = (f + 1) * l / nr_fold;
    sx.clear();
    sy.clear();
    for (int j = 0; j < l; ++j)
      if (j < begin || j >= end) {
        sx.push_back(prob.x[perm[j]]);
        sy.push_back(prob.y[perm[j]]);
      }
    int pc = 0, nc = 0;
    for (double v : sy) (v > 0 ? pc : nc)++;
    if (pc == 0 && nc == 0) {
      for (int j = begin; j < end; ++j) dec[perm[j]] = 0;
    } else if (pc > 0 && nc == 0) {
      for (int j = begin; j < end; ++j) dec[perm[j]] = 1;
    } else if (pc == 0 && nc > 0) {
      for (int j = begin; j < end; ++j) dec[perm[j]] = -1;
    } else {
      svm_problem sub{int(sx.size()), sy.data(), sx.data()};
      ModelPtr m = train(sub, param);
      for (int j = begin; j < end; ++j) {
        double v = 0;
        svm_predict_values(m.get(), prob.x[perm[j]], &v);
        dec[perm[j]] = v * m->label[0];  // ensure +1 -1 order
      }
    }
  }
  sigmoid_train(l, dec.data(), prob.y, A, B);
}

}  // namespace

SvmOptions svm_options(const ModelSpec& spec) {
  if (spec.name != "svm") throw UsageError("model '" + spec.name + "' is not svm");
  spec.require_known({"C", "gamma", "probability", "tol"});
  SvmOptions o;
  o.C = spec.get_double("C", 1.0);
  if (!(o.C > 0) || !std::isfinite(o.C)) throw UsageError("model 'svm': C must be a positive number, got '" + spec.get_string("C", "") + "'");
  o.gamma = spec.get_string("gamma", "scale");
  if (o.gamma != "scale" && o.gamma != "auto") {
    o.gamma_value = spec.get_double("gamma", 0.0);
    if (!(o.gamma_value > 0) || !std::isfinite(o.gamma_value))
      throw UsageError("model 'svm': gamma must be scale, auto or a positive number, got '" + o.gamma + "'");
  }
  const long long prob = spec.get_int("probability", 0);
  if (prob != 0 && prob != 1) throw UsageError("model 'svm': probability must be 0 or 1, got '" + spec.get_string("probability", "") + "'");
  o.probability = prob == 1;
  o.tol = spec.get_double("tol", 1e-3);
  if (!(o.tol > 0) || !std::isfinite(o.tol)) throw UsageError("model 'svm': tol must be a positive number");
  return o;
}

double svm_gamma(const SvmOptions& opt, const float* Z, std::size_t n, std::size_t C) {
  if (opt.gamma == "auto") return 1.0 / double(C);
  if (opt.gamma != "scale") return opt.gamma_value;
  const std::size_t N = n * C;
  double mean = 0;
  for (std::size_t i = 0; i < N; ++i) mean += Z[i];
  mean /= double(N);
  double var = 0;
  for (std::size_t i = 0; i < N; ++i) var += (double(Z[i]) - mean) * (double(Z[i]) - mean);
  var /= double(N);
  return var != 0 ? 1.0 / (double(C) * var) : 1.0;
}

std::unique_ptr<SvmPredictor> fit_svm(const SvmOptions& opt, const float* Z, const int32_t* y, std::size_t n,
                                      std::size_t C, std::size_t K, uint64_t seed, int threads) {
  static std::once_flag silence;
  std::call_once(silence, [] { svm_set_print_string_function(&quiet); });
  if (n == 0 || C == 0 || K == 0) throw Error("svm: nothing to fit (no readings, channels or classes)");

  // Group the readings by class (ascending ids, original order inside a
  // class): libsvm's svm_group_classes as scikit-learn sorts it.
  std::vector<std::vector<std::size_t>> members(K);
  for (std::size_t i = 0; i < n; ++i) {
    if (y[i] < 0 || std::size_t(y[i]) >= K) throw Error("svm: label " + std::to_string(y[i]) + " outside [0, " + std::to_string(K) + ")");
    members[std::size_t(y[i])].push_back(i);
  }
  SvmWeights w;
  w.num_features = C;
  w.num_classes = K;
  std::vector<std::size_t> order, start, count;
  for (std::size_t k = 0; k < K; ++k)
    if (!members[k].empty()) {
      w.classes.push_back(int32_t(k));
      start.push_back(order.size());
      count.push_back(members[k].size());
      order.insert(order.end(), members[k].begin(), members[k].end());
    }
  const std::size_t Kp = w.classes.size(), P = Kp * (Kp - 1) / 2;
  w.gamma = svm_gamma(opt, Z, n, C);

  // Dense rows in libsvm's sparse format, every index present (zeros too),
  // so sums run in the same order as scikit-learn's dense build.
  std::vector<svm_node> nodes(n * (C + 1));
  std::vector<svm_node*> rows(n);
  for (std::size_t r = 0; r < n; ++r) {
    svm_node* row = nodes.data() + r * (C + 1);
    const float* z = Z + order[r] * C;
    for (std::size_t c = 0; c < C; ++c) row[c] = {int(c) + 1, double(z[c])};
    row[C] = {-1, 0.0};
    rows[r] = row;
  }
  const svm_parameter param = make_param(opt, w.gamma);

  // One binary problem per pair, trained in parallel: alpha [ci + cj], rho.
  struct PairFit {
    std::vector<double> alpha;
    double rho = 0, prob_a = 0, prob_b = 0;
  };
  std::vector<PairFit> fits(P);
  std::vector<std::pair<std::size_t, std::size_t>> pairs;
  for (std::size_t i = 0; i < Kp; ++i)
    for (std::size_t j = i + 1; j < Kp; ++j) pairs.emplace_back(i, j);
  std::atomic<std::size_t> next{0};
  std::exception_ptr failure;
  std::mutex failure_mutex;
  auto worker = [&] {
    std::vector<svm_node*> x;
    std::vector<double> yy;
    for (std::size_t p; (p = next.fetch_add(1)) < P;) {
      try {
        throw_if_stop_requested();  // Python's Ctrl-C (src/interrupt.hpp); libsvm has no hook inside a pair
        const auto [i, j] = pairs[p];
        const std::size_t ci = count[i], cj = count[j];
        x.assign(rows.begin() + long(start[i]), rows.begin() + long(start[i] + ci));
        x.insert(x.end(), rows.begin() + long(start[j]), rows.begin() + long(start[j] + cj));
        yy.assign(ci, 1.0);
        yy.insert(yy.end(), cj, -1.0);
        const svm_problem prob{int(ci + cj), yy.data(), x.data()};
        PairFit& f = fits[p];
        if (opt.probability) binary_probability(prob, param, derive_seed(seed, p), f.prob_a, f.prob_b);
        ModelPtr m = train(prob, param);
        if (m->nr_class != 2 || m->label[0] != 1) throw Error("svm: libsvm returned an unexpected pair model");
        f.alpha.assign(ci + cj, 0.0);
        for (int s = 0; s < m->l; ++s) f.alpha[std::size_t(m->sv_indices[s] - 1)] = m->sv_coef[0][s];
        f.rho = m->rho[0];
      } catch (...) {
        std::lock_guard<std::mutex> lock(failure_mutex);
        if (!failure) failure = std::current_exception();
        next = P;
      }
    }
  };
  const std::size_t nthreads = std::max<std::size_t>(1, std::min<std::size_t>(std::size_t(std::max(threads, 1)), P));
  if (nthreads <= 1) {
    worker();
  } else {
    std::vector<std::thread> pool;
    for (std::size_t t = 0; t < nthreads; ++t) pool.emplace_back(worker);
    for (auto& t : pool) t.join();
  }
  if (failure) std::rethrow_exception(failure);

  // Assemble as svm_train: a reading is a support vector if its alpha is
  // non-zero in any pair; classifier (i,j)'s coefficients of class i live in
  // coef[j-1][..], of class j in coef[i][..].
  std::vector<char> nonzero(n, 0);
  for (std::size_t p = 0; p < P; ++p) {
    const auto [i, j] = pairs[p];
    for (std::size_t k = 0; k < count[i]; ++k)
      if (std::fabs(fits[p].alpha[k]) > 0) nonzero[start[i] + k] = 1;
    for (std::size_t k = 0; k < count[j]; ++k)
      if (std::fabs(fits[p].alpha[count[i] + k]) > 0) nonzero[start[j] + k] = 1;
  }
  std::vector<std::size_t> nz_start(Kp);
  std::size_t L = 0;
  for (std::size_t i = 0; i < Kp; ++i) {
    nz_start[i] = L;
    int32_t c = 0;
    for (std::size_t k = 0; k < count[i]; ++k)
      if (nonzero[start[i] + k]) {
        ++c;
        const float* z = Z + order[start[i] + k] * C;
        w.sv.insert(w.sv.end(), z, z + C);
      }
    w.nsv.push_back(c);
    L += std::size_t(c);
  }
  w.coef.assign(Kp > 0 ? (Kp - 1) * L : 0, 0.0);
  for (std::size_t p = 0; p < P; ++p) {
    const auto [i, j] = pairs[p];
    std::size_t q = nz_start[i];
    for (std::size_t k = 0; k < count[i]; ++k)
      if (nonzero[start[i] + k]) w.coef[(j - 1) * L + q++] = fits[p].alpha[k];
    q = nz_start[j];
    for (std::size_t k = 0; k < count[j]; ++k)
      if (nonzero[start[j] + k]) w.coef[i * L + q++] = fits[p].alpha[count[i] + k];
    w.rho.push_back(fits[p].rho);
    if (opt.probability) {
      w.prob_a.push_back(fits[p].prob_a);
      w.prob_b.push_back(fits[p].prob_b);
    }
  }
  return std::make_unique<SvmPredictor>(std::move(w));
}

}  // namespace plies
