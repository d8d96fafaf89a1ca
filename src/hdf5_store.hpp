// The dataset store: plies datasets as HDF5 files any HDF5 tool reads
// (schema in docs/dataset-format.md). Writes are atomic (temporary + rename).
#pragma once

#include <string>

#include "src/dataset.hpp"

namespace plies {

inline constexpr const char* kDatasetFormat = "plies-dataset";
inline constexpr int kDatasetFormatVersion = 1;

// Validates `ds` and writes it to `path` atomically. Throws plies::Error.
void write_dataset(const Dataset& ds, const std::string& path);

// Reads and validates a plies dataset. Throws plies::Error naming the file
// and what was wrong (missing array, wrong shape, newer format version...).
Dataset read_dataset(const std::string& path);

}  // namespace plies
