// Counts global operator new calls (include in exactly one .cpp of a test
// binary): proves predict_proba makes no heap allocation.
#pragma once

// The replacements pair malloc with free; GCC cannot see that through the
// inlined operators and warns at every delete in the including file.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

#include <atomic>
#include <cstdlib>
#include <new>

namespace plies::test {
inline std::atomic<long> g_allocations{0};

// Heap allocations made by predict_proba and predict on each of the first
// n rows of x ([n, C]); the caller checks it is 0.
template <class Predictor>
long allocations_while_predicting(const Predictor& p, const float* x, std::size_t n, std::size_t C, std::size_t K) {
  float proba[64];
  if (K > 64) return -1;  // more classes than this check's buffer
  const long before = g_allocations.load();
  volatile int sink = 0;  // keeps the calls
  for (std::size_t i = 0; i < n; ++i) {
    p.predict_proba(x + i * C, proba);
    sink = sink + p.predict(x + i * C);
  }
  return g_allocations.load() - before;
}
}  // namespace plies::test

void* operator new(std::size_t n) {
  plies::test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) {
  plies::test::g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
