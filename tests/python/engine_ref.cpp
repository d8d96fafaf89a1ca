// The C++ side of tests/python/test_engine.py: streams one episode of a
// dataset through plies::Engine from reset() and writes what every push
// gave, so the Python module's outputs can be compared bit for bit.
//
//   plies_py_engine_ref MODEL DATA EPISODE OUT [PRECISION]
//
// OUT (little-endian): int32 n, int32 K, int32 labels[n], float32 proba[n, K]
// (label -1 and NaNs for a refused or invalid reading).
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <limits>
#include <string>
#include <vector>

#include "infer/engine.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"

int main(int argc, char** argv) {
  if (argc < 5 || argc > 6) {
    std::fprintf(stderr, "usage: %s MODEL DATA EPISODE OUT [PRECISION]\n", argv[0]);
    return 2;
  }
  try {
    plies::EngineOptions o;
    if (argc == 6 && !plies::stream::parse_precision(argv[5], o.precision)) throw plies::UsageError("bad precision");
    plies::Engine eng = plies::Engine::open(argv[1], o);
    const plies::Dataset ds = plies::read_dataset(argv[2]);
    const std::size_t e = std::strtoul(argv[3], nullptr, 10);
    if (e >= ds.num_episodes()) throw plies::Error("episode out of range");
    const std::size_t b = std::size_t(ds.episode_offsets[e]), n = ds.episode_length(e), C = ds.num_channels();
    const std::size_t K = eng.classes();
    std::vector<int32_t> labels(n);
    std::vector<float> proba(n * K);
    plies::Prediction p;
    eng.reset();
    for (std::size_t t = 0; t < n; ++t) {
      if (eng.push(ds.reading(b + t), C, p)) {
        labels[t] = p.label;
        for (std::size_t k = 0; k < K; ++k) proba[t * K + k] = p.proba[k];
      } else {
        labels[t] = -1;
        for (std::size_t k = 0; k < K; ++k) proba[t * K + k] = std::numeric_limits<float>::quiet_NaN();
      }
    }
    std::FILE* f = std::fopen(argv[4], "wb");
    if (!f) throw plies::Error(std::string(argv[4]) + ": cannot write");
    const int32_t head[2] = {int32_t(n), int32_t(K)};
    const bool ok = std::fwrite(head, sizeof head, 1, f) == 1 && std::fwrite(labels.data(), 4, n, f) == n &&
                    std::fwrite(proba.data(), 4, n * K, f) == n * K;
    if (std::fclose(f) != 0 || !ok) throw plies::Error(std::string(argv[4]) + ": write failed");
    return 0;
  } catch (const std::exception& ex) {
    std::fprintf(stderr, "plies_py_engine_ref: %s\n", ex.what());
    return 1;
  }
}
