// The kNN's float prefilter kernel. Training readings are stored in blocks of
// 16, channel-major inside a block (block b: xb + b * C * 16, [C][16]), with
// their squared norms (nx + b * 16, [16]). A query is given as -2 * query
// (qm2 [Q][C]). The kernels compute, for every reading j of the blocks,
//   acc[j] = nx[j] - 2 <q, x_j>        (so |q - x_j|^2 = |q|^2 + acc[j])
// AVX-512 when the compiler targets it, else the plain reference loop below.
// Its own file so multiply-adds may fuse here (the exact double re-rank in
// knn_predictor.cpp must not).
#pragma once

#include <cstddef>
#include <cstdint>

#if defined(__AVX512F__)
#include <immintrin.h>
#else
#include <algorithm>
#endif

namespace plies::knn_kernel {

inline constexpr std::size_t kLanes = 16;  // training readings per block

// One query over `nblocks` consecutive blocks: acc [nblocks * 16].
void scan1(const float* xb, const float* nx, const float* qm2, std::size_t C, std::size_t nblocks,
           float* acc) noexcept;
// Eight queries over one block: acc + q * ld holds query q's 16 values.
void scan8(const float* xb, const float* nx, const float* qm2, std::size_t C, float* acc, std::size_t ld) noexcept;

// scan8 fused with the threshold test: also sets masks[q] bit j when
// base[q] + acc[q][j] - g[j] <= thr[q]; returns the OR of the masks.
uint32_t scan8_mask(const float* xb, const float* nx, const float* g, const float* qm2, std::size_t C,
                    const float* base, const float* thr, float* acc, std::size_t ld, uint16_t* masks) noexcept;

// Indices j < m (m a multiple of 16) with base + acc[j] - g[j] <= thr, written
// to out; returns how many.
std::size_t select_le(const float* acc, const float* g, std::size_t m, float base, float thr, uint32_t* out) noexcept;

// KD-tree box bound, a float lower bound of the squared distance from the
// query q to the box [lo, hi] (P values each, P a multiple of 16, padding 0):
// sum over channels of max(lo - q, q - hi, 0)^2, each gap first shrunk to
// max(gap (1 - 2^-20) - dq, 0). dq >= |q - q_exact| covers the query's
// rounding to float; lo and hi are rounded outward by the caller. The sum's
// own rounding is the caller's (scale by 1 - 2^-16).
// Inline: the tree calls it once per node it reaches. Each body sits in its
// own inline namespace, so a file built for another CPU that includes this
// header names another function (no second definition of one inline name).
#if defined(__AVX512F__)
inline namespace avx512 {
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic push  // GCC 12's intrinsics: see knn_kernel.cpp
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif
inline float box_gap2(const float* lo, const float* hi, const float* q, std::size_t P, float dq) noexcept {
  const __m512 shrink = _mm512_set1_ps(1.0f - 0x1.0p-20f), vdq = _mm512_set1_ps(dq), zero = _mm512_setzero_ps();
  __m512 acc = zero;
  for (std::size_t c = 0; c < P; c += kLanes) {
    const __m512 vq = _mm512_loadu_ps(q + c);
    const __m512 g = _mm512_max_ps(_mm512_max_ps(_mm512_sub_ps(_mm512_loadu_ps(lo + c), vq),
                                                 _mm512_sub_ps(vq, _mm512_loadu_ps(hi + c))),
                                   zero);
    const __m512 gs = _mm512_max_ps(_mm512_fmsub_ps(g, shrink, vdq), zero);
    acc = _mm512_fmadd_ps(gs, gs, acc);
  }
  return _mm512_reduce_add_ps(acc);
}
#if defined(__GNUC__) && !defined(__clang__)
#pragma GCC diagnostic pop
#endif
}  // namespace avx512
#else
inline namespace portable {
inline float box_gap2(const float* lo, const float* hi, const float* q, std::size_t P, float dq) noexcept {
  float acc = 0.0f;
  for (std::size_t c = 0; c < P; ++c) {
    const float g = std::max(std::max(lo[c] - q[c], q[c] - hi[c]), 0.0f);
    const float gs = std::max(g * (1.0f - 0x1.0p-20f) - dq, 0.0f);
    acc += gs * gs;
  }
  return acc;
}
}  // namespace portable
#endif

// KD-tree leaves are stored as 8-bit codes u in [0, 255] per channel in the
// leaf's own box (PCA frame): x ~ lo + s * u, with nu = |s * u|^2 per row.
// Codes of a block of 16 rows: P / 4 groups of [16 rows][4 channels] bytes
// (one 64-byte line per group, the layout of the 8-bit dot-product
// instruction; channels past C are 0). P is a multiple of 16, at most kMaxP.
inline constexpr std::size_t kMaxP = 32;

// A query against one leaf: v = q - lo, the coefficients a_c = -2 s_c v_c
// quantised as a_c ~ sigma (128 hi_c + lo_c) with signed 8-bit hi, lo, and
//   err >= sum_c 255 |a_c - sigma (128 hi_c + lo_c)|,
// the most the quantisation can move any row's sum_c a_c u_c.
struct LeafQuery {
  alignas(64) int8_t hi[kMaxP];
  alignas(64) int8_t lo[kMaxP];
  float sigma = 0.0f;
  float err = 0.0f;
  float base = 0.0f;  // |v|^2 in float
};
void leaf_query(const float* q, const float* lo, const float* s, std::size_t P, LeafQuery& out) noexcept;

// acc[j] = nu[j] + sigma * sum_c (128 hi_c + lo_c) u_cj over the rows of
// `nblocks` blocks, so |v - s u_j|^2 = base + acc[j] within err and the float
// error of the sum.
void leaf_scan(const uint8_t* u, const float* nu, const LeafQuery& lq, std::size_t P, std::size_t nblocks,
               float* acc) noexcept;

// The leaf rows that may lie within the threshold: indices j < m (m a
// multiple of 16) with base_lo + acc[j] - gam * nu[j] <= (tde + e[j])^2 (1 + 2^-18),
// a superset of the rows whose exact lower bound passes (knn_predictor.cpp).
std::size_t leaf_select(const float* acc, const float* nu, const float* e, std::size_t m, float base_lo, float gam,
                        float tde, uint32_t* out) noexcept;

// Plain loop: Q queries over one block, acc [Q][16].
inline void block_ref(const float* xb, const float* nx, const float* qm2, std::size_t Q, std::size_t C,
                      float* acc) noexcept {
  for (std::size_t q = 0; q < Q; ++q)
    for (std::size_t j = 0; j < kLanes; ++j) {
      float a = nx[j];
      for (std::size_t c = 0; c < C; ++c) a += qm2[q * C + c] * xb[c * kLanes + j];
      acc[q * kLanes + j] = a;
    }
}

}  // namespace plies::knn_kernel
