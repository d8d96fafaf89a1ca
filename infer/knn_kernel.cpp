#include "infer/knn_kernel.hpp"

#if defined(__GNUC__) && !defined(__clang__)
// GCC 12's AVX-512 intrinsics make "undefined" vectors as `__m512 __Y = __Y;`,
// which the uninitialised-use warnings then report in every function using them.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
#endif

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>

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

std::size_t leaf_select(const float* acc, const float* nu, const float* e, std::size_t m, float base_lo, float gam,
                        float tde, uint32_t* out) noexcept {
  const __m512 vb = _mm512_set1_ps(base_lo), vg = _mm512_set1_ps(-gam), vt = _mm512_set1_ps(tde);
  const __m512 loose = _mm512_set1_ps(1.0f + 0x1.0p-18f);
  const __m512i step = _mm512_set1_epi32(16);
  __m512i idx = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
  std::size_t n = 0;
  for (std::size_t j = 0; j < m; j += kLanes) {
    const __m512 d = _mm512_fmadd_ps(vg, _mm512_loadu_ps(nu + j), _mm512_add_ps(vb, _mm512_loadu_ps(acc + j)));
    const __m512 r = _mm512_add_ps(vt, _mm512_loadu_ps(e + j));
    const __mmask16 k = _mm512_cmp_ps_mask(d, _mm512_mul_ps(_mm512_mul_ps(r, r), loose), _CMP_LE_OQ);
    if (k) {
      _mm512_mask_compressstoreu_epi32(out + n, k, idx);
      n += std::size_t(__builtin_popcount(k));
    }
    idx = _mm512_add_epi32(idx, step);
  }
  return n;
}

#else

std::size_t leaf_select(const float* acc, const float* nu, const float* e, std::size_t m, float base_lo, float gam,
                        float tde, uint32_t* out) noexcept {
  std::size_t n = 0;
  for (std::size_t j = 0; j < m; ++j) {
    const float r = tde + e[j];
    if (base_lo + acc[j] - gam * nu[j] <= r * r * (1.0f + 0x1.0p-18f)) out[n++] = uint32_t(j);
  }
  return n;
}


std::size_t select_le(const float* acc, const float* g, std::size_t m, float base, float thr, uint32_t* out) noexcept {
  std::size_t n = 0;
  for (std::size_t j = 0; j < m; ++j)
    if (base + acc[j] - g[j] <= thr) out[n++] = uint32_t(j);
  return n;
}

uint32_t scan8_mask(const float* xb, const float* nx, const float* g, const float* qm2, std::size_t C,
                    const float* base, const float* thr, float* acc, std::size_t ld, uint16_t* masks) noexcept {
  float a[8 * kLanes];
  block_ref(xb, nx, qm2, 8, C, a);
  uint32_t any = 0;
  for (std::size_t q = 0; q < 8; ++q) {
    uint16_t mq = 0;
    for (std::size_t j = 0; j < kLanes; ++j) {
      acc[q * ld + j] = a[q * kLanes + j];
      if (base[q] + a[q * kLanes + j] - g[j] <= thr[q]) mq = uint16_t(mq | (1u << j));
    }
    masks[q] = mq;
    any |= mq;
  }
  return any;
}

void scan1(const float* xb, const float* nx, const float* qm2, std::size_t C, std::size_t nblocks,
           float* acc) noexcept {
  for (std::size_t b = 0; b < nblocks; ++b)
    block_ref(xb + b * C * kLanes, nx + b * kLanes, qm2, 1, C, acc + b * kLanes);
}

void scan8(const float* xb, const float* nx, const float* qm2, std::size_t C, float* acc, std::size_t ld) noexcept {
  block_ref(xb, nx, qm2, 8, C, acc);
}

#endif

// hi carries a / (128 sigma) in [-127, 127], lo the remainder in units of
// sigma (within [-64, 64] up to rounding), so each a_c is kept to about
// sigma / 2. The products need not be exact: err measures what was kept,
// plus a margin for its own float rounding.
#if defined(__AVX512F__)

void leaf_query(const float* q, const float* lo, const float* s, std::size_t P, LeafQuery& out) noexcept {
  __m512 a[kMaxP / kLanes];
  __m512 base = _mm512_setzero_ps(), amax = _mm512_setzero_ps();
  const std::size_t nc = P / kLanes;
  for (std::size_t i = 0; i < nc; ++i) {
    const __m512 v = _mm512_sub_ps(_mm512_loadu_ps(q + i * kLanes), _mm512_loadu_ps(lo + i * kLanes));
    a[i] = _mm512_mul_ps(_mm512_mul_ps(_mm512_set1_ps(-2.0f), _mm512_loadu_ps(s + i * kLanes)), v);
    base = _mm512_fmadd_ps(v, v, base);
    amax = _mm512_max_ps(amax, _mm512_abs_ps(a[i]));
  }
  out.base = _mm512_reduce_add_ps(base);
  const float am = _mm512_reduce_max_ps(amax);
  const float sigma = am / (127.0f * 128.0f);
  out.sigma = sigma;
  const __m512 vs = _mm512_set1_ps(sigma);
  const __m512 inv_h = _mm512_set1_ps(sigma > 0.0f ? 1.0f / (128.0f * sigma) : 0.0f);
  const __m512 inv_l = _mm512_set1_ps(sigma > 0.0f ? 1.0f / sigma : 0.0f);
  const __m512 lim = _mm512_set1_ps(127.0f), c128 = _mm512_set1_ps(128.0f);
  __m512 err = _mm512_setzero_ps(), mag = _mm512_setzero_ps();
  constexpr int kRound = _MM_FROUND_TO_NEAREST_INT | _MM_FROUND_NO_EXC;
  for (std::size_t i = 0; i < nc; ++i) {
    __m512 h = _mm512_roundscale_ps(_mm512_mul_ps(a[i], inv_h), kRound);
    h = _mm512_min_ps(_mm512_max_ps(h, _mm512_sub_ps(_mm512_setzero_ps(), lim)), lim);
    __m512 l = _mm512_roundscale_ps(_mm512_mul_ps(_mm512_sub_ps(a[i], _mm512_mul_ps(_mm512_mul_ps(c128, vs), h)), inv_l), kRound);
    l = _mm512_min_ps(_mm512_max_ps(l, _mm512_sub_ps(_mm512_setzero_ps(), lim)), lim);
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out.hi + i * kLanes), _mm512_cvtsepi32_epi8(_mm512_cvtps_epi32(h)));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out.lo + i * kLanes), _mm512_cvtsepi32_epi8(_mm512_cvtps_epi32(l)));
    const __m512 kept = _mm512_mul_ps(vs, _mm512_fmadd_ps(c128, h, l));  // 128 h + l is exact
    err = _mm512_add_ps(err, _mm512_abs_ps(_mm512_sub_ps(a[i], kept)));
    mag = _mm512_add_ps(mag, _mm512_abs_ps(a[i]));
  }
  const float e = _mm512_reduce_add_ps(err) + 0x1.0p-20f * _mm512_reduce_add_ps(mag);
  out.err = e * 255.0f * (1.0f + 0x1.0p-18f) + std::numeric_limits<float>::min();
}

#else

void leaf_query(const float* q, const float* lo, const float* s, std::size_t P, LeafQuery& out) noexcept {
  float a[kMaxP];
  float base = 0.0f, amax = 0.0f;
  for (std::size_t c = 0; c < P; ++c) {
    const float v = q[c] - lo[c];
    a[c] = -2.0f * s[c] * v;
    base += v * v;
    amax = std::max(amax, std::abs(a[c]));
  }
  out.base = base;
  const float sigma = amax / (127.0f * 128.0f);
  out.sigma = sigma;
  double err = 0.0;
  for (std::size_t c = 0; c < P; ++c) {
    if (sigma == 0.0f) {
      out.hi[c] = out.lo[c] = 0;
      err += std::abs(double(a[c]));
      continue;
    }
    const float h = std::clamp(std::nearbyint(a[c] / (128.0f * sigma)), -127.0f, 127.0f);
    const float l = std::clamp(std::nearbyint((a[c] - 128.0f * sigma * h) / sigma), -127.0f, 127.0f);
    out.hi[c] = int8_t(h);
    out.lo[c] = int8_t(l);
    err += std::abs(double(a[c]) - double(sigma) * (128.0 * double(h) + double(l)));
  }
  out.err = float(err * 255.0 * (1.0 + 1e-6)) + std::numeric_limits<float>::min();
}

#endif

#if defined(__AVX512VNNI__) && defined(__AVX512F__)

void leaf_scan(const uint8_t* u, const float* nu, const LeafQuery& lq, std::size_t P, std::size_t nblocks,
               float* acc) noexcept {
  const std::size_t G = P / 4;
  __m512i h[kMaxP / 4], l[kMaxP / 4];
  for (std::size_t g = 0; g < G; ++g) {
    int32_t hv, lv;
    std::memcpy(&hv, lq.hi + 4 * g, 4);
    std::memcpy(&lv, lq.lo + 4 * g, 4);
    h[g] = _mm512_set1_epi32(hv);
    l[g] = _mm512_set1_epi32(lv);
  }
  const __m512 sigma = _mm512_set1_ps(lq.sigma);
  for (std::size_t b = 0; b < nblocks; ++b) {
    const uint8_t* x = u + b * G * 64;
    __m512i ah = _mm512_setzero_si512(), al = _mm512_setzero_si512();
    for (std::size_t g = 0; g < G; ++g) {
      const __m512i v = _mm512_loadu_si512(x + g * 64);
      ah = _mm512_dpbusd_epi32(ah, v, h[g]);
      al = _mm512_dpbusd_epi32(al, v, l[g]);
    }
    const __m512 d = _mm512_cvtepi32_ps(_mm512_add_epi32(_mm512_slli_epi32(ah, 7), al));
    _mm512_storeu_ps(acc + b * kLanes, _mm512_fmadd_ps(sigma, d, _mm512_loadu_ps(nu + b * kLanes)));
  }
}

#elif defined(__AVX512F__)

// Without the 8-bit dot product: each 32-bit lane holds one row's 4 codes of a group.
void leaf_scan(const uint8_t* u, const float* nu, const LeafQuery& lq, std::size_t P, std::size_t nblocks,
               float* acc) noexcept {
  const std::size_t G = P / 4;
  float a[kMaxP];
  for (std::size_t c = 0; c < P; ++c) a[c] = lq.sigma * (128.0f * float(lq.hi[c]) + float(lq.lo[c]));
  const __m512i mask = _mm512_set1_epi32(0xff);
  for (std::size_t b = 0; b < nblocks; ++b) {
    const uint8_t* x = u + b * G * 64;
    __m512 r = _mm512_loadu_ps(nu + b * kLanes);
    for (std::size_t g = 0; g < G; ++g) {
      const __m512i v = _mm512_loadu_si512(x + g * 64);
      r = _mm512_fmadd_ps(_mm512_set1_ps(a[4 * g + 0]), _mm512_cvtepi32_ps(_mm512_and_si512(v, mask)), r);
      r = _mm512_fmadd_ps(_mm512_set1_ps(a[4 * g + 1]), _mm512_cvtepi32_ps(_mm512_and_si512(_mm512_srli_epi32(v, 8), mask)), r);
      r = _mm512_fmadd_ps(_mm512_set1_ps(a[4 * g + 2]), _mm512_cvtepi32_ps(_mm512_and_si512(_mm512_srli_epi32(v, 16), mask)), r);
      r = _mm512_fmadd_ps(_mm512_set1_ps(a[4 * g + 3]), _mm512_cvtepi32_ps(_mm512_srli_epi32(v, 24)), r);
    }
    _mm512_storeu_ps(acc + b * kLanes, r);
  }
}

#else

void leaf_scan(const uint8_t* u, const float* nu, const LeafQuery& lq, std::size_t P, std::size_t nblocks,
               float* acc) noexcept {
  const std::size_t G = P / 4;
  for (std::size_t b = 0; b < nblocks; ++b)
    for (std::size_t j = 0; j < kLanes; ++j) {
      int32_t d = 0;
      for (std::size_t c = 0; c < P; ++c)
        d += int32_t(u[((b * G + c / 4) * kLanes + j) * 4 + c % 4]) * (128 * int32_t(lq.hi[c]) + int32_t(lq.lo[c]));
      acc[b * kLanes + j] = nu[b * kLanes + j] + lq.sigma * float(d);
    }
}

#endif

}  // namespace plies::knn_kernel
