// safetensors reader/writer for the native model file (layout in the header).
#include "infer/model_file.hpp"
#include "infer/plies_infer.h"  // plies_version(), for written_by

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <bit>
#include <cerrno>
#include <filesystem>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <string_view>

#include "src/dead_temporaries.hpp"
#include "src/error.hpp"
#include "src/input_file.hpp"

// XXH3-64 over a 4 MB LSTM file costs well under a millisecond at open.
#include "infer/detail/xxh3.hpp"

static_assert(std::endian::native == std::endian::little, "plies model files assume a little-endian host");

namespace plies {

namespace {

std::size_t dtype_size(DType t) {
  switch (t) {
    case DType::F32: return 4;
    case DType::F64: return 8;
    case DType::I32: return 4;
    case DType::I64: return 8;
    case DType::U8: return 1;
  }
  return 1;
}

const char* dtype_name(DType t) {
  switch (t) {
    case DType::F32: return "F32";
    case DType::F64: return "F64";
    case DType::I32: return "I32";
    case DType::I64: return "I64";
    case DType::U8: return "U8";
  }
  return "?";
}

bool dtype_parse(const std::string& s, DType& t) {
  if (s == "F32") t = DType::F32;
  else if (s == "F64") t = DType::F64;
  else if (s == "I32") t = DType::I32;
  else if (s == "I64") t = DType::I64;
  else if (s == "U8") t = DType::U8;
  else return false;
  return true;
}

std::string shape_str(const std::vector<int64_t>& s) {
  std::string r = "[";
  for (std::size_t i = 0; i < s.size(); ++i) r += (i ? ", " : "") + std::to_string(s[i]);
  return r + "]";
}

uint64_t load_le64(const uint8_t* p) {
  uint64_t v;
  std::memcpy(&v, p, 8);  // little-endian host (static_assert above)
  return v;
}

bool contains(const std::vector<uint8_t>& bytes, std::string_view what) {
  return std::search(bytes.begin(), bytes.end(), what.begin(), what.end()) != bytes.end();
}

std::size_t shape_numel(const std::vector<int64_t>& shape) {
  std::size_t n = 1;
  for (auto d : shape) n *= std::size_t(d);
  return n;
}

template <class T>
void put(ModelFile& m, const std::string& name, DType t, const T* data, std::vector<int64_t> shape) {
  for (auto d : shape)
    if (d < 0) throw Error("model tensor '" + name + "': negative dimension in " + shape_str(shape));
  Tensor tt;
  tt.dtype = t;
  tt.shape = std::move(shape);
  const std::size_t n = shape_numel(tt.shape);
  tt.bytes.resize(n * sizeof(T));
  if (n) std::memcpy(tt.bytes.data(), data, n * sizeof(T));
  m.tensors[name] = std::move(tt);
}

template <class T>
std::vector<T> get(const ModelFile& m, const std::string& name, DType t, const std::vector<int64_t>& shape) {
  const Tensor& tt = m.tensor(name);
  const std::string where = m.path.empty() ? std::string("model") : m.path;
  if (tt.dtype != t)
    throw Error(where + ": tensor '" + name + "' has dtype " + dtype_name(tt.dtype) + ", expected " + dtype_name(t));
  if (!shape.empty() && tt.shape != shape)
    throw Error(where + ": tensor '" + name + "' has shape " + shape_str(tt.shape) + ", expected " +
                shape_str(shape));
  std::vector<T> out(tt.numel());
  if (!out.empty()) std::memcpy(out.data(), tt.bytes.data(), out.size() * sizeof(T));
  return out;
}

}  // namespace

std::size_t Tensor::numel() const { return shape_numel(shape); }

void ModelFile::put_f32(const std::string& n, const float* d, std::vector<int64_t> s) { put(*this, n, DType::F32, d, std::move(s)); }
void ModelFile::put_f64(const std::string& n, const double* d, std::vector<int64_t> s) { put(*this, n, DType::F64, d, std::move(s)); }
void ModelFile::put_i32(const std::string& n, const int32_t* d, std::vector<int64_t> s) { put(*this, n, DType::I32, d, std::move(s)); }
void ModelFile::put_i64(const std::string& n, const int64_t* d, std::vector<int64_t> s) { put(*this, n, DType::I64, d, std::move(s)); }
std::vector<float> ModelFile::get_f32(const std::string& n, const std::vector<int64_t>& s) const { return get<float>(*this, n, DType::F32, s); }
std::vector<double> ModelFile::get_f64(const std::string& n, const std::vector<int64_t>& s) const { return get<double>(*this, n, DType::F64, s); }
std::vector<int32_t> ModelFile::get_i32(const std::string& n, const std::vector<int64_t>& s) const { return get<int32_t>(*this, n, DType::I32, s); }
std::vector<int64_t> ModelFile::get_i64(const std::string& n, const std::vector<int64_t>& s) const { return get<int64_t>(*this, n, DType::I64, s); }

const Tensor& ModelFile::tensor(const std::string& name) const {
  const auto it = tensors.find(name);
  if (it == tensors.end())
    throw Error((path.empty() ? std::string("model") : path) + ": tensor '" + name + "' is missing (a " + kind +
                " model file should have it; the file is damaged or from another plies version)");
  return it->second;
}

void write_model_file(const ModelFile& m, const std::string& given) {
  const std::string path = output_target(given);  // a symlink's file; not a FIFO or device
  nlohmann::json header;
  header["__metadata__"] = {{"format", kModelFormat},
                            {"format_version", std::to_string(kModelFormatVersion)},
                            {"kind", m.kind},
                            {"config", m.config.dump()},
                            {"written_by", std::string("plies ") + plies_version()}};
  std::size_t offset = 0;
  for (const auto& [name, t] : m.tensors) {
    if (name == "__metadata__" || name == kModelChecksumTensor)
      throw Error(path + ": a tensor may not be named " + name);
    if (t.bytes.size() != t.numel() * dtype_size(t.dtype))
      throw Error(path + ": tensor '" + name + "' holds " + std::to_string(t.bytes.size()) + " bytes, its shape " +
                  shape_str(t.shape) + " needs " + std::to_string(t.numel() * dtype_size(t.dtype)));
    header[name] = {{"dtype", dtype_name(t.dtype)}, {"shape", t.shape}, {"data_offsets", {offset, offset + t.bytes.size()}}};
    offset += t.bytes.size();
  }
  // The seal: last in the data, so a safetensors reader sees an ordinary U8 tensor.
  header[kModelChecksumTensor] = {
      {"dtype", "U8"}, {"shape", nlohmann::json::array({8})}, {"data_offsets", {offset, offset + 8}}};
  std::string h = header.dump();
  while (h.size() % 8) h += ' ';  // safetensors pads the header to 8 bytes
  // Atomic: temporary beside the target, fsync, rename (infer/ may not link
  // plies::core; src/dead_temporaries.hpp is header-only for that).
  const std::string temp = temporary_beside(path);
  remove_dead_temporaries(path);
  struct Remove {
    const std::string& t;
    LiveTemporary live{t};  // removed by SIGINT / SIGTERM too
    bool keep = false;
    ~Remove() { if (!keep) std::remove(t.c_str()); }
  } guard{temp};
  {
    std::ofstream f(temp, std::ios::binary | std::ios::trunc);
    if (!f) throw Error(path + ": cannot write (" + std::strerror(errno) + ")");
    const uint64_t hl = h.size();
    XXH3_state_t st;
    XXH3_INITSTATE(&st);
    XXH3_64bits_reset(&st);
    auto out = [&](const void* p, std::size_t n) {
      XXH3_64bits_update(&st, p, n);
      f.write(static_cast<const char*>(p), std::streamsize(n));
    };
    out(&hl, 8);
    out(h.data(), h.size());
    for (const auto& [name, t] : m.tensors) out(t.bytes.data(), t.bytes.size());
    const uint64_t sum = XXH3_64bits_digest(&st);
    f.write(reinterpret_cast<const char*>(&sum), 8);
    f.flush();
    if (!f) throw Error(path + ": write failed (" + std::strerror(errno) + ")");
  }
  const int fd = ::open(temp.c_str(), O_RDONLY);
  if (fd >= 0) {
    ::fsync(fd);
    ::close(fd);
  }
  if (std::rename(temp.c_str(), path.c_str()) != 0)
    throw Error(path + ": cannot rename temporary into place: " + std::strerror(errno));
  guard.keep = true;
}

ModelFile read_model_file(const std::string& path, const std::string& expected_kind) {
  if (path.empty()) throw Error("no model file given (an empty path)");  // had been ": no such file"
  require_regular_file(path, "a model file");
  std::ifstream f(path, std::ios::binary);
  if (!f) throw Error(path + ": cannot open model file (" + std::strerror(errno) + ")");
  // The whole file at once: the checksum is checked before a byte is parsed,
  // so a damaged file is reported as damaged, not as whatever the flip made it.
  f.seekg(0, std::ios::end);
  const auto end = f.tellg();
  f.seekg(0);
  if (end < 0) throw Error(path + ": cannot read model file (not a regular file?)");
  const uint64_t size = uint64_t(end);
  std::vector<uint8_t> bytes(size);
  if (size) f.read(reinterpret_cast<char*>(bytes.data()), std::streamsize(size));
  if (!f) throw Error(path + ": cannot read model file (" + std::strerror(errno) + ")");
  const bool sealed = size >= 16 && XXH3_64bits(bytes.data(), size - 8) == load_le64(bytes.data() + size - 8);
  // Not sealed: a version 1 file (no checksum), a foreign file, or a sealed
  // file that changed. A single flip cannot erase both marks of a sealed one.
  if (!sealed && (contains(bytes, std::string("\"") + kModelChecksumTensor + "\"") ||
                  contains(bytes, "\"format_version\":\"" + std::to_string(kModelFormatVersion) + "\"")))
    throw Error(path + ": damaged model file: its checksum does not match its bytes (changed on disk or in a copy, "
                       "or truncated); copy it again or retrain");
  const std::string not_model = path + ": not a plies model file (expected a safetensors file written by 'plies train')";
  if (size < 8) throw Error(not_model + ": only " + std::to_string(size) + " bytes");
  // The likeliest mix-up: a dataset where the model belongs.
  if (std::memcmp(bytes.data(), "\x89HDF\r\n\x1a\n", 8) == 0) throw Error(not_model + ": it is an HDF5 file (a dataset?)");
  // The next: plies' own TorchScript export (a zip archive), where its source belongs.
  if (std::memcmp(bytes.data(), "PK\x03\x04", 4) == 0)
    throw Error(not_model + ": it is a zip archive (a TorchScript export? give the .plies file it was exported from)");
  // A safetensors header is JSON from byte 8 on; anything else (text, another
  // format) is not one, whatever its first 8 bytes say as a length.
  if (size > 8 && bytes[8] != '{') throw Error(not_model + ": no JSON header at byte 8");
  const uint64_t hl = load_le64(bytes.data());
  if (hl == 0 || hl > size - 8 || hl > (uint64_t(100) << 20))
    throw Error(not_model + ": header length " + std::to_string(hl) + " does not fit the file's " +
                std::to_string(size) + " bytes (truncated?)");
  const std::string_view h(reinterpret_cast<const char*>(bytes.data()) + 8, hl);
  nlohmann::json header = nlohmann::json::parse(h, nullptr, /*allow_exceptions=*/false);
  if (header.is_discarded() || !header.is_object()) throw Error(not_model + ": header is not JSON");
  const auto meta = header.find("__metadata__");
  if (meta == header.end() || !meta->is_object()) throw Error(not_model + ": no __metadata__");
  auto meta_str = [&](const char* key) -> std::string {
    const auto it = meta->find(key);
    if (it == meta->end() || !it->is_string()) throw Error(not_model + ": __metadata__ has no '" + key + "'");
    return it->get<std::string>();
  };
  if (meta_str("format") != kModelFormat)
    throw Error(path + ": format '" + meta_str("format") + "', expected '" + kModelFormat + "'");
  int version = 0;
  try {
    version = std::stoi(meta_str("format_version"));
  } catch (const std::logic_error&) {
    throw Error(path + ": format_version '" + meta_str("format_version") + "' is not a number");
  }
  // Optional: files from before 2026-12-25 do not say which plies wrote them.
  const auto writer = meta->find("written_by");
  const std::string written_by = writer != meta->end() && writer->is_string() ? writer->get<std::string>() : "";
  if (version < 1 || version > kModelFormatVersion)
    throw Error(path + ": model format version " + std::to_string(version) +
                (written_by.empty() ? "" : " (written by " + written_by + ")") + ", plies " + plies_version() +
                " reads versions 1.." + std::to_string(kModelFormatVersion) +
                (version > kModelFormatVersion ? " (update plies)" : ""));
  // From version 2 on a file must be sealed; only version 1 predates the seal.
  if ((version >= 2) != sealed)
    throw Error(path + (sealed ? ": a version 1 model file with a checksum (not written by plies)"
                               : ": damaged model file: a version " + std::to_string(version) +
                                     " file without a valid checksum; copy it again or retrain"));
  ModelFile m;
  m.path = path;
  m.written_by = written_by;
  m.kind = meta_str("kind");
  if (!expected_kind.empty() && m.kind != expected_kind)
    throw Error(path + ": a " + m.kind + " model, expected " + expected_kind);
  m.config = nlohmann::json::parse(meta_str("config"), nullptr, false);
  if (m.config.is_discarded()) throw Error(path + ": __metadata__.config is not JSON");
  if (!m.config.is_object()) throw Error(path + ": __metadata__.config is not a JSON object");

  const uint8_t* data = bytes.data() + 8 + hl;
  // The seal's own 8 bytes are not a tensor of the model.
  const uint64_t data_size = size - 8 - hl - (sealed ? 8 : 0);
  if (sealed) {
    const auto c = header.find(kModelChecksumTensor);
    const nlohmann::json want = {
        {"dtype", "U8"}, {"shape", nlohmann::json::array({8})}, {"data_offsets", {data_size, data_size + 8}}};
    if (c == header.end() || *c != want)
      throw Error(not_model + ": the checksum is not the last 8 bytes, as tensor '" + kModelChecksumTensor + "'");
  }
  for (auto it = header.begin(); it != header.end(); ++it) {
    if (it.key() == "__metadata__" || (sealed && it.key() == kModelChecksumTensor)) continue;
    const auto& v = it.value();
    const std::string bad = path + ": tensor '" + it.key() + "': ";
    if (!v.is_object() || !v.contains("dtype") || !v.contains("shape") || !v.contains("data_offsets"))
      throw Error(bad + "needs dtype, shape and data_offsets");
    Tensor t;
    if (!v["dtype"].is_string() || !dtype_parse(v["dtype"].get<std::string>(), t.dtype))
      throw Error(bad + "unsupported dtype " + v["dtype"].dump() + " (expected F32, F64, I32, I64 or U8)");
    if (!v["shape"].is_array()) throw Error(bad + "shape is not a list");
    for (const auto& d : v["shape"]) {
      if (!d.is_number_integer() || d.get<int64_t>() < 0) throw Error(bad + "bad shape " + v["shape"].dump());
      t.shape.push_back(d.get<int64_t>());
    }
    // The product must not wrap: [2^62, 4] would "match" a few bytes and size loops elsewhere.
    uint64_t n = 1;
    for (auto d : t.shape)
      if (d != 0 && n > (uint64_t(1) << 62) / uint64_t(d)) throw Error(bad + "shape " + v["shape"].dump() + " is too large");
      else n *= uint64_t(d);
    const auto& off = v["data_offsets"];
    if (!off.is_array() || off.size() != 2 || !off[0].is_number_unsigned() || !off[1].is_number_unsigned())
      throw Error(bad + "bad data_offsets " + off.dump());
    const uint64_t b = off[0].get<uint64_t>(), e = off[1].get<uint64_t>();
    if (b > e || e > data_size)
      throw Error(bad + "data_offsets [" + std::to_string(b) + ", " + std::to_string(e) + "] outside the " +
                  std::to_string(data_size) + " data bytes (truncated file?)");
    if (e - b != t.numel() * dtype_size(t.dtype))
      throw Error(bad + std::to_string(e - b) + " bytes do not match shape " + shape_str(t.shape));
    t.bytes.assign(data + b, data + e);
    m.tensors[it.key()] = std::move(t);
  }
  return m;
}

}  // namespace plies
