#include "models/forest.hpp"

#include <algorithm>
#include <atomic>
#include <cfloat>
#include <cmath>
#include <mutex>
#include <thread>

#include "src/error.hpp"
#include "src/interrupt.hpp"
#include "src/rng.hpp"

namespace plies {

namespace {

constexpr double kFeatureThreshold = 1e-7;  // scikit-learn's FEATURE_THRESHOLD

struct Tree {
  std::vector<int32_t> feature, left, right;
  std::vector<double> threshold;
  std::vector<float> value;  // [nodes, K]
};

struct Keyed {
  float v;
  int32_t i;
};

class TreeBuilder {
 public:
  TreeBuilder(const float* Z, const int32_t* y, std::size_t n, std::size_t C, std::size_t K, std::size_t max_features,
              long long max_depth, long long min_samples_split)
      : Z_(Z), y_(y), n_(n), C_(C), K_(K), mtry_(max_features), max_depth_(max_depth), min_split_(min_samples_split),
        weight_(n), buf_(n), features_(C), total_(K), left_(K) {}

  Tree build(uint64_t seed) {
    Rng rng(seed);
    std::fill(weight_.begin(), weight_.end(), 0.0);
    for (std::size_t d = 0; d < n_; ++d) weight_[rng.below(n_)] += 1.0;
    samples_.clear();
    for (std::size_t i = 0; i < n_; ++i)
      if (weight_[i] > 0) samples_.push_back(int32_t(i));
    for (std::size_t c = 0; c < C_; ++c) features_[c] = int32_t(c);

    Tree t;
    struct Item {
      std::size_t start, end;
      long long depth;
      int32_t parent;
      bool is_left;
    };
    std::vector<Item> stack{{0, samples_.size(), 0, -1, false}};
    while (!stack.empty()) {
      const Item it = stack.back();
      stack.pop_back();
      const int32_t id = int32_t(t.feature.size());
      if (it.parent >= 0) (it.is_left ? t.left : t.right)[std::size_t(it.parent)] = id;

      std::fill(total_.begin(), total_.end(), 0.0);
      for (std::size_t s = it.start; s < it.end; ++s) total_[std::size_t(y_[samples_[s]])] += weight_[std::size_t(samples_[s])];
      double w = 0, sq = 0;
      for (double c : total_) w += c, sq += c * c;
      const double impurity = 1.0 - sq / (w * w);
      const std::size_t count = it.end - it.start;
      bool leaf = (max_depth_ > 0 && it.depth >= max_depth_) || count < std::size_t(min_split_) || count < 2 ||
                  impurity <= DBL_EPSILON;
      int32_t best_f = -1;
      double best_thr = 0;
      std::size_t pos = 0;
      if (!leaf) {
        best_f = best_split(it.start, it.end, w, rng, best_thr);
        leaf = best_f < 0;
      }
      if (!leaf) {
        const auto mid = std::partition(samples_.begin() + long(it.start), samples_.begin() + long(it.end), [&](int32_t s) {
          return double(Z_[std::size_t(s) * C_ + std::size_t(best_f)]) <= best_thr;
        });
        pos = std::size_t(mid - samples_.begin());
        if (pos == it.start || pos == it.end) leaf = true;  // cannot happen with a valid threshold
      }
      t.feature.push_back(leaf ? -1 : best_f);
      t.threshold.push_back(leaf ? 0.0 : best_thr);
      t.left.push_back(-1);
      t.right.push_back(-1);
      for (double c : total_) t.value.push_back(float(c / w));
      if (!leaf) {
        stack.push_back({pos, it.end, it.depth + 1, id, false});
        stack.push_back({it.start, pos, it.depth + 1, id, true});
      }
    }
    return t;
  }

 private:
  // Best Gini split of samples_[start, end) over mtry_ features drawn without
  // replacement (more if all drawn so far are constant here); returns the
  // feature or -1.
  int32_t best_split(std::size_t start, std::size_t end, double w, Rng& rng, double& thr) {
    const std::size_t m = end - start;
    double best = -INFINITY;
    int32_t best_f = -1;
    // As scikit-learn: every drawn feature counts towards max_features, but
    // the search goes on until at least one non-constant feature was seen.
    std::size_t visited = 0, tried = 0;
    for (std::size_t d = 0; d < C_ && (visited < mtry_ || tried == 0); ++d) {
      ++visited;
      std::swap(features_[d], features_[d + std::size_t(rng.below(C_ - d))]);
      const std::size_t f = std::size_t(features_[d]);
      float lo = INFINITY, hi = -INFINITY;
      for (std::size_t k = 0; k < m; ++k) {
        const int32_t s = samples_[start + k];
        const float v = Z_[std::size_t(s) * C_ + f];
        buf_[k] = {v, s};
        lo = std::min(lo, v);
        hi = std::max(hi, v);
      }
      if (double(hi) <= double(lo) + kFeatureThreshold) continue;  // constant in this node
      ++tried;
      std::sort(buf_.begin(), buf_.begin() + long(m), [](const Keyed& a, const Keyed& b) { return a.v < b.v; });
      std::fill(left_.begin(), left_.end(), 0.0);
      double wl = 0;
      for (std::size_t p = 0; p + 1 < m; ++p) {
        const double sw = weight_[std::size_t(buf_[p].i)];
        left_[std::size_t(y_[buf_[p].i])] += sw;
        wl += sw;
        if (double(buf_[p + 1].v) <= double(buf_[p].v) + kFeatureThreshold) continue;
        const double wr = w - wl;
        double sl = 0, sr = 0;
        for (std::size_t k = 0; k < K_; ++k) {
          const double r = total_[k] - left_[k];
          sl += left_[k] * left_[k];
          sr += r * r;
        }
        const double proxy = sl / wl + sr / wr;
        if (proxy > best) {
          best = proxy;
          best_f = int32_t(f);
          double t = double(buf_[p].v) / 2.0 + double(buf_[p + 1].v) / 2.0;
          if (t == double(buf_[p + 1].v) || std::isinf(t)) t = double(buf_[p].v);
          thr = t;
        }
      }
    }
    return best_f;
  }

  const float* Z_;
  const int32_t* y_;
  std::size_t n_, C_, K_, mtry_;
  long long max_depth_, min_split_;
  std::vector<double> weight_;    // [n] bootstrap multiplicity
  std::vector<int32_t> samples_;  // readings drawn at least once, partitioned by node
  std::vector<Keyed> buf_;
  std::vector<int32_t> features_;
  std::vector<double> total_, left_;  // [K]
};

}  // namespace

ForestOptions forest_options(const ModelSpec& spec) {
  if (spec.name != "forest") throw UsageError("model '" + spec.name + "' is not forest");
  spec.require_known({"trees", "max_depth", "min_samples_split", "max_features", "seed"});
  ForestOptions o;
  o.trees = spec.get_int("trees", 100);
  if (o.trees < 1 || o.trees > 100000)
    throw UsageError("model 'forest': trees must be in [1, 100000], got " + std::to_string(o.trees));
  o.max_depth = spec.get_int("max_depth", 0);
  if (o.max_depth < 0) throw UsageError("model 'forest': max_depth must be >= 0 (0 = unlimited), got " + std::to_string(o.max_depth));
  o.min_samples_split = spec.get_int("min_samples_split", 2);
  if (o.min_samples_split < 2) throw UsageError("model 'forest': min_samples_split must be at least 2, got " + std::to_string(o.min_samples_split));
  o.max_features = spec.get_string("max_features", "sqrt");
  if (o.max_features != "sqrt" && o.max_features != "log2" && o.max_features != "all") {
    const long long k = spec.get_int("max_features", 0);
    if (k < 1) throw UsageError("model 'forest': max_features must be sqrt, log2, all or a positive count, got '" + o.max_features + "'");
  }
  if (spec.has("seed")) {
    const long long s = spec.get_int("seed", 0);
    if (s < 0) throw UsageError("model 'forest': seed must be >= 0");
    o.seed = uint64_t(s);
  }
  return o;
}

std::size_t forest_max_features(const ForestOptions& opt, std::size_t C) {
  if (opt.max_features == "sqrt") return std::max<std::size_t>(1, std::size_t(std::sqrt(double(C))));
  if (opt.max_features == "log2") return std::max<std::size_t>(1, std::size_t(std::log2(double(C))));
  if (opt.max_features == "all") return C;
  const std::size_t k = std::size_t(std::stoll(opt.max_features));
  if (k > C)
    throw UsageError("model 'forest': max_features=" + opt.max_features + " exceeds the " + std::to_string(C) + " channels");
  return k;
}

std::unique_ptr<ForestPredictor> fit_forest(const ForestOptions& opt, const float* Z, const int32_t* y, std::size_t n,
                                            std::size_t C, std::size_t K, uint64_t seed, int threads) {
  if (n == 0 || C == 0 || K == 0) throw Error("forest: nothing to fit (no readings, channels or classes)");
  if (n > std::size_t(INT32_MAX)) throw Error("forest: more than 2^31 readings");
  for (std::size_t i = 0; i < n; ++i)
    if (y[i] < 0 || std::size_t(y[i]) >= K) throw Error("forest: label " + std::to_string(y[i]) + " outside [0, " + std::to_string(K) + ")");
  const std::size_t mtry = forest_max_features(opt, C);
  const uint64_t base = opt.seed ? *opt.seed : seed;
  const std::size_t T = std::size_t(opt.trees);
  std::vector<Tree> trees(T);
  std::atomic<std::size_t> next{0};
  std::exception_ptr failure;
  std::mutex failure_mutex;
  auto worker = [&] {
    try {
      TreeBuilder b(Z, y, n, C, K, mtry, opt.max_depth, opt.min_samples_split);
      for (std::size_t t; (t = next.fetch_add(1)) < T;) {
        throw_if_stop_requested();  // Python's Ctrl-C (src/interrupt.hpp)
        trees[t] = b.build(derive_seed(base, t));
      }
    } catch (...) {
      std::lock_guard<std::mutex> lock(failure_mutex);
      if (!failure) failure = std::current_exception();
      next = T;
    }
  };
  const std::size_t nthreads = std::min<std::size_t>(std::size_t(std::max(threads, 1)), T);
  if (nthreads <= 1) {
    worker();
  } else {
    std::vector<std::thread> pool;
    for (std::size_t t = 0; t < nthreads; ++t) pool.emplace_back(worker);
    for (auto& th : pool) th.join();
  }
  if (failure) std::rethrow_exception(failure);

  ForestWeights w;
  w.num_features = C;
  w.num_classes = K;
  w.offsets.push_back(0);
  for (const Tree& t : trees) {
    const int32_t base_id = int32_t(w.feature.size());
    for (std::size_t i = 0; i < t.feature.size(); ++i) {
      w.feature.push_back(t.feature[i]);
      w.left.push_back(t.left[i] < 0 ? -1 : t.left[i] + base_id);
      w.right.push_back(t.right[i] < 0 ? -1 : t.right[i] + base_id);
    }
    w.threshold.insert(w.threshold.end(), t.threshold.begin(), t.threshold.end());
    w.value.insert(w.value.end(), t.value.begin(), t.value.end());
    w.offsets.push_back(int64_t(w.feature.size()));
  }
  return std::make_unique<ForestPredictor>(std::move(w));
}

}  // namespace plies
