// The sweep config parser: bytes -> a file -> SweepConfig::from_file (JSON,
// then every key, the grid's expansion and each cell's SPEC), as `plies
// sweep CONFIG.json` reads it, then the job list it would run.
#include "fuzz/fuzz_util.hpp"
#include "train/sweep.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  static const std::string path = (plies::fuzz::work_dir() / "sweep.json").string();
  plies::fuzz::write_file(path, data, size);
  plies::fuzz::expect_plies_error([&] {
    const plies::SweepConfig c = plies::SweepConfig::from_file(path);
    plies::sweep_jobs(c);
    c.to_json();
  });
  return 0;
}
