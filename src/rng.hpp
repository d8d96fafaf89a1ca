// Deterministic randomness. Everything random in plies takes a seed; parallel
// work derives one independent stream per item (episode, fold, tree) from
// (seed, item index), so results do not depend on thread count or schedule.
#pragma once

#include <cstddef>
#include <cstdint>
#include <cmath>
#include <random>
#include <string>
#include <utility>

namespace plies {

// SplitMix64: a fast, well-mixed hash used to derive child seeds.
inline uint64_t splitmix64(uint64_t x) {
  x += 0x9E3779B97F4A7C15ull;
  x = (x ^ (x >> 30)) * 0xBF58476D1CE4E5B9ull;
  x = (x ^ (x >> 27)) * 0x94D049BB133111EBull;
  return x ^ (x >> 31);
}

// FNV-1a (64-bit) over n bytes, continuing from h: a stable hash for data
// fingerprints and for one stream per name (std::hash is not stable).
inline uint64_t fnv1a(const void* p, std::size_t n, uint64_t h = 0xcbf29ce484222325ull) {
  const auto* b = static_cast<const unsigned char*>(p);
  for (std::size_t i = 0; i < n; ++i) h = (h ^ b[i]) * 0x100000001b3ull;
  return h;
}
inline uint64_t fnv1a(const std::string& s) { return fnv1a(s.data(), s.size()); }

// The seed of stream `index` under `seed` (e.g. episode 17 of a simulation).
inline uint64_t derive_seed(uint64_t seed, uint64_t index) {
  return splitmix64(splitmix64(seed) ^ splitmix64(index + 0x632BE59BD9B4E019ull));
}

// The engine every plies component uses. std::mt19937_64's output sequence is
// fixed by the C++ standard, so a seed gives the same numbers on every
// platform. Distributions are not (libstdc++ vs libc++), hence the helpers
// below instead of std::normal_distribution.
class Rng {
 public:
  explicit Rng(uint64_t seed) : engine_(seed) {}
  uint64_t next() { return engine_(); }
  // Uniform in [0, 1).
  double uniform() { return double(engine_() >> 11) * 0x1.0p-53; }
  double uniform(double lo, double hi) { return lo + (hi - lo) * uniform(); }
  // Uniform integer in [0, n).
  uint64_t below(uint64_t n) { return n == 0 ? 0 : engine_() % n; }
  // Standard normal (Box-Muller, one value per call; the pair's twin is kept).
  double normal() {
    if (has_spare_) {
      has_spare_ = false;
      return spare_;
    }
    double u1;
    do u1 = uniform();
    while (u1 <= 0.0);
    const double u2 = uniform();
    const double r = std::sqrt(-2.0 * std::log(u1));
    spare_ = r * std::sin(6.283185307179586 * u2);
    has_spare_ = true;
    return r * std::cos(6.283185307179586 * u2);
  }
  double normal(double mean, double sd) { return mean + sd * normal(); }
  std::mt19937_64& engine() { return engine_; }

 private:
  std::mt19937_64 engine_;
  double spare_ = 0.0;
  bool has_spare_ = false;
};

// Fisher-Yates with Rng::below, identical across standard libraries.
template <class It>
void shuffle(It first, It last, Rng& rng) {
  const auto n = last - first;
  for (auto i = n - 1; i > 0; --i) std::swap(first[i], first[rng.below(uint64_t(i) + 1)]);
}

}  // namespace plies
