// The model SPEC parser and its checks (names, parameters, values), as
// `plies cv --model SPEC` checks a SPEC before it reads any data.
#include <string>

#include "fuzz/fuzz_util.hpp"
#include "models/spec.hpp"
#include "train/fold.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  const std::string text(reinterpret_cast<const char*>(data), size);
  plies::fuzz::expect_plies_error([&] {
    const plies::ModelSpec s = plies::ModelSpec::parse(text);
    // The canonical form parses back to the same spec.
    if (plies::ModelSpec::parse(s.str()).str() != s.str()) __builtin_trap();
    plies::check_model_spec(text);
  });
  return 0;
}
