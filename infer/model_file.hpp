// The native model file: one file per model holding architecture, scaler,
// class names and weights, readable without LibTorch, HDF5 or OpenCV.
//
// Layout = safetensors (any Python user can open it with `safetensors` or a
// few lines of numpy):
//   u64 little-endian  header length H
//   H bytes            JSON: {"__metadata__": {string: string},
//                             "<tensor>": {"dtype": "F32", "shape": [..], "data_offsets": [b, e]}, ...}
//   raw bytes          tensors, little-endian, at the offsets above
// plies keeps in __metadata__: "format" = "plies-model", "format_version",
// "kind" (knn, svm, logreg, forest, cnn-lstm, ...), "config" (a JSON
// string: spec, classes, channels, hyper-parameters) and "written_by"
// ("plies 0.1.0": which release wrote it; absent in files from before
// 2026-12-25, optional on read).
// Version 2 seals the file: the last tensor, "__checksum__" (U8 [8]), holds
// the XXH3-64 (little-endian) of every byte before it, header included, so a
// flipped bit anywhere is "damaged", never a silently different model. It is
// checked at open before anything is parsed. Version 1 files (no checksum)
// still load, unchecked; `plies export --format native` rewrites one sealed.
#pragma once

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace plies {

inline constexpr const char* kModelFormat = "plies-model";
inline constexpr int kModelFormatVersion = 2;
inline constexpr const char* kModelChecksumTensor = "__checksum__";

enum class DType { F32, F64, I32, I64, U8 };

struct Tensor {
  DType dtype = DType::F32;
  std::vector<int64_t> shape;
  std::vector<uint8_t> bytes;  // little-endian payload
  std::size_t numel() const;
};

struct ModelFile {
  std::string kind;        // which model family reads this file
  nlohmann::json config;   // everything that is not a tensor
  std::map<std::string, Tensor> tensors;

  // Typed put/get. get_* checks dtype and, when `shape` is given, the shape,
  // throwing plies::Error("<file>: tensor '<name>' has shape [..], expected [..]").
  void put_f32(const std::string& name, const float* data, std::vector<int64_t> shape);
  void put_f64(const std::string& name, const double* data, std::vector<int64_t> shape);
  void put_i32(const std::string& name, const int32_t* data, std::vector<int64_t> shape);
  void put_i64(const std::string& name, const int64_t* data, std::vector<int64_t> shape);
  std::vector<float> get_f32(const std::string& name, const std::vector<int64_t>& shape = {}) const;
  std::vector<double> get_f64(const std::string& name, const std::vector<int64_t>& shape = {}) const;
  std::vector<int32_t> get_i32(const std::string& name, const std::vector<int64_t>& shape = {}) const;
  std::vector<int64_t> get_i64(const std::string& name, const std::vector<int64_t>& shape = {}) const;
  const Tensor& tensor(const std::string& name) const;  // throws if missing

  std::string path;        // where it was read from, for messages ("" if built in memory)
  std::string written_by;  // read: "plies 0.1.0", or "" for a file from before it was recorded.
                           // write_model_file always records this plies.
};

// Atomic write (temporary + rename). Throws plies::Error.
void write_model_file(const ModelFile& m, const std::string& path);
// Reads and checks the checksum ("<file>: damaged model file: ..."), format,
// version and every tensor's bounds. `expected_kind`
// (if non-empty) must match, else "<file>: a <kind> model, expected <expected>".
ModelFile read_model_file(const std::string& path, const std::string& expected_kind = "");

}  // namespace plies
