// Writes the seed corpus of fuzz_model_file: one small model of each kind,
// saved by plies' own writers, without its last 8 bytes (the seal), since
// the target seals each input itself to get past the checksum.
//   build-fuzz/fuzz/make_model_seeds fuzz/corpus/model_file
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "infer/classical.hpp"
#include "infer/deep_model.hpp"
#include "models/classical.hpp"
#include "models/spec.hpp"
#include "src/rng.hpp"

using namespace plies;
namespace fs = std::filesystem;

namespace {

void unseal(const fs::path& from, const fs::path& to) {
  std::ifstream in(from, std::ios::binary);
  std::string b((std::istreambuf_iterator<char>(in)), {});
  std::ofstream(to, std::ios::binary | std::ios::trunc) << b.substr(0, b.size() - 8);
  std::printf("%s: %zu bytes\n", to.c_str(), b.size() - 8);
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  const fs::path out = argv[1], tmp = fs::temp_directory_path() / "plies_seed.plies";
  fs::create_directories(out);
  constexpr std::size_t n = 24, C = 3, K = 2;
  Rng rng(3);
  std::vector<float> Z(n * C);
  std::vector<int32_t> y(n);
  for (std::size_t i = 0; i < n; ++i) {
    y[i] = int32_t(i % K);
    for (std::size_t c = 0; c < C; ++c) Z[i * C + c] = float(rng.uniform(-1, 1) + y[i]);
  }
  for (const char* spec : {"knn:k=3", "logreg", "svm", "forest:trees=2,max_depth=2"}) {
    ClassicalModel m;
    m.spec = spec;
    m.classes = {"a", "b"};
    m.channels = {"x", "y", "z"};
    m.scaler.mean = {0, 0, 0};
    m.scaler.scale = {1, 1, 1};
    m.predictor = fit_classical(ModelSpec::parse(spec), Z.data(), y.data(), n, C, K, 1, 1);
    save_classical_model(m, tmp.string());
    unseal(tmp, out / (std::string(spec).substr(0, 3) + ".plies"));
  }
  for (const auto kind : {DeepKind::Mlp, DeepKind::Cnn, DeepKind::Lstm, DeepKind::BiLstm, DeepKind::Gru,
                          DeepKind::CnnLstm}) {
    DeepModel m;
    m.arch.kind = kind;
    m.arch.channels = int(C);
    m.arch.classes = int(K);
    m.arch.hidden = 3;
    m.arch.layers = 1;
    m.arch.conv = 1;
    m.arch.kernel = 2;
    m.arch.window = 4;
    m.spec = m.arch.name();
    m.classes = {"a", "b"};
    m.channels = {"x", "y", "z"};
    m.scaler.mean = {0, 0, 0};
    m.scaler.scale = {1, 1, 1};
    for (const auto& [name, shape] : m.arch.weight_shapes()) {
      std::size_t k = 1;
      for (auto s : shape) k *= std::size_t(s);
      auto& w = m.weights[name];
      for (std::size_t i = 0; i < k; ++i) w.push_back(float(rng.uniform(-0.5, 0.5)));
    }
    save_deep_model(m, tmp.string());
    unseal(tmp, out / (m.arch.name() + ".plies"));
  }
  fs::remove(tmp);
  return 0;
}
