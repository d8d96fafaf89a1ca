#include "infer/knn_kernel.hpp"

#if defined(__AVX512F__)
#include <immintrin.h>
#endif

namespace plies::knn_kernel {

#if defined(__AVX512F__)

void scan1(const float* xb, const float* nx, const float* qm2, std::size_t C, std::size_t nblocks,
           float* acc) noexcept {
  const std::size_t stride = C * kLanes;
  std::size_t b = 0;
  // Four blocks at a time: four independent FMA chains hide the latency.
  for (; b + 4 <= nblocks; b += 4) {
    const float* x = xb + b * stride;
    __m512 a0 = _mm512_loadu_ps(nx + (b + 0) * kLanes), a1 = _mm512_loadu_ps(nx + (b + 1) * kLanes);
    __m512 a2 = _mm512_loadu_ps(nx + (b + 2) * kLanes), a3 = _mm512_loadu_ps(nx + (b + 3) * kLanes);
    for (std::size_t c = 0; c < C; ++c) {
      const __m512 m = _mm512_set1_ps(qm2[c]);
      a0 = _mm512_fmadd_ps(m, _mm512_loadu_ps(x + 0 * stride + c * kLanes), a0);
      a1 = _mm512_fmadd_ps(m, _mm512_loadu_ps(x + 1 * stride + c * kLanes), a1);
      a2 = _mm512_fmadd_ps(m, _mm512_loadu_ps(x + 2 * stride + c * kLanes), a2);
      a3 = _mm512_fmadd_ps(m, _mm512_loadu_ps(x + 3 * stride + c * kLanes), a3);
    }
    _mm512_storeu_ps(acc + (b + 0) * kLanes, a0);
    _mm512_storeu_ps(acc + (b + 1) * kLanes, a1);
    _mm512_storeu_ps(acc + (b + 2) * kLanes, a2);
    _mm512_storeu_ps(acc + (b + 3) * kLanes, a3);
  }
  for (; b < nblocks; ++b) {
    const float* x = xb + b * stride;
    __m512 a = _mm512_loadu_ps(nx + b * kLanes);
    for (std::size_t c = 0; c < C; ++c) a = _mm512_fmadd_ps(_mm512_set1_ps(qm2[c]), _mm512_loadu_ps(x + c * kLanes), a);
    _mm512_storeu_ps(acc + b * kLanes, a);
  }
}

void scan8(const float* xb, const float* nx, const float* qm2, std::size_t C, float* acc, std::size_t ld) noexcept {
  const __m512 n = _mm512_loadu_ps(nx);
  __m512 a0 = n, a1 = n, a2 = n, a3 = n, a4 = n, a5 = n, a6 = n, a7 = n;
  for (std::size_t c = 0; c < C; ++c) {
    const __m512 x = _mm512_loadu_ps(xb + c * kLanes);
    a0 = _mm512_fmadd_ps(_mm512_set1_ps(qm2[0 * C + c]), x, a0);
    a1 = _mm512_fmadd_ps(_mm512_set1_ps(qm2[1 * C + c]), x, a1);
    a2 = _mm512_fmadd_ps(_mm512_set1_ps(qm2[2 * C + c]), x, a2);
    a3 = _mm512_fmadd_ps(_mm512_set1_ps(qm2[3 * C + c]), x, a3);
    a4 = _mm512_fmadd_ps(_mm512_set1_ps(qm2[4 * C + c]), x, a4);
    a5 = _mm512_fmadd_ps(_mm512_set1_ps(qm2[5 * C + c]), x, a5);
    a6 = _mm512_fmadd_ps(_mm512_set1_ps(qm2[6 * C + c]), x, a6);
    a7 = _mm512_fmadd_ps(_mm512_set1_ps(qm2[7 * C + c]), x, a7);
  }
  _mm512_storeu_ps(acc + 0 * ld, a0);
  _mm512_storeu_ps(acc + 1 * ld, a1);
  _mm512_storeu_ps(acc + 2 * ld, a2);
  _mm512_storeu_ps(acc + 3 * ld, a3);
  _mm512_storeu_ps(acc + 4 * ld, a4);
  _mm512_storeu_ps(acc + 5 * ld, a5);
  _mm512_storeu_ps(acc + 6 * ld, a6);
  _mm512_storeu_ps(acc + 7 * ld, a7);
}

uint32_t scan8_mask(const float* xb, const float* nx, const float* g, const float* qm2, std::size_t C,
                    const float* base, const float* thr, float* acc, std::size_t ld, uint16_t* masks) noexcept {
  const __m512 n = _mm512_loadu_ps(nx);
  __m512 a[8] = {n, n, n, n, n, n, n, n};
  for (std::size_t c = 0; c < C; ++c) {
    const __m512 x = _mm512_loadu_ps(xb + c * kLanes);
#pragma GCC unroll 8
    for (int q = 0; q < 8; ++q) a[q] = _mm512_fmadd_ps(_mm512_set1_ps(qm2[std::size_t(q) * C + c]), x, a[q]);
  }
  const __m512 vg = _mm512_loadu_ps(g);
  uint32_t any = 0;
#pragma GCC unroll 8
  for (int q = 0; q < 8; ++q) {
    _mm512_storeu_ps(acc + std::size_t(q) * ld, a[q]);
    const __m512 l = _mm512_sub_ps(_mm512_add_ps(_mm512_set1_ps(base[q]), a[q]), vg);
    const __mmask16 k = _mm512_cmp_ps_mask(l, _mm512_set1_ps(thr[q]), _CMP_LE_OQ);
    masks[q] = uint16_t(k);
    any |= k;
  }
  return any;
}

std::size_t select_le(const float* acc, const float* g, std::size_t m, float base, float thr, uint32_t* out) noexcept {
  const __m512 vb = _mm512_set1_ps(base), vt = _mm512_set1_ps(thr);
  const __m512i step = _mm512_set1_epi32(16);
  __m512i idx = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  std::size_t n = 0;
  for (std::size_t j = 0; j < m; j += kLanes) {
    const __m512 l = _mm512_sub_ps(_mm512_add_ps(vb, _mm512_loadu_ps(acc + j)), _mm512_loadu_ps(g + j));
    const __mmask16 k = _mm512_cmp_ps_mask(l, vt, _CMP_LE_OQ);
    if (k) {
      _mm512_mask_compressstoreu_epi32(out + n, k, idx);
      n += std::size_t(__builtin_popcount(k));
    }
    idx = _mm512_add_epi32(idx, step);
  }
  return n;
}

#else

void scan1(const float* xb, const float* nx, const float* qm2, std::size_t C, std::size_t nblocks,
           float* acc) noexcept {
  for (std::size_t b = 0; b < nblocks; ++b)
    block_ref(xb + b * C * kLanes, nx + b * kLanes, qm2, 1, C, acc + b * kLanes);
}

void scan8(const float* xb, const float* nx, const float* qm2, std::size_t C, float* acc, std::size_t ld) noexcept {
  block_ref(xb, nx, qm2, 8, C, acc);
}

#endif

}  // namespace plies::knn_kernel
