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
}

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
