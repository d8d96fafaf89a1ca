// Exact kNN (see the header for the parity rules). Compiled with
// -ffp-contract=off: the double distance must round exactly like
// scikit-learn's (no fused multiply-add).
#include "infer/knn_predictor.hpp"

// Eigen's AVX-512 kernels trip GCC 12's -Wmaybe-uninitialized inside
// avx512fintrin.h: a false positive (GCC bug 105593, fixed in GCC 13).
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"

#include <algorithm>
#include <cmath>
#include <limits>
#include <thread>

#include <Eigen/Eigenvalues>

#include "infer/knn_kernel.hpp"
#include "src/error.hpp"

namespace plies {

namespace {

constexpr std::size_t kChunkBlocks = 16;                                  // brute: blocks per kernel call
constexpr std::size_t kChunk = kChunkBlocks * knn_kernel::kLanes;  // readings per kernel call (1 KB of floats)

// numpy's pairwise summation (add.reduce over a contiguous row): the first
// element seeds the accumulator, the rest go through pairwise_sum.
double np_pairwise(const double* a, std::size_t n) {
  if (n < 8) {
    double r = -0.0;
    for (std::size_t i = 0; i < n; ++i) r += a[i];
    return r;
  }
  if (n <= 128) {
    double r[8];
    for (int j = 0; j < 8; ++j) r[j] = a[j];
    std::size_t i = 8;
    for (; i < n - (n % 8); i += 8)
      for (int j = 0; j < 8; ++j) r[j] += a[i + j];
    double res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
    for (; i < n; ++i) res += a[i];
    return res;
  }
  std::size_t n2 = n / 2;
  n2 -= n2 % 8;
  return np_pairwise(a, n2) + np_pairwise(a + n2, n - n2);
}

double np_sum(const double* a, std::size_t n) { return n == 0 ? 0.0 : a[0] + np_pairwise(a + 1, n - 1); }

// scikit-learn's euclidean_rdist in float64, channel order.
inline double exact_rdist(const float* x, const double* q, std::size_t C) noexcept {
  double s = 0.0;
  for (std::size_t c = 0; c < C; ++c) {
    const double d = q[c] - double(x[c]);
    s += d * d;
  }
  return s;
}

using Cand = std::pair<double, int32_t>;  // (squared distance, training index): lexicographic order is the rank

}  // namespace

struct KnnPredictor::Scratch {
  std::size_t lanes = 1;
  std::vector<double> qd;      // [C] the query in double
  std::vector<double> qr;      // tree: [C] the query in the PCA frame
  std::vector<float> qrf;      // tree: [P] qr in float, zero-padded
  float dq = 0.0f;             // tree: bound on |qrf - qr|
  float qnorm = 0.0f;          // tree: |qr|
  knn_kernel::LeafQuery lq;    // tree: the query against the leaf being scanned
  float slack = 0.0f;          // tree: pruning margin for the rotation's rounding
  std::vector<std::pair<float, int32_t>> nodeq;  // tree: the depth-first stack (pending far children)
  // brute, per lane (query of a batch of 8):
  std::vector<float> qm2;      // [lanes, C] -2 * (query - mean)
  std::vector<float> acc;      // [lanes, kChunk] kernel output
  std::vector<uint32_t> sel;   // [kChunk]
  std::vector<float> heap;     // [lanes, k] max-heap of upper bounds
  std::vector<int32_t> cand;   // [lanes, n] surviving readings
  std::vector<float> candl;    // [lanes, n] their lower bounds
  float nq1[8] = {}, nq2[8] = {}, thr[8] = {}, seed[8] = {};
  std::size_t hs[8] = {}, nc[8] = {};
  bool has_prev[8] = {};       // the lane's previous neighbours seed its threshold
  std::vector<int32_t> prev;   // [lanes, k]
  std::vector<Cand> best;      // brute: [n] re-rank buffer; tree: [k] max-heap
  std::size_t nbest = 0;
  std::vector<int32_t> idx;    // [k] result, ascending
  std::vector<double> dist;    // [k] Euclidean distances
  std::vector<double> w;       // [k] vote weights
  std::vector<double> vacc;    // [K]
  std::vector<double> tmpl;    // [k] weighted_mode template row
};

const char* knn_weights_name(KnnWeights w) { return w == KnnWeights::Distance ? "distance" : "uniform"; }
const char* knn_algorithm_name(KnnAlgorithm a) {
  return a == KnnAlgorithm::Brute ? "brute" : a == KnnAlgorithm::Tree ? "tree" : "auto";
}

KnnPredictor::KnnPredictor(KnnConfig cfg, std::vector<float> X, std::vector<int32_t> y, std::size_t C, std::size_t K)
    : cfg_(cfg), n_(y.size()), C_(C), K_(K), X_(std::move(X)), y_(std::move(y)) {
  if (C_ == 0) throw Error("knn: no channels");
  if (K_ == 0) throw Error("knn: no classes");
  if (X_.size() != n_ * C_)
    throw Error("knn: training readings hold " + std::to_string(X_.size()) + " values, expected " +
                std::to_string(n_) + " x " + std::to_string(C_));
  if (n_ > std::size_t(std::numeric_limits<int32_t>::max())) throw Error("knn: more than 2^31 training readings");
  if (cfg_.k < 1) throw Error("knn: k=" + std::to_string(cfg_.k) + ", expected k >= 1");
  if (std::size_t(cfg_.k) > n_)
    throw Error("knn: k=" + std::to_string(cfg_.k) + " is larger than the training set (" + std::to_string(n_) +
                " readings)");
  if (cfg_.leaf_size < 1) throw Error("knn: leaf_size must be >= 1");
  for (std::size_t i = 0; i < n_; ++i)
    if (y_[i] < 0 || std::size_t(y_[i]) >= K_)
      throw Error("knn: training label " + std::to_string(y_[i]) + " outside 0.." + std::to_string(K_ - 1));
  for (float v : X_)
    if (!std::isfinite(v)) throw Error("knn: training readings hold a NaN or infinite value");
  use_tree_ = cfg_.algorithm == KnnAlgorithm::Tree ||
              (cfg_.algorithm == KnnAlgorithm::Auto && n_ >= kTreeMinRows && C_ <= 32);
  if (use_tree_) {
    build_tree();
  } else {  // one leaf holding every reading, in training order
    perm_.resize(n_);
    for (std::size_t i = 0; i < n_; ++i) perm_[i] = int32_t(i);
    nodes_.assign(1, Node{0, int32_t(n_), -1, -1, -1, 0.0, 0, 0});
  }
  build_blocks();
  scratch_ = make_scratch();
}

KnnPredictor::~KnnPredictor() = default;

std::unique_ptr<KnnPredictor::Scratch> KnnPredictor::make_scratch(std::size_t lanes) const {
  auto s = std::make_unique<Scratch>();
  const std::size_t k = std::size_t(cfg_.k);
  s->lanes = lanes;
  s->qd.resize(C_);
  s->qr.resize(C_);
  s->qrf.assign(P_, 0.0f);
  if (use_tree_) s->nodeq.resize(nodes_.size() + 1);
  {
    s->qm2.resize(lanes * C_);
    s->acc.resize(lanes * kChunk);
    s->sel.resize(kChunk);
    s->heap.resize(lanes * k);
    s->prev.resize(lanes * k);
    s->cand.resize(lanes * n_);
    s->candl.resize(lanes * n_);
    s->best.resize(n_);
  }
  s->idx.resize(k);
  s->dist.resize(k);
  s->w.resize(k);
  s->vacc.resize(K_);
  s->tmpl.resize(k);
  return s;
}

// ---- brute force -----------------------------------------------------------
// Per query: lower and upper bounds L <= |q - x|^2 <= U from the float
// kernel; a max-heap of the k smallest U gives a threshold T >= the exact
// k-th distance; every reading with L <= T survives, and the survivors are
// re-ranked with the exact double distance. Exact by construction.
void KnnPredictor::brute_begin(const float* z, std::size_t lane, Scratch& s) const noexcept {
  float* qm2 = s.qm2.data() + lane * C_;
  double nq = 0.0;
  for (std::size_t c = 0; c < C_; ++c) {
    const float v = z[c] - mu_[c];
    qm2[c] = -2.0f * v;
    nq += double(v) * double(v);
  }
  const float g = gamma_ * float(nq) * (1.0f + 0x1.0p-20f);
  s.nq1[lane] = float(nq) - g;
  s.nq2[lane] = float(nq) + g;
  // Any k readings bound the k-th distance from above: the previous query's
  // neighbours (readings stream at 400 Hz, so consecutive queries are close)
  // make the scan's threshold tight from its first block.
  float seed = std::numeric_limits<float>::infinity();
  if (s.has_prev[lane]) {
    for (std::size_t c = 0; c < C_; ++c) s.qd[c] = double(z[c]);
    double worst = 0.0;
    const int32_t* p = s.prev.data() + lane * std::size_t(cfg_.k);
    for (int i = 0; i < cfg_.k; ++i)
      worst = std::max(worst, exact_rdist(X_.data() + std::size_t(p[i]) * C_, s.qd.data(), C_));
    seed = std::nextafter(float(worst * (1.0 + 1e-9) + 1e-300), std::numeric_limits<float>::infinity());
  }
  s.seed[lane] = seed;
  s.thr[lane] = seed;
  s.hs[lane] = 0;
  s.nc[lane] = 0;
}

constexpr std::size_t kScanDone = ~std::size_t(0);

namespace {
// The k smallest upper bounds seen, a max-heap h of hs <= k; thr = the k-th
// (or the seed, whichever is smaller) once k are in.
inline void heap_offer(float* h, std::size_t& hs, std::size_t k, float up, float seed, float& thr) noexcept {
  if (hs < k) {
    h[hs++] = up;
    std::push_heap(h, h + hs);
    if (hs == k) thr = std::min(h[0], seed);
  } else if (up < h[0]) {
    std::pop_heap(h, h + k);
    h[k - 1] = up;
    std::push_heap(h, h + k);
    thr = std::min(h[0], seed);
  }
}
}  // namespace

template <class Next>
void KnnPredictor::brute_scan(std::size_t lane, const float* acc, std::size_t first, Scratch& s,
                              Next next) const noexcept {
  const std::size_t k = std::size_t(cfg_.k);
  const float* g = gnx_.data() + first;
  float* h = s.heap.data() + lane * k;
  int32_t* cand = s.cand.data() + lane * n_;
  float* candl = s.candl.data() + lane * n_;
  std::size_t hs = s.hs[lane], nc = s.nc[lane];
  float thr = s.thr[lane];
  for (std::size_t j; (j = next()) != kScanDone;) {
    const float lo = s.nq1[lane] + acc[j] - g[j];
    const int32_t id = slot_[first + j];
    if (!(lo <= thr) || id < 0) continue;
    cand[nc] = id;
    candl[nc] = lo;
    ++nc;
    heap_offer(h, hs, k, s.nq2[lane] + acc[j] + g[j], s.seed[lane], thr);
  }
  s.hs[lane] = hs;
  s.nc[lane] = nc;
  s.thr[lane] = thr;
}

void KnnPredictor::brute_consider_mask(std::size_t lane, const float* acc, std::size_t first, uint32_t mask,
                                       Scratch& s) const noexcept {
  brute_scan(lane, acc, first, s, [&mask]() -> std::size_t {
    if (!mask) return kScanDone;
    const std::size_t j = std::size_t(__builtin_ctz(mask));
    mask &= mask - 1;
    return j;
  });
}

void KnnPredictor::brute_consider(std::size_t lane, const float* acc, std::size_t first, std::size_t m,
                                  Scratch& s) const noexcept {
  const std::size_t nsel =
      knn_kernel::select_le(acc, gnx_.data() + first, m, s.nq1[lane], s.thr[lane], s.sel.data());
  std::size_t t = 0;
  brute_scan(lane, acc, first, s, [&]() -> std::size_t { return t < nsel ? std::size_t(s.sel[t++]) : kScanDone; });
}

void KnnPredictor::brute_finish(std::size_t lane, Scratch& s) const noexcept {
  const std::size_t k = std::size_t(cfg_.k), C = C_;
  const int32_t* cand = s.cand.data() + lane * n_;
  const float* candl = s.candl.data() + lane * n_;
  const float thr = s.thr[lane];
  std::size_t nb = 0;
  for (std::size_t i = 0; i < s.nc[lane]; ++i)
    if (candl[i] <= thr) {
      const int32_t r = cand[i];
      s.best[nb++] = Cand{exact_rdist(X_.data() + std::size_t(r) * C, s.qd.data(), C), r};
    }
  Cand* bb = s.best.data();
  if (nb > k) std::nth_element(bb, bb + k, bb + nb);
  std::sort(bb, bb + k);
  s.nbest = k;
  int32_t* p = s.prev.data() + lane * k;
  for (std::size_t i = 0; i < k; ++i) p[i] = bb[i].second;
  s.has_prev[lane] = true;
}

void KnnPredictor::search_brute(const float* z, Scratch& s) const noexcept {
  constexpr std::size_t L = knn_kernel::kLanes;
  brute_begin(z, 0, s);
  for (std::size_t b0 = 0; b0 < nblocks_; b0 += kChunkBlocks) {
    const std::size_t nb = std::min(kChunkBlocks, nblocks_ - b0);
    knn_kernel::scan1(Xb_.data() + b0 * C_ * L, nx_.data() + b0 * L, s.qm2.data(), C_, nb, s.acc.data());
    brute_consider(0, s.acc.data(), b0 * L, nb * L, s);
  }
  for (std::size_t c = 0; c < C_; ++c) s.qd[c] = double(z[c]);
  brute_finish(0, s);
}

void KnnPredictor::search_brute8(const float* Z, Scratch& s) const noexcept {
  constexpr std::size_t L = knn_kernel::kLanes;
  for (std::size_t q = 0; q < 8; ++q) brute_begin(Z + q * C_, q, s);
  uint16_t masks[kChunkBlocks][8];
  for (std::size_t b0 = 0; b0 < nblocks_; b0 += kChunkBlocks) {
    const std::size_t nb = std::min(kChunkBlocks, nblocks_ - b0);
    uint32_t any = 0;
    for (std::size_t b = 0; b < nb; ++b)
      any |= knn_kernel::scan8_mask(Xb_.data() + (b0 + b) * C_ * L, nx_.data() + (b0 + b) * L,
                                    gnx_.data() + (b0 + b) * L, s.qm2.data(), C_, s.nq1, s.thr,
                                    s.acc.data() + b * L, kChunk, masks[b]);
    if (!any) continue;
    for (std::size_t q = 0; q < 8; ++q)
      for (std::size_t b = 0; b < nb; ++b)
        if (masks[b][q]) brute_consider_mask(q, s.acc.data() + q * kChunk + b * L, (b0 + b) * L, masks[b][q], s);
  }
}

// Lays the readings out for the float kernel, leaf by leaf (perm_ order),
// each leaf padded to whole blocks of 16.
//   |q - x|^2 = |q|^2 + |x|^2 - 2<q, x> in float, on centred data (the
// distance does not change, the norms and so the rounding shrink). Its error
// stays below (C + 8) 2^-24 (|q|^2 + |x|^2) including the centring; gamma
// doubles that thrice to cover the bounds' own rounding.
void KnnPredictor::build_blocks() {
  constexpr std::size_t L = knn_kernel::kLanes;
  gamma_ = 8.0f * float(C_ + 8) * 0x1.0p-24f;
  std::vector<double> mean(C_, 0.0);
  for (std::size_t i = 0; i < n_; ++i)
    for (std::size_t c = 0; c < C_; ++c) mean[c] += X_[i * C_ + c];
  mu_.resize(C_);
  for (std::size_t c = 0; c < C_; ++c) mu_[c] = float(mean[c] / double(n_));
  assign_leaf_blocks();
  // A tree never reads the float blocks (its leaves are scanned as codes,
  // and batches go through the tree): 68 bytes a reading saved.
  const bool floats = !use_tree_;
  if (floats) {
    Xb_.assign(nblocks_ * C_ * L, 0.0f);
    nx_.assign(nblocks_ * L, 1e30f);  // padding: never within any threshold
    gnx_.assign(nblocks_ * L, 0.0f);
  }
  slot_.assign(nblocks_ * L, -1);
  for (const auto& nd : nodes_) {
    if (nd.left >= 0) continue;
    for (int32_t r = nd.lo; r < nd.hi; ++r) {
      const std::size_t pos = std::size_t(nd.blo) * L + std::size_t(r - nd.lo), b = pos / L, j = pos % L;
      const std::size_t i = std::size_t(perm_[std::size_t(r)]);
      slot_[pos] = int32_t(i);
      if (!floats) continue;
      double nn = 0.0;
      for (std::size_t c = 0; c < C_; ++c) {
        const float v = X_[i * C_ + c] - mu_[c];
        Xb_[(b * C_ + c) * L + j] = v;
        nn += double(v) * double(v);
      }
      nx_[pos] = float(nn);
      gnx_[pos] = gamma_ * float(nn) * (1.0f + 0x1.0p-20f) + 1e-30f;
    }
  }
}

// Each leaf's readings take whole blocks of 16, leaf after leaf in node order.
void KnnPredictor::assign_leaf_blocks() {
  constexpr std::size_t L = knn_kernel::kLanes;
  nblocks_ = 0;
  for (auto& nd : nodes_)
    if (nd.left < 0) {
      nd.blo = int32_t(nblocks_);
      nblocks_ += (std::size_t(nd.hi - nd.lo) + L - 1) / L;
      nd.bhi = int32_t(nblocks_);
    }
}

// ---- KD-tree ---------------------------------------------------------------
// The tree splits the readings in their principal axes (PCA of the training
// set, in double): magnetometer channels are strongly correlated, and boxes
// aligned with the data's own axes are far tighter. Rotation keeps distances;
// the boxes (double, rotated frame) only prune, with a margin far above the
// rotation's rounding, so the search stays exact.
void KnnPredictor::build_tree() {
  const std::size_t C = C_;
  // PCA basis R [C, C] (columns = axes, largest variance first).
  std::vector<double> mean(C, 0.0);
  for (std::size_t i = 0; i < n_; ++i)
    for (std::size_t c = 0; c < C; ++c) mean[c] += X_[i * C + c];
  for (auto& m : mean) m /= double(n_);
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(Eigen::Index(C), Eigen::Index(C));
  {
    Eigen::VectorXd d(static_cast<Eigen::Index>(C));
    for (std::size_t i = 0; i < n_; ++i) {
      for (std::size_t c = 0; c < C; ++c) d[Eigen::Index(c)] = double(X_[i * C + c]) - mean[c];
      cov.selfadjointView<Eigen::Lower>().rankUpdate(d);
    }
    cov = cov.selfadjointView<Eigen::Lower>();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(cov);
  rot_.assign(C * C, 0.0);
  rot_mean_ = mean;
  for (std::size_t a = 0; a < C; ++a)      // axis a = eigenvector C-1-a (ascending order from Eigen)
    for (std::size_t c = 0; c < C; ++c) rot_[c * C + a] = eig.eigenvectors()(Eigen::Index(c), Eigen::Index(C - 1 - a));
  std::vector<double> Xr(n_ * C);
  double max_norm2 = 0.0;
  for (std::size_t i = 0; i < n_; ++i) {
    double nn = 0.0;
    for (std::size_t c = 0; c < C; ++c) {
      const double d = double(X_[i * C + c]) - mean[c];
      nn += d * d;
    }
    max_norm2 = std::max(max_norm2, nn);
    rotate(X_.data() + i * C, Xr.data() + i * C);
  }
  rot_slack_ = 1e-9 * (1.0 + max_norm2);

  perm_.resize(n_);
  for (std::size_t i = 0; i < n_; ++i) perm_[i] = int32_t(i);
  nodes_.clear();
  const std::size_t leaf = std::size_t(cfg_.leaf_size);
  struct Job {
    int32_t node, lo, hi;
  };
  std::vector<Job> stack;
  std::vector<double> lo(C), hi(C);
  nodes_.push_back(Node{0, int32_t(n_), -1, -1, -1, 0.0, 0, 0});
  stack.push_back({0, 0, int32_t(n_)});
  while (!stack.empty()) {
    const Job j = stack.back();
    stack.pop_back();
    if (std::size_t(j.hi - j.lo) <= leaf) continue;
    std::fill(lo.begin(), lo.end(), std::numeric_limits<double>::infinity());
    std::fill(hi.begin(), hi.end(), -std::numeric_limits<double>::infinity());
    for (int32_t r = j.lo; r < j.hi; ++r) {
      const double* x = Xr.data() + std::size_t(perm_[std::size_t(r)]) * C;
      for (std::size_t c = 0; c < C; ++c) {
        lo[c] = std::min(lo[c], x[c]);
        hi[c] = std::max(hi[c], x[c]);
      }
    }
    std::size_t dim = 0;
    double spread = -1.0;
    for (std::size_t c = 0; c < C; ++c)
      if (hi[c] - lo[c] > spread) spread = hi[c] - lo[c], dim = c;
    if (spread <= 0.0) continue;  // all rows equal: a leaf
    const int32_t mid = j.lo + (j.hi - j.lo) / 2;
    std::nth_element(perm_.begin() + j.lo, perm_.begin() + mid, perm_.begin() + j.hi, [&](int32_t a, int32_t b) {
      const double va = Xr[std::size_t(a) * C + dim], vb = Xr[std::size_t(b) * C + dim];
      return va < vb || (va == vb && a < b);
    });
    const int32_t left = int32_t(nodes_.size()), right = left + 1;
    nodes_[std::size_t(j.node)].left = left;
    nodes_[std::size_t(j.node)].right = right;
    nodes_[std::size_t(j.node)].dim = int32_t(dim);
    nodes_[std::size_t(j.node)].split = Xr[std::size_t(perm_[std::size_t(mid)]) * C + dim];
    nodes_.push_back(Node{j.lo, mid, -1, -1, -1, 0.0, 0, 0});
    nodes_.push_back(Node{mid, j.hi, -1, -1, -1, 0.0, 0, 0});
    stack.push_back({right, mid, j.hi});
    stack.push_back({left, j.lo, mid});
  }
  // Boxes in the rotated frame, children before parents (children have
  // larger indices); in double, then rounded outward to float.
  std::vector<double> boxes(nodes_.size() * 2 * C, 0.0);
  for (std::size_t ni = nodes_.size(); ni-- > 0;) {
    const Node& nd = nodes_[ni];
    double* blo = boxes.data() + ni * 2 * C;
    double* bhi = blo + C;
    if (nd.left < 0) {
      for (std::size_t c = 0; c < C; ++c) {
        blo[c] = std::numeric_limits<double>::infinity();
        bhi[c] = -std::numeric_limits<double>::infinity();
      }
      for (int32_t r = nd.lo; r < nd.hi; ++r) {
        const double* x = Xr.data() + std::size_t(perm_[std::size_t(r)]) * C;
        for (std::size_t c = 0; c < C; ++c) {
          blo[c] = std::min(blo[c], x[c]);
          bhi[c] = std::max(bhi[c], x[c]);
        }
      }
    } else {
      const double* a = boxes.data() + std::size_t(nd.left) * 2 * C;
      const double* b = boxes.data() + std::size_t(nd.right) * 2 * C;
      for (std::size_t c = 0; c < C; ++c) {
        blo[c] = std::min(a[c], b[c]);
        bhi[c] = std::max(a[C + c], b[C + c]);
      }
    }
  }
  P_ = (C + knn_kernel::kLanes - 1) / knn_kernel::kLanes * knn_kernel::kLanes;
  fbox_.assign(nodes_.size() * 2 * P_, 0.0f);
  for (std::size_t ni = 0; ni < nodes_.size(); ++ni)
    for (std::size_t c = 0; c < C; ++c) {
      const double lo_d = boxes[ni * 2 * C + c], hi_d = boxes[ni * 2 * C + C + c];
      float lo_f = float(lo_d), hi_f = float(hi_d);
      if (double(lo_f) > lo_d) lo_f = std::nextafter(lo_f, -std::numeric_limits<float>::infinity());
      if (double(hi_f) < hi_d) hi_f = std::nextafter(hi_f, std::numeric_limits<float>::infinity());
      fbox_[ni * 2 * P_ + c] = lo_f;
      fbox_[ni * 2 * P_ + P_ + c] = hi_f;
    }
  assign_leaf_blocks();
  build_leaf_codes(Xr);
}

// Quantises each leaf in its box: u = round((x - lo) / s), s = (hi - lo) / 255
// per channel, with the exact error |x - (lo + s u)| (double, rounded up)
// kept per reading so the bounds stay exact.
void KnnPredictor::build_leaf_codes(const std::vector<double>& Xr) {
  constexpr std::size_t L = knn_kernel::kLanes;
  const std::size_t C = C_;
  codes_.assign(nblocks_ * P_ * L, 0);
  cnu_.assign(nblocks_ * L, 1e30f);
  cerr_.assign(nblocks_ * L, 0.0f);
  lscale_.assign(nodes_.size() * P_, 0.0f);
  llonorm_.assign(nodes_.size(), 0.0f);
  for (std::size_t ni = 0; ni < nodes_.size(); ++ni) {
    const Node& nd = nodes_[ni];
    if (nd.left >= 0) continue;
    const float* lo = fbox_.data() + ni * 2 * P_;
    const float* hi = lo + P_;
    float* sc = lscale_.data() + ni * P_;
    double lon = 0.0;
    for (std::size_t c = 0; c < C; ++c) {
      sc[c] = (hi[c] - lo[c]) / 255.0f;
      lon += double(lo[c]) * double(lo[c]);
    }
    llonorm_[ni] = std::nextafter(float(std::sqrt(lon)), std::numeric_limits<float>::infinity());
    for (int32_t r = nd.lo; r < nd.hi; ++r) {
      const std::size_t pos = std::size_t(nd.blo) * L + std::size_t(r - nd.lo), b = pos / L, j = pos % L;
      const double* x = Xr.data() + std::size_t(perm_[std::size_t(r)]) * C;
      double nu = 0.0, err = 0.0;
      for (std::size_t c = 0; c < C; ++c) {
        const double s = double(sc[c]);
        const double u = s > 0.0 ? std::clamp(std::nearbyint((x[c] - double(lo[c])) / s), 0.0, 255.0) : 0.0;
        codes_[((b * (P_ / 4) + c / 4) * L + j) * 4 + c % 4] = uint8_t(u);
        nu += (s * u) * (s * u);
        const double d = x[c] - (double(lo[c]) + s * u);
        err += d * d;
      }
      cnu_[pos] = float(nu);
      cerr_[pos] = std::nextafter(float(std::sqrt(err) * (1.0 + 1e-9)), std::numeric_limits<float>::infinity());
    }
  }
}

void KnnPredictor::rotate(const float* x, double* out) const noexcept {
  const std::size_t C = C_;
  for (std::size_t a = 0; a < C; ++a) out[a] = 0.0;
  for (std::size_t c = 0; c < C; ++c) {
    const double d = double(x[c]) - rot_mean_[c];
    for (std::size_t a = 0; a < C; ++a) out[a] += d * rot_[c * C + a];
  }
}

float KnnPredictor::box_bound(int ni, const Scratch& s) const noexcept {
  // Squared distance from the query to the node's box in the PCA frame, a
  // float SIMD bound (infer/knn_kernel.hpp) scaled down for its own rounding
  // and less a margin far above the rotation's rounding: pruning stays exact.
  const float* lo = fbox_.data() + std::size_t(ni) * 2 * P_;
  return knn_kernel::box_gap2(lo, lo + P_, s.qrf.data(), P_, s.dq) * (1.0f - 0x1.0p-16f) - s.slack;
}

// Depth-first, the child on the query's side of the split first. A node's
// own box bound is computed only when the search reaches it; the far child
// waits on a stack under a cheaper bound (its parent's, or its distance to the
// split plane if larger) and is dropped unread if the k-th upper bound has
// fallen below that by the time it is popped. (Best-first over a heap visits
// within 5 % of the same leaves here but costs twice the time in heap
// operations and box bounds: bench/README.md.) The threshold is a float upper
// bound of the exact k-th squared distance.
void KnnPredictor::tree_search(Scratch& s) const noexcept {
  using Item = std::pair<float, int32_t>;
  Item* st = s.nodeq.data();
  std::size_t sn = 0;
  st[sn++] = Item{0.0f, 0};
  while (sn) {
    const Item it = st[--sn];
    if (it.first > s.thr[0]) continue;
    int32_t ni = it.second;
    float lb = it.first;
    for (;;) {
      lb = std::max(lb, box_bound(ni, s));
      if (lb > s.thr[0]) break;
      const Node& nd = nodes_[std::size_t(ni)];
      if (nd.left < 0) {
        scan_leaf(ni, s);
        break;
      }
      const double gap = s.qr[std::size_t(nd.dim)] - nd.split;
      const bool go_left = gap < 0.0;
      const float far_lb = std::max(lb, float(gap * gap * (1.0 - 1e-6)) - s.slack);
      if (far_lb <= s.thr[0]) st[sn++] = Item{far_lb, go_left ? nd.right : nd.left};
      ni = go_left ? nd.left : nd.right;
    }
  }
}

// One leaf's codes against the threshold. With v = q - lo (float, error at
// most dv) and D = |v - s u|^2 from the kernel (float, error at most
// gamma (|v|^2 + nu)), the reading's distance in the PCA frame lies within
// sqrt(D) -+ (dv + err), and the true squared distance within the rotation's
// slack of its square: lower and upper bounds as in the brute force.
void KnnPredictor::scan_leaf(int ni, Scratch& s) const noexcept {
  constexpr std::size_t L = knn_kernel::kLanes;
  const std::size_t k = std::size_t(cfg_.k);
  const Node& nd = nodes_[std::size_t(ni)];
  const float* lo = fbox_.data() + std::size_t(ni) * 2 * P_;
  const float* sc = lscale_.data() + std::size_t(ni) * P_;
  knn_kernel::LeafQuery& lq = s.lq;
  knn_kernel::leaf_query(s.qrf.data(), lo, sc, P_, lq);
  const float gam = gamma_;
  const float base_lo = lq.base * (1.0f - gam) - lq.err, base_hi = lq.base * (1.0f + gam) + lq.err;
  const float dv = 0x1.0p-22f * (s.qnorm + llonorm_[std::size_t(ni)]) + std::numeric_limits<float>::min();
  float* h = s.heap.data();
  int32_t* cand = s.cand.data();
  float* candl = s.candl.data();
  std::size_t hs = s.hs[0], nc = s.nc[0];
  float thr = s.thr[0];
  for (std::size_t b0 = std::size_t(nd.blo); b0 < std::size_t(nd.bhi); b0 += kChunkBlocks) {
    const std::size_t nb = std::min(kChunkBlocks, std::size_t(nd.bhi) - b0), first = b0 * L;
    knn_kernel::leaf_scan(codes_.data() + b0 * P_ * L, cnu_.data() + first, lq, P_, nb, s.acc.data());
    const float tde = std::sqrt((thr + s.slack) * (1.0f + 0x1.0p-20f)) * (1.0f + 0x1.0p-20f) + dv;
    const std::size_t nsel = knn_kernel::leaf_select(s.acc.data(), cnu_.data() + first, cerr_.data() + first,
                                                     nb * L, base_lo, gam, tde, s.sel.data());
    for (std::size_t t = 0; t < nsel; ++t) {
      const std::size_t j = s.sel[t];
      const int32_t id = slot_[first + j];
      if (id < 0) continue;
      const float acc = s.acc[j], nu = cnu_[first + j], e = cerr_[first + j] + dv;
      const float r = std::sqrt(std::max(base_lo + acc - gam * nu, 0.0f)) * (1.0f - 0x1.0p-22f) - e;
      const float lb = (r > 0.0f ? r * r * (1.0f - 0x1.0p-20f) : 0.0f) - s.slack;
      if (!(lb <= thr)) continue;
      cand[nc] = id;
      candl[nc] = lb;
      ++nc;
      const float q = std::sqrt(std::max(base_hi + acc + gam * nu, 0.0f)) * (1.0f + 0x1.0p-22f) + e;
      heap_offer(h, hs, k, q * q * (1.0f + 0x1.0p-20f) + s.slack, s.seed[0], thr);
    }
  }
  s.hs[0] = hs;
  s.nc[0] = nc;
  s.thr[0] = thr;
}

void KnnPredictor::search_tree(const float* z, Scratch& s) const noexcept {
  brute_begin(z, 0, s);
  for (std::size_t c = 0; c < C_; ++c) s.qd[c] = double(z[c]);
  rotate(z, s.qr.data());
  double nq = 0.0, qmax = 0.0;
  for (std::size_t c = 0; c < C_; ++c) {
    nq += s.qr[c] * s.qr[c];
    qmax = std::max(qmax, std::abs(s.qr[c]));
    s.qrf[c] = float(s.qr[c]);
  }
  s.qnorm = std::nextafter(float(std::sqrt(nq)), std::numeric_limits<float>::infinity());
  // |qrf - qr| <= 2^-24 |qr|; the slack is rounded up into float.
  s.dq = float(qmax * 0x1.0p-22) + std::numeric_limits<float>::denorm_min();
  s.slack = float((rot_slack_ + 1e-9 * nq) * 1.01) + std::numeric_limits<float>::denorm_min();
  tree_search(s);
  brute_finish(0, s);
}

void KnnPredictor::search(const float* z, Scratch& s) const noexcept {
  if (use_tree_) search_tree(z, s);
  else search_brute(z, s);
  weigh(s);
}

void KnnPredictor::weigh(Scratch& s) const noexcept {
  const std::size_t k = std::size_t(cfg_.k);
  for (std::size_t i = 0; i < k; ++i) {
    s.idx[i] = s.best[i].second;
    s.dist[i] = std::sqrt(s.best[i].first);
  }
  if (cfg_.weights == KnnWeights::Uniform) {
    for (std::size_t i = 0; i < k; ++i) s.w[i] = 1.0;
    return;
  }
  bool any_zero = false;
  for (std::size_t i = 0; i < k; ++i) any_zero |= s.dist[i] == 0.0;
  for (std::size_t i = 0; i < k; ++i)
    s.w[i] = any_zero ? (s.dist[i] == 0.0 ? 1.0 : 0.0) : 1.0 / s.dist[i];
}

// ---- votes -----------------------------------------------------------------
void KnnPredictor::vote_proba(const Scratch& s, float* proba) const noexcept {
  // scikit-learn's predict_proba: weights added in neighbour order, then
  // divided by their sum over classes.
  double* acc = const_cast<Scratch&>(s).vacc.data();
  for (std::size_t c = 0; c < K_; ++c) acc[c] = 0.0;
  for (std::size_t i = 0; i < std::size_t(cfg_.k); ++i) acc[std::size_t(y_[std::size_t(s.idx[i])])] += s.w[i];
  double norm = np_sum(acc, K_);
  if (norm == 0.0) norm = 1.0;
  for (std::size_t c = 0; c < K_; ++c) proba[c] = float(acc[c] / norm);
}

int KnnPredictor::vote_mode(const Scratch& s) const noexcept {
  // scikit-learn's weighted_mode (scipy's mode for uniform weights): classes
  // in ascending order, a class replaces the best only with a strictly larger
  // score, so ties go to the smallest class.
  const std::size_t k = std::size_t(cfg_.k);
  double* t = const_cast<Scratch&>(s).tmpl.data();
  int best = 0;
  double best_score = 0.0;
  for (std::size_t c = 0; c < K_; ++c) {
    bool present = false;
    for (std::size_t i = 0; i < k; ++i) {
      const bool mine = std::size_t(y_[std::size_t(s.idx[i])]) == c;
      present |= mine;
      t[i] = mine ? s.w[i] : 0.0;
    }
    if (!present) continue;
    const double score = np_sum(t, k);
    if (score > best_score) best_score = score, best = int(c);
  }
  return best;
}

bool KnnPredictor::finite(const float* z) const noexcept {
  for (std::size_t c = 0; c < C_; ++c)
    if (!std::isfinite(z[c])) return false;
  return true;
}

void KnnPredictor::kneighbors(const float* z, int32_t* idx, double* dist) const noexcept {
  if (!finite(z)) {
    std::fill_n(idx, cfg_.k, -1);
    std::fill_n(dist, cfg_.k, std::numeric_limits<double>::quiet_NaN());
    return;
  }
  search(z, *scratch_);
  std::copy_n(scratch_->idx.data(), cfg_.k, idx);
  std::copy_n(scratch_->dist.data(), cfg_.k, dist);
}

void KnnPredictor::predict_proba(const float* z, float* proba) const noexcept {
  if (!finite(z)) return (void)std::fill_n(proba, K_, std::numeric_limits<float>::quiet_NaN());
  search(z, *scratch_);
  vote_proba(*scratch_, proba);
}

int KnnPredictor::predict_with_proba(const float* z, float* proba) const noexcept {
  if (!finite(z)) {
    std::fill_n(proba, K_, std::numeric_limits<float>::quiet_NaN());
    return -1;
  }
  search(z, *scratch_);
  vote_proba(*scratch_, proba);
  return vote_mode(*scratch_);
}

int KnnPredictor::predict(const float* z) const noexcept {
  if (!finite(z)) return -1;
  search(z, *scratch_);
  return vote_mode(*scratch_);
}

// Batches: 8 queries per pass over the training readings (brute) or one
// reading at a time through the tree, rows split over threads_ threads, one
// Scratch each.
template <class Out>
void KnnPredictor::batch(const float* Z, std::size_t n, Out&& out) const {
  const std::size_t threads =
      std::min<std::size_t>(std::size_t(std::max(1, threads_)), std::max<std::size_t>(1, n / 64));
  auto run = [&](std::size_t lo, std::size_t hi) {
    // With a tree, each reading goes through it: 3.9 us a reading against
    // 9.5 us for 8 queries per brute-force pass at 18,838 training readings
    // (bench_knn BM_knn_batch).
    const bool brute8 = !use_tree_;
    auto s = make_scratch(brute8 ? 8 : 1);
    std::size_t i = lo;
    auto tile_finite = [&](std::size_t r) {
      for (std::size_t q = 0; q < 8; ++q)
        if (!finite(Z + (r + q) * C_)) return false;
      return true;
    };
    if (brute8)
      for (; i + 8 <= hi && tile_finite(i); i += 8) {
        search_brute8(Z + i * C_, *s);
        for (std::size_t q = 0; q < 8; ++q) {
          for (std::size_t c = 0; c < C_; ++c) s->qd[c] = double(Z[(i + q) * C_ + c]);
          brute_finish(q, *s);
          weigh(*s);
          out(i + q, s.get());
        }
      }
    for (; i < hi; ++i) {
      if (!finite(Z + i * C_)) {
        out(i, nullptr);
        continue;
      }
      search(Z + i * C_, *s);
      out(i, s.get());
    }
  };
  if (threads <= 1) return run(0, n);
  std::vector<std::thread> pool;
  for (std::size_t t = 0; t < threads; ++t) pool.emplace_back(run, t * n / threads, (t + 1) * n / threads);
  for (auto& th : pool) th.join();
}

void KnnPredictor::predict_proba_batch(const float* Z, std::size_t n, float* P) const {
  batch(Z, n, [&](std::size_t i, const Scratch* s) {
    if (s) vote_proba(*s, P + i * K_);
    else std::fill_n(P + i * K_, K_, std::numeric_limits<float>::quiet_NaN());
  });
}

void KnnPredictor::predict_batch(const float* Z, std::size_t n, int* out) const {
  batch(Z, n, [&](std::size_t i, const Scratch* s) { out[i] = s ? vote_mode(*s) : -1; });
}

// ---- file ------------------------------------------------------------------
void KnnPredictor::save(ModelFile& m) const {
  m.config["knn"] = {{"k", cfg_.k},
                     {"weights", knn_weights_name(cfg_.weights)},
                     {"algorithm", knn_algorithm_name(cfg_.algorithm)},
                     {"leaf_size", cfg_.leaf_size},
                     {"channels", C_},
                     {"classes", K_},
                     {"train_readings", n_}};
  m.put_f32("knn.train_readings", X_.data(), {int64_t(n_), int64_t(C_)});
  m.put_i32("knn.train_labels", y_.data(), {int64_t(n_)});
}

std::unique_ptr<KnnPredictor> KnnPredictor::load(const ModelFile& m) {
  const std::string where = m.path.empty() ? std::string("model") : m.path;
  if (m.kind != "knn") throw Error(where + ": a " + m.kind + " model, expected knn");
  const auto it = m.config.find("knn");
  if (it == m.config.end() || !it->is_object()) throw Error(where + ": knn model without its 'knn' config");
  const auto& j = *it;
  KnnConfig cfg;
  std::size_t n = 0, C = 0, K = 0;
  std::string weights, algorithm;
  try {
    if (!j.at("k").is_number_integer()) throw Error(where + ": knn config: k is " + j.at("k").dump() + ", expected a whole number");
    cfg.k = j.at("k").get<int>();
    weights = j.at("weights").get<std::string>();
    algorithm = j.value("algorithm", std::string("auto"));
    cfg.leaf_size = j.value("leaf_size", 256);
    n = j.at("train_readings").get<std::size_t>();
    C = j.at("channels").get<std::size_t>();
    K = j.at("classes").get<std::size_t>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": knn config: " + e.what());
  }
  if (weights == "distance") cfg.weights = KnnWeights::Distance;
  else if (weights == "uniform") cfg.weights = KnnWeights::Uniform;
  else throw Error(where + ": knn weights '" + weights + "', expected uniform or distance");
  if (algorithm == "brute") cfg.algorithm = KnnAlgorithm::Brute;
  else if (algorithm == "tree") cfg.algorithm = KnnAlgorithm::Tree;
  else if (algorithm == "auto") cfg.algorithm = KnnAlgorithm::Auto;
  else throw Error(where + ": knn algorithm '" + algorithm + "', expected auto, brute or tree");
  auto X = m.get_f32("knn.train_readings", {int64_t(n), int64_t(C)});
  auto y = m.get_i32("knn.train_labels", {int64_t(n)});
  try {
    return std::make_unique<KnnPredictor>(cfg, std::move(X), std::move(y), C, K);
  } catch (const Error& e) {
    throw Error(where + ": " + e.what());
  }
}

}  // namespace plies
