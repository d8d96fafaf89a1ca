// The native model file (safetensors): round trip, and every damaged or
// mismatched file rejected with a message naming the file and the problem.
#include <gtest/gtest.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <string>

#include "infer/classical.hpp"
#include "infer/model_file.hpp"
#include "infer/plies_infer.h"
#include "src/error.hpp"

#include "infer/detail/xxh3.hpp"

using namespace plies;
namespace fs = std::filesystem;

namespace {

fs::path tmp(const std::string& name) { return fs::temp_directory_path() / ("plies_mf_" + name); }

ModelFile sample() {
  ModelFile m;
  m.kind = "knn";
  m.config = {{"family", "classical"}, {"spec", "knn"}};
  const float f[6] = {1, 2, 3, 4, 5, 6};
  const int32_t i[3] = {7, -8, 9};
  const double d[2] = {0.25, -1e300};
  const int64_t l[1] = {int64_t(1) << 40};
  m.put_f32("a.f", f, {2, 3});
  m.put_i32("b.i", i, {3});
  m.put_f64("c.d", d, {2});
  m.put_i64("d.l", l, {1});
  m.put_f32("e.empty", f, {0, 3});
  return m;
}

std::string error_of(const std::string& path, const std::string& kind = "") {
  try {
    read_model_file(path, kind);
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

void write_bytes(const fs::path& p, const std::string& bytes) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f << bytes;
}

std::string read_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

}  // namespace

TEST(ModelFile, RoundTrip) {
  const auto p = tmp("roundtrip.plies").string();
  write_model_file(sample(), p);
  const ModelFile r = read_model_file(p, "knn");
  EXPECT_EQ(r.kind, "knn");
  EXPECT_EQ(r.path, p);
  EXPECT_EQ(r.config["spec"], "knn");
  EXPECT_EQ(r.get_f32("a.f", {2, 3}), (std::vector<float>{1, 2, 3, 4, 5, 6}));
  EXPECT_EQ(r.get_i32("b.i"), (std::vector<int32_t>{7, -8, 9}));
  EXPECT_EQ(r.get_f64("c.d"), (std::vector<double>{0.25, -1e300}));
  EXPECT_EQ(r.get_i64("d.l"), (std::vector<int64_t>{int64_t(1) << 40}));
  EXPECT_TRUE(r.get_f32("e.empty", {0, 3}).empty());
  fs::remove(p);
}

TEST(ModelFile, IsPlainSafetensors) {
  // 8-byte little-endian header length, JSON header padded to 8, raw data.
  const auto p = tmp("layout.plies");
  write_model_file(sample(), p.string());
  const std::string b = read_bytes(p);
  uint64_t hl = 0;
  std::memcpy(&hl, b.data(), 8);
  EXPECT_EQ(hl % 8, 0u);
  const auto j = nlohmann::json::parse(b.substr(8, hl));
  EXPECT_EQ(j["__metadata__"]["format"], "plies-model");
  EXPECT_EQ(j["__metadata__"]["format_version"], "2");
  EXPECT_EQ(j["__metadata__"]["written_by"], std::string("plies ") + plies_version());
  EXPECT_EQ(read_model_file(p.string()).written_by, std::string("plies ") + plies_version());
  // The seal (issue 20): the last 8 data bytes, an ordinary U8 tensor to safetensors.
  EXPECT_EQ(j["__checksum__"]["dtype"], "U8");
  EXPECT_EQ(j["__checksum__"]["data_offsets"][1].get<std::size_t>() + 8 + hl, b.size());
  EXPECT_EQ(j["a.f"]["dtype"], "F32");
  EXPECT_EQ(j["a.f"]["shape"], nlohmann::json::array({2, 3}));
  const auto off = j["a.f"]["data_offsets"];
  float first = 0;
  std::memcpy(&first, b.data() + 8 + hl + off[0].get<std::size_t>(), 4);
  EXPECT_EQ(first, 1.0f);
  fs::remove(p);
}

TEST(ModelFile, WrongShapeOrDtypeNamesTheTensor) {
  const auto p = tmp("shape.plies").string();
  write_model_file(sample(), p);
  const ModelFile r = read_model_file(p);
  try {
    r.get_f32("a.f", {3, 2});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tensor 'a.f' has shape [2, 3], expected [3, 2]"), std::string::npos)
        << e.what();
    EXPECT_NE(std::string(e.what()).find(p), std::string::npos);
  }
  EXPECT_THROW(r.get_i32("a.f"), Error);
  EXPECT_THROW(r.tensor("missing"), Error);
  fs::remove(p);
}

TEST(ModelFile, RejectsDamagedAndForeignFiles) {
  const auto good = tmp("good.plies");
  write_model_file(sample(), good.string());
  const std::string b = read_bytes(good);
  const auto bad = tmp("bad.plies").string();

  EXPECT_EQ(error_of(tmp("does_not_exist").string()), tmp("does_not_exist").string() + ": no such file");
  EXPECT_EQ(error_of(fs::temp_directory_path().string()), fs::temp_directory_path().string() + ": is a directory, not a model file");
  write_bytes(bad, "abc");
  EXPECT_NE(error_of(bad).find("not a plies model file"), std::string::npos);
  write_bytes(bad, "this is a CSV file,1,2,3\n4,5,6\n");
  EXPECT_NE(error_of(bad).find("not a plies model file"), std::string::npos);
  write_bytes(bad, b.substr(0, b.size() - 5));  // truncated data
  EXPECT_NE(error_of(bad).find("truncated"), std::string::npos) << error_of(bad);
  write_bytes(bad, b.substr(0, 40));  // truncated header
  EXPECT_NE(error_of(bad).find("truncated"), std::string::npos) << error_of(bad);
  // A newer format version (sealed again, as a newer plies would write it).
  std::string newer = b;
  const auto pos = newer.find("\"format_version\":\"2\"");
  ASSERT_NE(pos, std::string::npos);
  newer[pos + std::string("\"format_version\":\"").size()] = '9';
  const uint64_t sum = XXH3_64bits(newer.data(), newer.size() - 8);
  std::memcpy(newer.data() + newer.size() - 8, &sum, 8);
  write_bytes(bad, newer);
  EXPECT_NE(error_of(bad).find("version 9 (written by plies " + std::string(plies_version()) + "), plies "),
            std::string::npos)
      << error_of(bad);
  EXPECT_NE(error_of(bad).find("(update plies)"), std::string::npos) << error_of(bad);
  // Another kind than expected.
  EXPECT_NE(error_of(good.string(), "svm").find("a knn model, expected svm"), std::string::npos);
  // Every message names the file.
  EXPECT_NE(error_of(bad).find(bad), std::string::npos);
  fs::remove(good);
  fs::remove(bad);
}

TEST(ModelFile, ClassicalLoaderRejectsOtherFamilies) {
  ModelFile m;
  m.kind = "cnn-lstm";
  m.config = {{"family", "deep"}};
  const auto p = tmp("deep.plies").string();
  write_model_file(m, p);
  try {
    load_classical_model(p);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("a cnn-lstm model, expected a classical model"), std::string::npos)
        << e.what();
  }
  fs::remove(p);
}

// A scale of 0 or NaN would turn every reading into inf or NaN; the loaders
// (evaluate, export, the engine) refuse it, naming the file and the channel.
TEST(ModelFile, ScalerMustBeFiniteAndPositive) {
  for (const float bad : {0.0f, -1.0f, std::numeric_limits<float>::quiet_NaN()}) {
    ModelFile m;
    m.kind = "knn";
    m.path = "m.plies";
    const float mean[2] = {1, 2}, scale[2] = {1, bad};
    m.put_f32("scaler.mean", mean, {2});
    m.put_f32("scaler.scale", scale, {2});
    try {
      read_scaler(m, 2);
      FAIL() << bad;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("m.plies: scaler channel 1 has mean 2"), std::string::npos) << e.what();
    }
  }
  ModelFile ok;
  const float mean[1] = {3}, scale[1] = {0.5f};
  ok.put_f32("scaler.mean", mean, {1});
  ok.put_f32("scaler.scale", scale, {1});
  EXPECT_EQ(read_scaler(ok, 1).scale[0], 0.5f);
}

TEST(ModelFile, WriteIsAtomic) {
  const auto p = tmp("atomic.plies");
  write_model_file(sample(), p.string());
  for (const auto& e : fs::directory_iterator(fs::temp_directory_path()))
    EXPECT_EQ(e.path().filename().string().find(".plies_mf_atomic.plies.tmp"), std::string::npos);
  EXPECT_THROW(write_model_file(sample(), "/nonexistent_dir/x.plies"), Error);
  fs::remove(p);
}
