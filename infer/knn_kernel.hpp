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
