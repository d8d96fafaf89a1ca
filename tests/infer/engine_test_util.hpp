// Fixtures shared by the engine tests: a synthetic dataset and deep models
// with random weights (no LibTorch needed to build them).
#pragma once

#include <cmath>
#include <string>
#include <vector>

#include "infer/deep_model.hpp"
#include "src/dataset.hpp"
#include "src/rng.hpp"

namespace plies::test {

// 3 classes, 6 channels, readings around 1000 with class-dependent oscillation
// (the same shape as tests/train/test_deep.cpp's fixture).
inline Dataset engine_synthetic(int episodes_per_class, int length, uint64_t seed, int C = 6) {
  Dataset ds;
  ds.classes = {"a", "b", "c"};
  for (int c = 0; c < C; ++c) ds.channels.push_back("ch" + std::to_string(c));
  ds.rate_hz = 100;
  ds.source = "test synthetic";
  std::vector<float> rows(std::size_t(length) * std::size_t(C));
  std::vector<int32_t> rl(static_cast<std::size_t>(length));
  for (int e = 0; e < 3 * episodes_per_class; ++e) {
    const int k = e % 3;
    Rng rng(derive_seed(seed, uint64_t(e)));
    const double phase = rng.uniform(0, 6.28), level = rng.normal(0, 1.0);
    for (int t = 0; t < length; ++t) {
      for (int c = 0; c < C; ++c)
        rows[std::size_t(t * C + c)] = float(1000 + 50 * c + level + std::sin(phase + t * 0.35 * (k + 1) + c) +
                                            0.01 * k * t + rng.normal(0, 0.3));
      rl[std::size_t(t)] = t < 5 ? kUnlabelled : k;
    }
    ds.add_episode(rows.data(), std::size_t(length), k, nullptr, rl.data());
  }
  return ds;
}

// A deep model of `arch` with weights ~ U(-a, a), a = 1/sqrt(fan-in) (PyTorch's
// default range), and a scaler fitted to the synthetic data's level.
inline DeepModel random_deep_model(const DeepArch& arch, uint64_t seed) {
  DeepModel m;
  m.arch = arch;
  m.spec = arch.name();
  for (int k = 0; k < arch.classes; ++k) m.classes.push_back("class" + std::to_string(k));
  for (int c = 0; c < arch.channels; ++c) {
    m.channels.push_back("ch" + std::to_string(c));
    m.scaler.mean.push_back(float(1000 + 50 * c));
    m.scaler.scale.push_back(1.5f);
  }
  Rng rng(seed);
  for (const auto& [name, shape] : arch.weight_shapes()) {
    std::size_t n = 1;
    for (auto s : shape) n *= std::size_t(s);
    const double fan_in = shape.size() >= 2 ? double(n / std::size_t(shape[0])) : double(arch.hidden);
    const double a = 1.0 / std::sqrt(fan_in);
    auto& w = m.weights[name];
    w.resize(n);
    for (auto& v : w) v = float(rng.uniform(-a, a));
  }
  return m;
}

inline DeepArch make_arch(DeepKind kind, int C, int K, int hidden, int layers, int conv = 2, int kernel = 3,
                          int window = 16) {
  DeepArch a;
  a.kind = kind;
  a.channels = C;
  a.classes = K;
  a.hidden = hidden;
  a.layers = layers;
  a.conv = conv;
  a.kernel = kernel;
  a.window = window;
  a.dropout = 0;
  return a;
}

inline const std::vector<DeepKind>& all_deep_kinds() {
  static const std::vector<DeepKind> k = {DeepKind::Mlp,    DeepKind::Cnn, DeepKind::Lstm,   DeepKind::BiLstm,
                                          DeepKind::Gru,    DeepKind::CnnLstm, DeepKind::CnnGru};
  return k;
}

}  // namespace plies::test
