// Batch-1 kernels of the streaming engine (infer/engine.hpp): a packed
// matrix-vector product in fp32, bf16 or int8 weights, and the vectorised
// activations of the recurrent cells. Each fast kernel has a plain reference
// beside it (`*_ref`) and tests/infer/test_engine.cpp (EngineKernels) holds
// them equal; gemm_cols and gemv_acc are held equal to gemv.
//
// Letters: M output rows, N inputs, Np = N rounded up to kLanes (the packed
// row stride; the padding columns hold zero weights).
//
// At batch 1 a recurrent step is a GEMV that streams every weight once: the
// floor is weight bytes / read bandwidth (DESIGN.md, "Performance model").
// The fast GEMV reads each packed row once with 512-bit FMAs, 4 rows at a
// time, so the weights stream contiguously from memory at full bandwidth.
#pragma once

#include <cstddef>
#include <cstdint>
#include <memory>
#include <new>

namespace plies::stream {

inline constexpr std::size_t kLanes = 16;  // floats per 512-bit vector
inline constexpr std::size_t kAlign = 64;  // bytes

inline std::size_t round_up(std::size_t n, std::size_t m) { return (n + m - 1) / m * m; }

// Weight storage of a packed matrix.
enum class Precision { F32, BF16, I8 };
const char* precision_name(Precision p);
// Parses "fp32", "bf16", "int8" (the names the docs and messages use); false otherwise.
bool parse_precision(const char* s, Precision& out);

// A 64-byte aligned, zero-initialised array sized once (at open).
template <class T>
class Aligned {
 public:
  Aligned() = default;
  explicit Aligned(std::size_t n) : n_(n) {
    if (n) {
      p_ = static_cast<T*>(::operator new(n * sizeof(T), std::align_val_t(kAlign)));
      for (std::size_t i = 0; i < n; ++i) p_[i] = T();
    }
  }
  Aligned(const Aligned& o) : Aligned(o.n_) {
    for (std::size_t i = 0; i < n_; ++i) p_[i] = o.p_[i];
  }
  Aligned(Aligned&& o) noexcept : p_(o.p_), n_(o.n_) { o.p_ = nullptr, o.n_ = 0; }
  Aligned& operator=(Aligned o) noexcept {
    std::swap(p_, o.p_);
    std::swap(n_, o.n_);
    return *this;
  }
  ~Aligned() {
    if (p_) ::operator delete(p_, std::align_val_t(kAlign));
  }
  T* data() noexcept { return p_; }
  const T* data() const noexcept { return p_; }
  std::size_t size() const noexcept { return n_; }
  T& operator[](std::size_t i) noexcept { return p_[i]; }
  const T& operator[](std::size_t i) const noexcept { return p_[i]; }
  void zero() noexcept {
    for (std::size_t i = 0; i < n_; ++i) p_[i] = T();
  }

 private:
  T* p_ = nullptr;
  std::size_t n_ = 0;
};

// y[M] = W[M, N] x + b, W packed row-major with stride Np. x must hold Np
// finite values (x[N..Np) are multiplied by zero weights).
struct PackedMatrix {
  std::size_t M = 0, N = 0, Np = 0;
  Precision precision = Precision::F32;
  Aligned<float> f32;     // [M, Np]            (F32)
  Aligned<uint16_t> bf16; // [M, Np]            (BF16: the upper 16 bits of the fp32, rounded to nearest even)
  Aligned<int8_t> i8;     // [M, Np]            (I8: round(w / scale[m]), symmetric)
  Aligned<float> scale;   // [M]                (I8: per-row scale = max|w| / 127)
  Aligned<float> bias;    // [M]

  // Packs W (M x N, row-major, any stride `ld` >= N) plus bias b (may be null).
  static PackedMatrix pack(const float* W, std::size_t M, std::size_t N, std::size_t ld, const float* b,
                           Precision p);
  std::size_t weight_bytes() const;
  // The weight of row m, column n as the kernel sees it (after rounding).
  float at(std::size_t m, std::size_t n) const;
};

// Int8 matrices multiply int8 inputs (W8A8): gemv quantises x in blocks of
// kQBlock columns, each with its own scale s = max|x| / 127 and
// q = round(x * 127 / max|x|), and sums the integer products of a block
// exactly (AVX-512 VNNI: 64 products per instruction, where widening each
// weight to fp32 took three instructions per 16). Per-block scales keep a
// packed [x | h] input's two ranges apart. Wider than kMaxQuantised inputs
// (no reference-size layer is) keep fp32 inputs.
inline constexpr std::size_t kQBlock = 64;
inline constexpr std::size_t kMaxQuantised = 4096;
inline bool quantises_inputs(const PackedMatrix& A) {
  return A.precision == Precision::I8 && A.Np <= kMaxQuantised;
}

// Fast kernel (AVX-512 when compiled for it, else the portable loop).
void gemv(const PackedMatrix& A, const float* x, float* y) noexcept;
// y[M] += A x + b: the same kernel, adding to what y holds. `backward`
// takes the row panels last to first (the same sums): a recurrence that
// alternates the order finds the end it read last still in cache when the
// matrix is about the cache's size.
void gemv_acc(const PackedMatrix& A, const float* x, float* y, bool backward = false) noexcept;

// A matrix for many inputs at once (a window's input projections). fp32
// and bf16: row panels of kLanes rows, inside a panel column by column, so
// that one vector holds kLanes rows' weights of one column and the product
// needs no horizontal sums (the GEMV layout needs one per row and input);
// a BF16 PackedMatrix gives its rounded weights, widened once, so the
// products equal the GEMV's up to summation order. Int8 with
// quantises_inputs: the PackedMatrix itself, and the products are the
// GEMV's W8A8 ones (the same quantised inputs, the same integer sums).
struct PanelMatrix {
  std::size_t M = 0, N = 0;
  Aligned<float> w;     // [Mp / kLanes, N, kLanes]   (fp32 / bf16 sources)
  Aligned<float> bias;  // [Mp]
  PackedMatrix q;       // int8 sources (quantises_inputs): as packed
  static PanelMatrix from(const PackedMatrix& A);
  std::size_t weight_bytes() const { return w.size() * 4 + bias.size() * 4 + q.weight_bytes(); }
};
// Y[t] = A X[t] + b for n inputs X[t] = X + t * ldx (N values each),
// Y[t] = Y + t * ldy (M values written, nothing beyond): n GEMVs in one pass
// over A, each weight vector used for up to 12 inputs (int8: 6) from a
// register.
void gemm_cols(const PanelMatrix& A, const float* X, std::size_t ldx, std::size_t n, float* Y,
               std::size_t ldy) noexcept;
// Plain reference: row by row, in double; for an int8 matrix with
// quantises_inputs(A), over the quantised inputs as gemv makes them.
void gemv_ref(const PackedMatrix& A, const float* x, float* y) noexcept;

// In place over n values. Fast: a vectorised exp with ~2 ulp error.
void sigmoid(float* v, std::size_t n) noexcept;
void tanh(float* v, std::size_t n) noexcept;
void relu(float* v, std::size_t n) noexcept;
void sigmoid_ref(float* v, std::size_t n) noexcept;
void tanh_ref(float* v, std::size_t n) noexcept;

// LSTM cell, PyTorch gate order (i, f, g, o): g [4H] pre-activations,
// c [H] carried, h [H] out:  c = sig(f) c + sig(i) tanh(g);  h = sig(o) tanh(c).
void lstm_cell(float* g, float* c, float* h, std::size_t H) noexcept;
void lstm_cell_ref(float* g, float* c, float* h, std::size_t H) noexcept;
// GRU cell, order (r, z, n): gi = W_ih x + b_ih [3H], gh = W_hh h + b_hh [3H]:
//   r = sig(gi_r + gh_r); z = sig(gi_z + gh_z); n = tanh(gi_n + r gh_n); h = (1 - z) n + z h.
void gru_cell(float* gi, float* gh, float* h, std::size_t H) noexcept;
void gru_cell_ref(float* gi, float* gh, float* h, std::size_t H) noexcept;

// True when the fast kernels use AVX-512 in this build.
bool have_avx512();

}  // namespace plies::stream
