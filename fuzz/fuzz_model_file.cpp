// The native model file reader and every loader behind it (classical
// predictors, deep models, the engine). Each input is tried twice: as it
// is (a damaged or foreign file: the checksum path), and sealed with its own
// XXH3-64 appended, so the fuzzer gets past the checksum into the header
// parser, the tensor bounds and the loaders' shape checks.
#include <cmath>
#include <cstring>
#include <vector>

#include "fuzz/fuzz_util.hpp"
#include "infer/classical.hpp"
#include "infer/deep_model.hpp"
#include "infer/engine.hpp"
#include "infer/model_file.hpp"

#include "infer/detail/xxh3.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace plies;
  static const std::string path = (fuzz::work_dir() / "model.plies").string();
  std::vector<uint8_t> bytes(data, data + size);
  for (int sealed = 0; sealed < 2; ++sealed) {
    if (sealed) {
      const uint64_t sum = XXH3_64bits(data, size);
      const auto* s = reinterpret_cast<const uint8_t*>(&sum);
      bytes.insert(bytes.end(), s, s + 8);
    }
    fuzz::write_file(path, bytes.data(), bytes.size());
    fuzz::expect_plies_error([&] {
      const ModelFile m = read_model_file(path);
      fuzz::expect_plies_error([&] { classical_model_from_file(m); });
      fuzz::expect_plies_error([&] { deep_model_from_file(m); });
      // The engine a controller opens: then a few readings, one of them bad.
      Engine e = Engine::open(path);
      std::vector<float> r(e.channels(), 1.0f);
      Prediction p;
      for (int i = 0; i < 3; ++i) {
        if (i == 1 && !r.empty()) r[0] = std::nanf("");
        e.push(r.data(), r.size(), p);
      }
    });
  }
  return 0;
}
