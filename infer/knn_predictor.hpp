// k-nearest-neighbour predictor over standardised readings, exact and at
// parity with scikit-learn's KNeighborsClassifier (algorithm='auto'):
//   - distances are Euclidean, ranked in double exactly as scikit-learn's
//     KD-tree computes them (sum over channels of (a-b)^2, in channel order);
//     equal distances go to the lower training index;
//   - weights=distance gives 1/d; if any neighbour is at distance 0, those
//     neighbours share the vote and the others get none;
//   - predict() is weighted_mode: ties go to the smallest class index.
//
// Search, both exact, chosen by `algorithm` (auto = tree from kTreeMinRows
// readings when C <= 32, else brute):
//   brute  float SIMD distances over a channel-major copy of the training set,
//          a running k-th-distance threshold (inflated by the float error
//          bound), and a double re-rank of the few survivors;
//   tree   a KD-tree in the training set's principal axes with per-node
//          bounding boxes, searched depth-first; its leaves (leaf_size
//          readings) hold 8-bit codes in the leaf's box, scanned with an 8-bit
//          dot product and bounds that carry the quantisation error exactly,
//          then the same double re-rank of the survivors.
//
// Letters: n training readings, C channels, K classes, k neighbours.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "infer/classical.hpp"

namespace plies {

enum class KnnWeights { Uniform, Distance };
enum class KnnAlgorithm { Auto, Brute, Tree };

struct KnnConfig {
  int k = 5;  // scikit-learn's default n_neighbors
  KnnWeights weights = KnnWeights::Uniform;
  KnnAlgorithm algorithm = KnnAlgorithm::Auto;
  int leaf_size = 256;
};

const char* knn_weights_name(KnnWeights w);
const char* knn_algorithm_name(KnnAlgorithm a);

class KnnPredictor final : public ClassicalPredictor {
 public:
  // Rows from which `auto` picks the tree (measured: bench/bench_knn.cpp).
  static constexpr std::size_t kTreeMinRows = 4096;

  // X: [n, C] standardised training readings; y: [n] class ids in [0, K).
  // Throws Error on a bad shape, k < 1 or k > n, a label out of range.
  KnnPredictor(KnnConfig cfg, std::vector<float> X, std::vector<int32_t> y, std::size_t C, std::size_t K);
  ~KnnPredictor() override;

  std::string kind() const override { return "knn"; }
  std::size_t num_features() const override { return C_; }
  std::size_t num_classes() const override { return K_; }
  std::size_t num_train() const { return n_; }
  const KnnConfig& config() const { return cfg_; }
  bool uses_tree() const { return use_tree_; }

  // A reading with a NaN or infinite value is invalid: NaN probabilities,
  // predict() = -1, neighbours -1 / NaN; the predictor's state stays sound.
  void predict_proba(const float* z, float* proba) const noexcept override;
  void predict_proba_batch(const float* Z, std::size_t n, float* P) const override;
  int predict(const float* z) const noexcept override;
  // One search for both votes (predict_proba + predict would search twice).
  int predict_with_proba(const float* z, float* proba) const noexcept override;
  void predict_batch(const float* Z, std::size_t n, int* out) const override;
  void save(ModelFile& m) const override;
  static std::unique_ptr<KnnPredictor> load(const ModelFile& m);

  // The k nearest training readings of z, ascending by (distance, index):
  // idx [k] training indices, dist [k] Euclidean distances. No allocation.
  void kneighbors(const float* z, int32_t* idx, double* dist) const noexcept;

  struct Scratch;  // per-thread search buffers (sized at construction)

 private:
  void search(const float* z, Scratch& s) const noexcept;
  void search_brute(const float* z, Scratch& s) const noexcept;
  void search_brute8(const float* Z, Scratch& s) const noexcept;  // 8 queries, one pass over the data
  void brute_begin(const float* z, std::size_t lane, Scratch& s) const noexcept;
  void brute_consider(std::size_t lane, const float* acc, std::size_t first, std::size_t m, Scratch& s) const noexcept;
  void brute_consider_mask(std::size_t lane, const float* acc, std::size_t first, uint32_t mask,
                           Scratch& s) const noexcept;
  // The step both scans share: each index from `next` (a block offset, or
  // kScanDone) becomes a candidate if its lower bound passes the lane's
  // threshold, and its upper bound enters the lane's k-heap.
  template <class Next>
  void brute_scan(std::size_t lane, const float* acc, std::size_t first, Scratch& s, Next next) const noexcept;
  void brute_finish(std::size_t lane, Scratch& s) const noexcept;
  void weigh(Scratch& s) const noexcept;
  bool finite(const float* z) const noexcept;
  template <class Out>
  void batch(const float* Z, std::size_t n, Out&& out) const;
  void search_tree(const float* z, Scratch& s) const noexcept;
  float box_bound(int node, const Scratch& s) const noexcept;
  void tree_search(Scratch& s) const noexcept;
  void build_tree();
  void assign_leaf_blocks();
  void build_leaf_codes(const std::vector<double>& Xr);
  void scan_leaf(int node, Scratch& s) const noexcept;  // a leaf's codes against the threshold
  void build_blocks();
  void rotate(const float* x, double* out) const noexcept;  // (x - mean) R
  std::unique_ptr<Scratch> make_scratch(std::size_t lanes = 1) const;
  void vote_proba(const Scratch& s, float* proba) const noexcept;
  int vote_mode(const Scratch& s) const noexcept;

  KnnConfig cfg_;
  std::size_t n_, C_, K_;
  bool use_tree_ = false;
  std::vector<float> X_;   // [n, C] row-major, training order
  std::vector<int32_t> y_; // [n]
  // Readings minus their mean, in blocks of 16, channel-major inside a block
  // (infer/knn_kernel.hpp), leaf by leaf; squared norms nx and their error margins.
  std::size_t nblocks_ = 0;
  float gamma_ = 0.0f;          // relative error bound of the float distances
  std::vector<float> mu_;       // [C]
  std::vector<float> Xb_;       // [nblocks, C, 16] brute force only (a tree scans its codes)
  std::vector<float> nx_;       // [nblocks * 16], padding = 1e30
  std::vector<float> gnx_;      // [nblocks * 16] gamma * nx

  struct Node {
    int32_t lo, hi;          // rows lo..hi-1 of the permuted set
    int32_t left, right;     // children, -1 for a leaf
    int32_t dim;
    double split;            // in the PCA frame
    int32_t blo, bhi;        // leaf: its blocks (in codes_ for a tree, Xb_ for the brute force)
  };
  std::vector<Node> nodes_;
  // tree: [nodes, 2, P] min then max in the PCA frame, float rounded outward,
  // channels padded with zeros to P (a multiple of 16) for the SIMD bound.
  std::vector<float> fbox_;
  std::size_t P_ = 0;
  // tree: each leaf's readings as 8-bit codes u in the leaf's box (PCA frame),
  // x ~ lo + s * u, a quarter of the float blocks' bytes, scanned with 8-bit
  // dot products: codes_ [nblocks, P/4, 16, 4] (knn_kernel.hpp); per slot cnu_ = |s u|^2
  // and cerr_ >= |x - (lo + s u)| (padding: cnu_ 1e30); per leaf node
  // lscale_ [nodes, P] = s and llonorm_ [nodes] = |lo|.
  std::vector<uint8_t> codes_;
  std::vector<float> cnu_, cerr_, lscale_, llonorm_;
  std::vector<double> rot_;     // tree: [C, C] PCA axes (columns)
  std::vector<double> rot_mean_;  // tree: [C]
  double rot_slack_ = 0.0;
  std::vector<int32_t> slot_;   // [nblocks * 16] training index of each block slot, -1 = padding
  std::vector<int32_t> perm_;   // tree: permuted row -> training index

  std::unique_ptr<Scratch> scratch_;  // serves predict_proba / predict / kneighbors
};

}  // namespace plies
