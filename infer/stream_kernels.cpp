#include "infer/stream_kernels.hpp"

#if defined(__GNUC__) && !defined(__clang__)
// GCC 12's AVX-512 intrinsics make "undefined" vectors as `__m512 __Y = __Y;`,
// which -Wmaybe-uninitialized then reports in every function using them.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif

#include <cmath>
#include <cstring>
#include <string>

#if defined(__AVX512F__)
#include <immintrin.h>
#define PLIES_AVX512 1
#else
#define PLIES_AVX512 0
#endif
#if PLIES_AVX512 && defined(__AVX512VNNI__) && defined(__AVX512BW__) && defined(__AVX512VL__)
#define PLIES_VNNI 1
#else
#define PLIES_VNNI 0
#endif

namespace plies::stream {

// Packed layout: rows in panels of kRows; inside a panel, for each chunk of
// kLanes columns, the kRows rows' chunks follow each other. One GEMV then
// reads the whole matrix as a single sequential stream.
//   offset(m, n) = ((m / kRows * (Np / kLanes) + n / kLanes) * kRows + m % kRows) * kLanes + n % kLanes
namespace {
constexpr std::size_t kRows = 8;

inline std::size_t offset(std::size_t m, std::size_t n, std::size_t Np) {
  return ((m / kRows * (Np / kLanes) + n / kLanes) * kRows + m % kRows) * kLanes + n % kLanes;
}

inline uint16_t to_bf16(float f) {  // round to nearest even (finite weights)
  uint32_t u;
  std::memcpy(&u, &f, 4);
  u += 0x7fffu + ((u >> 16) & 1u);
  return uint16_t(u >> 16);
}
inline float from_bf16(uint16_t h) {
  const uint32_t u = uint32_t(h) << 16;
  float f;
  std::memcpy(&f, &u, 4);
  return f;
}
}  // namespace

const char* precision_name(Precision p) {
  switch (p) {
    case Precision::F32: return "fp32";
    case Precision::BF16: return "bf16";
    case Precision::I8: return "int8";
  }
  return "?";
}

bool parse_precision(const char* s, Precision& out) {
  const std::string v = s ? s : "";
  if (v == "fp32") out = Precision::F32;
  else if (v == "bf16") out = Precision::BF16;
  else if (v == "int8") out = Precision::I8;
  else return false;
  return true;
}

bool have_avx512() { return PLIES_AVX512 != 0; }

PackedMatrix PackedMatrix::pack(const float* W, std::size_t M, std::size_t N, std::size_t ld, const float* b,
                                Precision p) {
  PackedMatrix A;
  A.M = M;
  A.N = N;
  A.Np = round_up(N, kLanes);
  A.precision = p;
  const std::size_t Mp = round_up(M, kRows), total = Mp * A.Np;
  A.bias = Aligned<float>(Mp);
  for (std::size_t m = 0; m < M; ++m) A.bias[m] = b ? b[m] : 0.0f;
  if (p == Precision::F32) {
    A.f32 = Aligned<float>(total);
    for (std::size_t m = 0; m < M; ++m)
      for (std::size_t n = 0; n < N; ++n) A.f32[offset(m, n, A.Np)] = W[m * ld + n];
  } else if (p == Precision::BF16) {
    A.bf16 = Aligned<uint16_t>(total);
    for (std::size_t m = 0; m < M; ++m)
      for (std::size_t n = 0; n < N; ++n) A.bf16[offset(m, n, A.Np)] = to_bf16(W[m * ld + n]);
  } else {
    A.i8 = Aligned<int8_t>(total);
    A.scale = Aligned<float>(Mp);
    for (std::size_t m = 0; m < M; ++m) {
      float amax = 0;
      for (std::size_t n = 0; n < N; ++n) amax = std::fmax(amax, std::fabs(W[m * ld + n]));
      const float s = amax > 0 ? amax / 127.0f : 1.0f;
      A.scale[m] = s;
      for (std::size_t n = 0; n < N; ++n)
        A.i8[offset(m, n, A.Np)] = int8_t(std::lrint(std::fmin(127.0f, std::fmax(-127.0f, W[m * ld + n] / s))));
    }
  }
  return A;
}

std::size_t PackedMatrix::weight_bytes() const {
  return f32.size() * 4 + bf16.size() * 2 + i8.size() + scale.size() * 4 + bias.size() * 4;
}

float PackedMatrix::at(std::size_t m, std::size_t n) const {
  const std::size_t o = offset(m, n, Np);
  switch (precision) {
    case Precision::F32: return f32[o];
    case Precision::BF16: return from_bf16(bf16[o]);
    case Precision::I8: return float(i8[o]) * scale[m];
  }
  return 0;
}

namespace {
// The inputs of an int8 gemv, quantised (W8A8): q[Np] (zero from N on),
// a scale per block of kQBlock columns, and per block the sum 128 * q over
// each of the four byte groups of a 16-column chunk (see gemv_i8_vnni).
struct QuantisedInput {
  alignas(kAlign) int8_t q[kMaxQuantised];
  float s[kMaxQuantised / kQBlock];
  alignas(16) int32_t off[kMaxQuantised / kQBlock * 4];
};

// Scalar and AVX-512 alike: inv = 127 / max|x| in float, q = nearbyint(x * inv)
// (round half to even, as the vector conversion does), s = max|x| / 127.
inline float block_max(const float* x, std::size_t n) {
  float a = 0;
  for (std::size_t i = 0; i < n; ++i) a = std::fmax(a, std::fabs(x[i]));
  return a;
}

void quantise_ref(const float* x, std::size_t N, std::size_t Np, QuantisedInput& Q) noexcept {
  for (std::size_t b0 = 0; b0 < Np; b0 += kQBlock) {
    const std::size_t b = b0 / kQBlock, end = b0 + kQBlock < Np ? b0 + kQBlock : Np;
    const float amax = b0 < N ? block_max(x + b0, (end < N ? end : N) - b0) : 0.0f;
    const float inv = amax > 0 ? 127.0f / amax : 0.0f;
    Q.s[b] = amax / 127.0f;
    for (int j = 0; j < 4; ++j) Q.off[b * 4 + j] = 0;
    for (std::size_t k = b0; k < end; ++k) {
      Q.q[k] = k < N ? int8_t(std::nearbyint(x[k] * inv)) : int8_t(0);
      Q.off[b * 4 + (k % kLanes) / 4] += 128 * Q.q[k];
    }
  }
}
}  // namespace

void gemv_ref(const PackedMatrix& A, const float* x, float* y) noexcept {
  if (quantises_inputs(A)) {
    QuantisedInput Q;
    quantise_ref(x, A.N, A.Np, Q);
    for (std::size_t m = 0; m < A.M; ++m) {
      double s = 0;
      for (std::size_t b0 = 0; b0 < A.Np; b0 += kQBlock) {
        int64_t acc = 0;
        for (std::size_t n = b0; n < b0 + kQBlock && n < A.N; ++n)
          acc += int64_t(A.i8[offset(m, n, A.Np)]) * Q.q[n];
        s += double(Q.s[b0 / kQBlock]) * double(acc);
      }
      y[m] = float(double(A.scale[m]) * s + double(A.bias[m]));
    }
    return;
  }
  for (std::size_t m = 0; m < A.M; ++m) {
    double s = A.bias[m];
    for (std::size_t n = 0; n < A.N; ++n) s += double(A.at(m, n)) * double(x[n]);
    y[m] = float(s);
  }
}

namespace {

#if PLIES_AVX512
inline __m512 load_w(const float* p) { return _mm512_load_ps(p); }
inline __m512 load_w(const uint16_t* p) {
  return _mm512_castsi512_ps(
      _mm512_slli_epi32(_mm512_cvtepu16_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(p))), 16));
}
inline __m512 load_w(const int8_t* p) {
  return _mm512_cvtepi32_ps(_mm512_cvtepi8_epi32(_mm_load_si128(reinterpret_cast<const __m128i*>(p))));
}

// One panel of kRows rows: 8 independent FMA chains over the sequential stream.
// Acc: y += the result instead of y = it.
template <bool Acc = false, bool Backward = false, class W>
void gemv_avx512(const W* w, std::size_t M, std::size_t Np, const float* scale, const float* bias, const float* x,
                 float* y) noexcept {
  const std::size_t chunks = Np / kLanes, panels = (M + kRows - 1) / kRows;
  for (std::size_t q = 0; q < panels; ++q) {
    const std::size_t m0 = (Backward ? panels - 1 - q : q) * kRows;
    const W* p = w + m0 * Np;
    __m512 a0 = _mm512_setzero_ps(), a1 = a0, a2 = a0, a3 = a0, a4 = a0, a5 = a0, a6 = a0, a7 = a0;
    for (std::size_t c = 0; c < chunks; ++c, p += kRows * kLanes) {
      const __m512 xv = _mm512_loadu_ps(x + c * kLanes);
      a0 = _mm512_fmadd_ps(load_w(p + 0 * kLanes), xv, a0);
      a1 = _mm512_fmadd_ps(load_w(p + 1 * kLanes), xv, a1);
      a2 = _mm512_fmadd_ps(load_w(p + 2 * kLanes), xv, a2);
      a3 = _mm512_fmadd_ps(load_w(p + 3 * kLanes), xv, a3);
      a4 = _mm512_fmadd_ps(load_w(p + 4 * kLanes), xv, a4);
      a5 = _mm512_fmadd_ps(load_w(p + 5 * kLanes), xv, a5);
      a6 = _mm512_fmadd_ps(load_w(p + 6 * kLanes), xv, a6);
      a7 = _mm512_fmadd_ps(load_w(p + 7 * kLanes), xv, a7);
    }
    float r[kRows] = {_mm512_reduce_add_ps(a0), _mm512_reduce_add_ps(a1), _mm512_reduce_add_ps(a2),
                      _mm512_reduce_add_ps(a3), _mm512_reduce_add_ps(a4), _mm512_reduce_add_ps(a5),
                      _mm512_reduce_add_ps(a6), _mm512_reduce_add_ps(a7)};
    const std::size_t rows = M - m0 < kRows ? M - m0 : kRows;
    for (std::size_t i = 0; i < rows; ++i)
      y[m0 + i] = (scale ? r[i] * scale[m0 + i] : r[i]) + bias[m0 + i] + (Acc ? y[m0 + i] : 0.0f);
  }
}

// Rows [m0, m0 + R * kLanes) of Y for NT inputs: R x NT accumulators of
// kLanes rows each (24 of the 32 registers at R = 2, NT = 12), one column's
// weight vectors loaded once and multiplied by each input's broadcast value.
template <std::size_t R, std::size_t NT>
void gemm_block_avx512(const float* a, std::size_t N, const float* bias, std::size_t rows, const float* X,
                       std::size_t ldx, float* Y, std::size_t ldy) noexcept {
  __m512 acc[R][NT];
#pragma GCC unroll 2
  for (std::size_t r = 0; r < R; ++r)
#pragma GCC unroll 12
    for (std::size_t j = 0; j < NT; ++j) acc[r][j] = _mm512_setzero_ps();
  const std::size_t panel = N * kLanes;  // floats between one row panel and the next
  for (std::size_t k = 0; k < N; ++k, a += kLanes) {
    __m512 wv[R];
#pragma GCC unroll 2
    for (std::size_t r = 0; r < R; ++r) wv[r] = _mm512_load_ps(a + r * panel);
#pragma GCC unroll 12
    for (std::size_t j = 0; j < NT; ++j) {
      const __m512 xv = _mm512_set1_ps(X[j * ldx + k]);
#pragma GCC unroll 2
      for (std::size_t r = 0; r < R; ++r) acc[r][j] = _mm512_fmadd_ps(wv[r], xv, acc[r][j]);
    }
  }
#pragma GCC unroll 2
  for (std::size_t r = 0; r < R; ++r) {
    const std::size_t left = rows - r * kLanes;  // > 0
    const __mmask16 mask = left >= kLanes ? __mmask16(0xffff) : __mmask16((1u << left) - 1u);
    const __m512 b = _mm512_maskz_loadu_ps(mask, bias + r * kLanes);
    for (std::size_t j = 0; j < NT; ++j)
      _mm512_mask_storeu_ps(Y + j * ldy + r * kLanes, mask, _mm512_add_ps(acc[r][j], b));
  }
}

template <std::size_t R, std::size_t NT = 12>
void gemm_rows_avx512(const float* a, std::size_t N, const float* bias, std::size_t rows, const float* X,
                      std::size_t ldx, std::size_t n, float* Y, std::size_t ldy) noexcept {
  std::size_t t = 0;
  for (; t + NT <= n; t += NT) gemm_block_avx512<R, NT>(a, N, bias, rows, X + t * ldx, ldx, Y + t * ldy, ldy);
  if constexpr (NT > 1) {
    if (t < n) gemm_rows_avx512<R, NT - 1>(a, N, bias, rows, X + t * ldx, ldx, n - t, Y + t * ldy, ldy);
  }
}
#endif

#if PLIES_VNNI
void quantise(const float* x, std::size_t N, std::size_t Np, QuantisedInput& Q) noexcept {
  const __m512i all128 = _mm512_set1_epi8(char(0x80));
  for (std::size_t b0 = 0; b0 < Np; b0 += kQBlock) {
    const std::size_t b = b0 / kQBlock, end = b0 + kQBlock < Np ? b0 + kQBlock : Np;
    __m512 v[kQBlock / kLanes];
    __m512 amax = _mm512_setzero_ps();
    std::size_t c = 0;
    for (std::size_t k = b0; k < end; k += kLanes, ++c) {
      const __mmask16 m = k + kLanes <= N ? __mmask16(0xffff) : k >= N ? __mmask16(0) : __mmask16((1u << (N - k)) - 1u);
      v[c] = _mm512_maskz_loadu_ps(m, x + k);
      amax = _mm512_max_ps(amax, _mm512_abs_ps(v[c]));
    }
    const float a = _mm512_reduce_max_ps(amax);
    const float inv = a > 0 ? 127.0f / a : 0.0f;
    Q.s[b] = a / 127.0f;
    const __m512 iv = _mm512_set1_ps(inv);
    __m512i off = _mm512_setzero_si512();
    for (std::size_t j = 0; j < c; ++j) {
      const __m128i q = _mm512_cvtsepi32_epi8(_mm512_cvtps_epi32(_mm512_mul_ps(v[j], iv)));
      _mm_store_si128(reinterpret_cast<__m128i*>(Q.q + b0 + j * kLanes), q);
      off = _mm512_dpbusd_epi32(off, all128, _mm512_broadcast_i32x4(q));
    }
    _mm_store_si128(reinterpret_cast<__m128i*>(Q.off + b * 4), _mm512_castsi512_si128(off));
  }
}

// A panel's 8 row sums from its two accumulators (rows 0-3 in f0's 128-bit
// lanes, rows 4-7 in f1's): sum each lane, then its element 0 side by side.
inline __m256 panel_row_sums(__m512 f0, __m512 f1) {
  const __m512i pick = _mm512_setr_epi32(0, 4, 8, 12, 16, 20, 24, 28, 0, 0, 0, 0, 0, 0, 0, 0);
  f0 = _mm512_add_ps(f0, _mm512_shuffle_ps(f0, f0, _MM_SHUFFLE(2, 3, 0, 1)));
  f1 = _mm512_add_ps(f1, _mm512_shuffle_ps(f1, f1, _MM_SHUFFLE(2, 3, 0, 1)));
  f0 = _mm512_add_ps(f0, _mm512_shuffle_ps(f0, f0, _MM_SHUFFLE(1, 0, 3, 2)));
  f1 = _mm512_add_ps(f1, _mm512_shuffle_ps(f1, f1, _MM_SHUFFLE(1, 0, 3, 2)));
  return _mm512_castps512_ps256(_mm512_permutex2var_ps(f0, pick, f1));
}

// Int8 weights times int8 inputs. In the packed layout a chunk of a panel
// is kRows rows x 16 columns, 16 bytes a row, so one 64-byte load holds 4
// rows; vpdpbusd multiplies it by the chunk's 16 inputs broadcast to each
// 128-bit lane: lane l sums row l / 4's products of columns 4 (l % 4) ..
// +3. vpdpbusd takes one operand unsigned: the weights, flipped to w + 128
// (one xor); the 128 * q this adds is the block's `off`, subtracted exactly
// in int32 before the block's scale. P panels at once, even and odd chunks
// in separate accumulators: 4 P chains of integer sums, each broadcast
// input used 2 P times.
template <std::size_t P, bool Acc>
inline void i8_panels_vnni(const PackedMatrix& A, const QuantisedInput& Q, std::size_t m0, float* y) noexcept {
  const std::size_t Np = A.Np, chunks = Np / kLanes, next = kRows * Np;  // bytes from one panel to the next
  const __m512i flip = _mm512_set1_epi8(char(0x80));
  const int8_t* base = A.i8.data() + m0 * Np;
  __m512 f[P][2];
  for (std::size_t i = 0; i < P; ++i) f[i][0] = f[i][1] = _mm512_setzero_ps();
  auto dp = [&](__m512i acc, const int8_t* p, __m512i x) {
    return _mm512_dpbusd_epi32(acc, _mm512_xor_si512(_mm512_load_si512(p), flip), x);
  };
  auto bcast = [&](std::size_t c) {
    return _mm512_broadcast_i32x4(_mm_load_si128(reinterpret_cast<const __m128i*>(Q.q + c * kLanes)));
  };
  for (std::size_t c0 = 0, b = 0; c0 < chunks; c0 += kQBlock / kLanes, ++b) {
    const std::size_t c1 = c0 + kQBlock / kLanes < chunks ? c0 + kQBlock / kLanes : chunks;
    __m512i e[P][2], o[P][2];
    for (std::size_t i = 0; i < P; ++i) e[i][0] = e[i][1] = o[i][0] = o[i][1] = _mm512_setzero_si512();
    std::size_t c = c0;
    for (; c + 1 < c1; c += 2) {
      const __m512i xe = bcast(c), xo = bcast(c + 1);
      for (std::size_t i = 0; i < P; ++i) {
        const int8_t* p = base + i * next + c * kRows * kLanes;
        e[i][0] = dp(e[i][0], p, xe);
        e[i][1] = dp(e[i][1], p + 64, xe);
        o[i][0] = dp(o[i][0], p + 128, xo);
        o[i][1] = dp(o[i][1], p + 192, xo);
      }
    }
    if (c < c1) {
      const __m512i xe = bcast(c);
      for (std::size_t i = 0; i < P; ++i) {
        const int8_t* p = base + i * next + c * kRows * kLanes;
        e[i][0] = dp(e[i][0], p, xe);
        e[i][1] = dp(e[i][1], p + 64, xe);
      }
    }
    const __m512i off = _mm512_broadcast_i32x4(_mm_load_si128(reinterpret_cast<const __m128i*>(Q.off + b * 4)));
    const __m512 sb = _mm512_set1_ps(Q.s[b]);
    for (std::size_t i = 0; i < P; ++i)
      for (std::size_t j = 0; j < 2; ++j)
        f[i][j] = _mm512_fmadd_ps(_mm512_cvtepi32_ps(_mm512_sub_epi32(_mm512_add_epi32(e[i][j], o[i][j]), off)), sb,
                                  f[i][j]);
  }
  for (std::size_t i = 0; i < P; ++i) {
    const __m256 r = panel_row_sums(f[i][0], f[i][1]);
    const std::size_t r0 = m0 + i * kRows, rows = A.M - r0 < kRows ? A.M - r0 : kRows;
    const __mmask8 mask = rows == kRows ? __mmask8(0xff) : __mmask8((1u << rows) - 1u);
    __m256 out = _mm256_fmadd_ps(r, _mm256_load_ps(A.scale.data() + r0), _mm256_load_ps(A.bias.data() + r0));
    if (Acc) out = _mm256_add_ps(out, _mm256_maskz_loadu_ps(mask, y + r0));
    _mm256_mask_storeu_ps(y + r0, mask, out);
  }
}

// gemv: one panel at a time, one sequential stream for the prefetcher (a
// matrix read once a push comes from L3 or memory; two streams cost the
// cnn-lstm push 9 %). gemv_acc, the recurrence over one matrix every step
// (from L2): two panels at a time for more chains (bilstm push 1.14x), an
// odd last one alone; Backward: pairs last to first.
template <bool Acc, bool Backward>
void gemv_i8_vnni(const PackedMatrix& A, const QuantisedInput& Q, float* y) noexcept {
  const std::size_t panels = (A.M + kRows - 1) / kRows;
  if (!Acc) {
    for (std::size_t q = 0; q < panels; ++q) i8_panels_vnni<1, false>(A, Q, q * kRows, y);
    return;
  }
  const std::size_t pairs = panels / 2;
  for (std::size_t k = 0; k < pairs; ++k) {
    const std::size_t q = Backward ? panels - 2 * (k + 1) : 2 * k;
    i8_panels_vnni<2, Acc>(A, Q, q * kRows, y);
  }
  if (panels % 2) i8_panels_vnni<1, Acc>(A, Q, Backward ? 0 : (panels - 1) * kRows, y);
}

// NT inputs at once (a window's projections): each pair of weight loads
// (8 rows x 16 columns) serves NT inputs from registers, so the matrix is
// read once per NT inputs and the integer products set the pace. Per
// input and block, the same offset and scale as gemv_i8_vnni, so each
// output equals gemv's up to the order of the float block sums.
template <std::size_t NT>
void gemm_i8_vnni(const PackedMatrix& A, const QuantisedInput* Q, float* Y, std::size_t ldy) noexcept {
  const std::size_t Np = A.Np, chunks = Np / kLanes, panels = (A.M + kRows - 1) / kRows;
  const __m512i flip = _mm512_set1_epi8(char(0x80));
  const int8_t* p = A.i8.data();
  for (std::size_t qp = 0; qp < panels; ++qp) {
    const std::size_t m0 = qp * kRows;
    __m512 f[NT][2];
#pragma GCC unroll 8
    for (std::size_t j = 0; j < NT; ++j) f[j][0] = f[j][1] = _mm512_setzero_ps();
    for (std::size_t c0 = 0, b = 0; c0 < chunks; c0 += kQBlock / kLanes, ++b) {
      const std::size_t c1 = c0 + kQBlock / kLanes < chunks ? c0 + kQBlock / kLanes : chunks;
      __m512i e[NT][2];
#pragma GCC unroll 8
      for (std::size_t j = 0; j < NT; ++j) e[j][0] = e[j][1] = _mm512_setzero_si512();
      for (std::size_t c = c0; c < c1; ++c, p += kRows * kLanes) {
        const __m512i w0 = _mm512_xor_si512(_mm512_load_si512(p), flip);
        const __m512i w1 = _mm512_xor_si512(_mm512_load_si512(p + 64), flip);
#pragma GCC unroll 8
        for (std::size_t j = 0; j < NT; ++j) {
          const __m512i x =
              _mm512_broadcast_i32x4(_mm_load_si128(reinterpret_cast<const __m128i*>(Q[j].q + c * kLanes)));
          e[j][0] = _mm512_dpbusd_epi32(e[j][0], w0, x);
          e[j][1] = _mm512_dpbusd_epi32(e[j][1], w1, x);
        }
      }
#pragma GCC unroll 8
      for (std::size_t j = 0; j < NT; ++j) {
        const __m512i off =
            _mm512_broadcast_i32x4(_mm_load_si128(reinterpret_cast<const __m128i*>(Q[j].off + b * 4)));
        const __m512 sb = _mm512_set1_ps(Q[j].s[b]);
        f[j][0] = _mm512_fmadd_ps(_mm512_cvtepi32_ps(_mm512_sub_epi32(e[j][0], off)), sb, f[j][0]);
        f[j][1] = _mm512_fmadd_ps(_mm512_cvtepi32_ps(_mm512_sub_epi32(e[j][1], off)), sb, f[j][1]);
      }
    }
    const std::size_t rows = A.M - m0 < kRows ? A.M - m0 : kRows;
    const __mmask8 mask = rows == kRows ? __mmask8(0xff) : __mmask8((1u << rows) - 1u);
    const __m256 sc = _mm256_load_ps(A.scale.data() + m0), bi = _mm256_load_ps(A.bias.data() + m0);
#pragma GCC unroll 8
    for (std::size_t j = 0; j < NT; ++j)
      _mm256_mask_storeu_ps(Y + j * ldy + m0, mask, _mm256_fmadd_ps(panel_row_sums(f[j][0], f[j][1]), sc, bi));
  }
}
#else
// The same integer sums without VNNI (exact: the results equal the VNNI
// kernel's up to the order of the float block sums).
template <bool Acc>
void gemv_i8_portable(const PackedMatrix& A, const QuantisedInput& Q, float* y) noexcept {
  const std::size_t Np = A.Np, chunks = Np / kLanes;
  for (std::size_t m0 = 0; m0 < A.M; m0 += kRows) {
    float sum[kRows] = {};
    const int8_t* p = A.i8.data() + m0 * Np;
    for (std::size_t c0 = 0, b = 0; c0 < chunks; c0 += kQBlock / kLanes, ++b) {
      int32_t acc[kRows] = {};
      const std::size_t c1 = c0 + kQBlock / kLanes < chunks ? c0 + kQBlock / kLanes : chunks;
      for (std::size_t c = c0; c < c1; ++c)
        for (std::size_t r = 0; r < kRows; ++r, p += kLanes)
          for (std::size_t l = 0; l < kLanes; ++l) acc[r] += int32_t(p[l]) * int32_t(Q.q[c * kLanes + l]);
      for (std::size_t r = 0; r < kRows; ++r) sum[r] += Q.s[b] * float(acc[r]);
    }
    const std::size_t rows = A.M - m0 < kRows ? A.M - m0 : kRows;
    for (std::size_t i = 0; i < rows; ++i)
      y[m0 + i] = sum[i] * A.scale[m0 + i] + A.bias[m0 + i] + (Acc ? y[m0 + i] : 0.0f);
  }
}
#endif

#if !PLIES_AVX512
inline float load_w1(const float* p) { return *p; }
inline float load_w1(const uint16_t* p) { return from_bf16(*p); }
inline float load_w1(const int8_t* p) { return float(*p); }

template <bool Acc = false, class W>
void gemv_portable(const W* w, std::size_t M, std::size_t Np, const float* scale, const float* bias, const float* x,
                   float* y) noexcept {
  const std::size_t chunks = Np / kLanes;
  for (std::size_t m0 = 0; m0 < M; m0 += kRows) {
    float acc[kRows][kLanes] = {};
    const W* p = w + m0 * Np;
    for (std::size_t c = 0; c < chunks; ++c)
      for (std::size_t r = 0; r < kRows; ++r, p += kLanes)
        for (std::size_t l = 0; l < kLanes; ++l) acc[r][l] += load_w1(p + l) * x[c * kLanes + l];
    const std::size_t rows = M - m0 < kRows ? M - m0 : kRows;
    for (std::size_t i = 0; i < rows; ++i) {
      float s = 0;
      for (std::size_t l = 0; l < kLanes; ++l) s += acc[i][l];
      y[m0 + i] = (scale ? s * scale[m0 + i] : s) + bias[m0 + i] + (Acc ? y[m0 + i] : 0.0f);
    }
  }
}

// Without AVX-512: the same sums, input by input (correct, not faster).
void gemm_portable(const PanelMatrix& A, const float* X, std::size_t ldx, std::size_t n, float* Y,
                   std::size_t ldy) noexcept {
  for (std::size_t t = 0; t < n; ++t)
    for (std::size_t m = 0; m < A.M; ++m) {
      const float* w = A.w.data() + (m / kLanes) * A.N * kLanes + m % kLanes;
      float acc = 0;
      for (std::size_t k = 0; k < A.N; ++k) acc += w[k * kLanes] * X[t * ldx + k];
      Y[t * ldy + m] = acc + A.bias[m];
    }
}
#endif

}  // namespace

namespace {
// The kernel for A's precision. Backward: the row panels last to first
// (only the AVX-512 kernel has the choice; the portable one's sums are the
// same in any order).
template <bool Acc, bool Backward>
void gemv_for(const PackedMatrix& A, const float* x, float* y) noexcept {
#if PLIES_AVX512
#define PLIES_GEMV gemv_avx512<Acc, Backward>
#else
#define PLIES_GEMV gemv_portable<Acc>
#endif
  switch (A.precision) {
    case Precision::F32: PLIES_GEMV(A.f32.data(), A.M, A.Np, nullptr, A.bias.data(), x, y); break;
    case Precision::BF16: PLIES_GEMV(A.bf16.data(), A.M, A.Np, nullptr, A.bias.data(), x, y); break;
    case Precision::I8:
      if (quantises_inputs(A)) {
        QuantisedInput Q;  // on the stack: no allocation, nothing shared between threads
#if PLIES_VNNI
        quantise(x, A.N, A.Np, Q);
        gemv_i8_vnni<Acc, Backward>(A, Q, y);
#else
        quantise_ref(x, A.N, A.Np, Q);
        gemv_i8_portable<Acc>(A, Q, y);
#endif
      } else {
        PLIES_GEMV(A.i8.data(), A.M, A.Np, A.scale.data(), A.bias.data(), x, y);
      }
      break;
  }
#undef PLIES_GEMV
}
}  // namespace

void gemv(const PackedMatrix& A, const float* x, float* y) noexcept { gemv_for<false, false>(A, x, y); }

void gemv_acc(const PackedMatrix& A, const float* x, float* y, bool backward) noexcept {
  if (backward) gemv_for<true, true>(A, x, y);
  else gemv_for<true, false>(A, x, y);
}

PanelMatrix PanelMatrix::from(const PackedMatrix& A) {
  PanelMatrix P;
  P.M = A.M;
  P.N = A.N;
  if (quantises_inputs(A)) {
    P.q = A;
    return P;
  }
  const std::size_t Mp = round_up(A.M, kLanes);
  P.w = Aligned<float>(Mp * A.N);
  P.bias = Aligned<float>(Mp);
  for (std::size_t m = 0; m < A.M; ++m) {
    P.bias[m] = A.bias[m];
    for (std::size_t k = 0; k < A.N; ++k) P.w[((m / kLanes) * A.N + k) * kLanes + m % kLanes] = A.at(m, k);
  }
  return P;
}

void gemm_cols(const PanelMatrix& A, const float* X, std::size_t ldx, std::size_t n, float* Y,
               std::size_t ldy) noexcept {
  if (A.q.M) {  // int8, W8A8
#if PLIES_VNNI
    constexpr std::size_t NT = 6;
    QuantisedInput Q[NT];  // ~32 KB of stack
    for (std::size_t t = 0; t < n; t += NT) {
      const std::size_t g = n - t < NT ? n - t : NT;
      for (std::size_t j = 0; j < g; ++j) quantise(X + (t + j) * ldx, A.q.N, A.q.Np, Q[j]);
      float* y = Y + t * ldy;
      switch (g) {
        case 6: gemm_i8_vnni<6>(A.q, Q, y, ldy); break;
        case 5: gemm_i8_vnni<5>(A.q, Q, y, ldy); break;
        case 4: gemm_i8_vnni<4>(A.q, Q, y, ldy); break;
        case 3: gemm_i8_vnni<3>(A.q, Q, y, ldy); break;
        case 2: gemm_i8_vnni<2>(A.q, Q, y, ldy); break;
        default: gemm_i8_vnni<1>(A.q, Q, y, ldy); break;
      }
    }
#else
    for (std::size_t t = 0; t < n; ++t) gemv(A.q, X + t * ldx, Y + t * ldy);
#endif
    return;
  }
#if PLIES_AVX512
  // Two row panels at a time (32 rows), the last one alone if it is odd.
  const std::size_t panels = (A.M + kLanes - 1) / kLanes;
  for (std::size_t q = 0; q < panels; q += 2) {
    const std::size_t m0 = q * kLanes, rows = A.M - m0;
    const float* a = A.w.data() + m0 * A.N;
    if (q + 1 < panels)
      gemm_rows_avx512<2>(a, A.N, A.bias.data() + m0, rows, X, ldx, n, Y + m0, ldy);
    else
      gemm_rows_avx512<1>(a, A.N, A.bias.data() + m0, rows, X, ldx, n, Y + m0, ldy);
  }
#else
  gemm_portable(A, X, ldx, n, Y, ldy);
#endif
}

// ---- activations -------------------------------------------------------------

void sigmoid_ref(float* v, std::size_t n) noexcept {
  for (std::size_t i = 0; i < n; ++i) v[i] = float(1.0 / (1.0 + std::exp(-double(v[i]))));
}
void tanh_ref(float* v, std::size_t n) noexcept {
  for (std::size_t i = 0; i < n; ++i) v[i] = float(std::tanh(double(v[i])));
}
void relu(float* v, std::size_t n) noexcept {
  for (std::size_t i = 0; i < n; ++i) v[i] = v[i] > 0.0f ? v[i] : 0.0f;
}

namespace {
#if PLIES_AVX512
// exp(x) for x in [-88, 88]: x = k ln2 + r, |r| <= ln2/2, Cephes' degree-6
// polynomial for exp(r), then scale by 2^k.
inline __m512 exp512(__m512 x) {
  x = _mm512_min_ps(_mm512_max_ps(x, _mm512_set1_ps(-88.0f)), _mm512_set1_ps(88.0f));
  const __m512 k = _mm512_roundscale_ps(_mm512_mul_ps(x, _mm512_set1_ps(1.44269504088896341f)),
                                        _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC);
  __m512 r = _mm512_fnmadd_ps(k, _mm512_set1_ps(0.693359375f), x);
  r = _mm512_fnmadd_ps(k, _mm512_set1_ps(-2.12194440e-4f), r);
  __m512 p = _mm512_set1_ps(1.9875691500e-4f);
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.3981999507e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(8.3334519073e-3f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(4.1665795894e-2f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(1.6666665459e-1f));
  p = _mm512_fmadd_ps(p, r, _mm512_set1_ps(5.0000001201e-1f));
  p = _mm512_fmadd_ps(_mm512_mul_ps(p, r), r, _mm512_add_ps(r, _mm512_set1_ps(1.0f)));
  return _mm512_scalef_ps(p, k);
}
inline __m512 sigmoid512(__m512 x) {
  const __m512 one = _mm512_set1_ps(1.0f);
  return _mm512_div_ps(one, _mm512_add_ps(one, exp512(_mm512_sub_ps(_mm512_setzero_ps(), x))));
}
inline __m512 tanh512(__m512 x) {  // 2 sigmoid(2x) - 1
  const __m512 two = _mm512_set1_ps(2.0f);
  return _mm512_fmsub_ps(two, sigmoid512(_mm512_mul_ps(two, x)), _mm512_set1_ps(1.0f));
}
template <class F>
inline void map512(float* v, std::size_t n, F f) noexcept {
  std::size_t i = 0;
  for (; i + kLanes <= n; i += kLanes) _mm512_storeu_ps(v + i, f(_mm512_loadu_ps(v + i)));
  if (i < n) {
    const __mmask16 m = __mmask16((1u << (n - i)) - 1u);
    _mm512_mask_storeu_ps(v + i, m, f(_mm512_maskz_loadu_ps(m, v + i)));
  }
}
#endif
}  // namespace

void sigmoid(float* v, std::size_t n) noexcept {
#if PLIES_AVX512
  map512(v, n, sigmoid512);
#else
  for (std::size_t i = 0; i < n; ++i) v[i] = 1.0f / (1.0f + std::exp(-v[i]));
#endif
}

void tanh(float* v, std::size_t n) noexcept {
#if PLIES_AVX512
  map512(v, n, tanh512);
#else
  for (std::size_t i = 0; i < n; ++i) v[i] = std::tanh(v[i]);
#endif
}

void lstm_cell(float* g, float* c, float* h, std::size_t H) noexcept {
  sigmoid(g, 2 * H);      // i, f
  tanh(g + 2 * H, H);     // g
  sigmoid(g + 3 * H, H);  // o
  const float *i = g, *f = g + H, *gg = g + 2 * H, *o = g + 3 * H;
  for (std::size_t j = 0; j < H; ++j) {
    c[j] = f[j] * c[j] + i[j] * gg[j];
    h[j] = c[j];
  }
  tanh(h, H);
  for (std::size_t j = 0; j < H; ++j) h[j] *= o[j];
}

void lstm_cell_ref(float* g, float* c, float* h, std::size_t H) noexcept {
  sigmoid_ref(g, 2 * H);
  tanh_ref(g + 2 * H, H);
  sigmoid_ref(g + 3 * H, H);
  for (std::size_t j = 0; j < H; ++j) {
    c[j] = g[H + j] * c[j] + g[j] * g[2 * H + j];
    h[j] = g[3 * H + j] * float(std::tanh(double(c[j])));
  }
}

void gru_cell(float* gi, float* gh, float* h, std::size_t H) noexcept {
  for (std::size_t j = 0; j < 2 * H; ++j) gi[j] += gh[j];
  sigmoid(gi, 2 * H);  // r, z
  float *r = gi, *z = gi + H, *n = gi + 2 * H;
  for (std::size_t j = 0; j < H; ++j) n[j] += r[j] * gh[2 * H + j];
  tanh(n, H);
  for (std::size_t j = 0; j < H; ++j) h[j] = (1.0f - z[j]) * n[j] + z[j] * h[j];
}

void gru_cell_ref(float* gi, float* gh, float* h, std::size_t H) noexcept {
  for (std::size_t j = 0; j < H; ++j) {
    const double r = 1.0 / (1.0 + std::exp(-(double(gi[j]) + gh[j])));
    const double z = 1.0 / (1.0 + std::exp(-(double(gi[H + j]) + gh[H + j])));
    const double n = std::tanh(double(gi[2 * H + j]) + r * gh[2 * H + j]);
    h[j] = float((1.0 - z) * n + z * h[j]);
  }
}

}  // namespace plies::stream
