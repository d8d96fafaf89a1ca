// The dataset reader: bytes -> a file -> read_dataset (HDF5's own parser,
// then plies' schema and validation checks).
#include "fuzz/fuzz_util.hpp"
#include "src/hdf5_store.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  static const std::string path = (plies::fuzz::work_dir() / "data.h5").string();
  plies::fuzz::write_file(path, data, size);
  plies::fuzz::expect_plies_error([&] { plies::read_dataset(path); });
  return 0;
}
