// Corruption is caught, not streamed (issue 20): every single-bit flip of a
// native model file, in its length, its JSON header, its weights or its
// checksum, makes every loader say "damaged model file" naming the file.
// Before the checksum, 60 of 60 flips in an LSTM's weights loaded silently.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>

#include "infer/classical.hpp"
#include "infer/deep_model.hpp"
#include "infer/engine.hpp"
#include "infer/model_file.hpp"
#include "models/classical.hpp"
#include "models/spec.hpp"
#include "src/error.hpp"
#include "src/rng.hpp"
#include "tests/infer/engine_test_util.hpp"
#include "tests/test_util.hpp"

#include "infer/detail/xxh3.hpp"

using namespace plies;
namespace fs = std::filesystem;

namespace {

std::string read_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

void write_bytes(const fs::path& p, const std::string& b) {
  std::ofstream f(p, std::ios::binary | std::ios::trunc);
  f << b;
}

uint64_t header_length(const std::string& b) {
  uint64_t hl = 0;
  std::memcpy(&hl, b.data(), 8);
  return hl;
}

// A classical model fitted on a small synthetic 3-class, 4-channel set.
void save_classical(const std::string& spec, const fs::path& path) {
  constexpr std::size_t n = 300, C = 4, K = 3;
  Rng rng(7);
  std::vector<float> Z(n * C);
  std::vector<int32_t> y(n);
  for (std::size_t i = 0; i < n; ++i) {
    y[i] = int32_t(i % K);
    for (std::size_t c = 0; c < C; ++c) Z[i * C + c] = float(rng.uniform(-1, 1) + (c == std::size_t(y[i]) ? 2 : 0));
  }
  ClassicalModel m;
  m.spec = spec;
  m.classes = {"a", "b", "c"};
  m.channels = {"w", "x", "y", "z"};
  m.scaler.mean = {0, 0, 0, 0};
  m.scaler.scale = {1, 1, 1, 1};
  m.predictor = fit_classical(ModelSpec::parse(spec), Z.data(), y.data(), n, C, K, 1, 1);
  save_classical_model(m, path.string());
}

// Flips `bit` of byte `pos` in place (the file stays the same size).
void flip(int fd, std::size_t pos, int bit) {
  uint8_t c = 0;
  ASSERT_EQ(::pread(fd, &c, 1, off_t(pos)), 1);
  c ^= uint8_t(1u << bit);
  ASSERT_EQ(::pwrite(fd, &c, 1, off_t(pos)), 1);
}

struct Tally {
  std::size_t tried = 0, caught = 0;
};

// Every bit of files up to 64 KiB; beyond, every bit of the length, the
// header and the checksum, and 4,096 seeded random bits of the weights.
Tally flip_every_bit(const fs::path& path, const std::function<void(const std::string&)>& load) {
  const std::string good = read_bytes(path);
  const std::size_t size = good.size(), head = 8 + header_length(good);
  std::vector<std::pair<std::size_t, int>> where;
  auto all_bits = [&](std::size_t b, std::size_t e) {
    for (std::size_t i = b; i < e; ++i)
      for (int k = 0; k < 8; ++k) where.push_back({i, k});
  };
  if (size <= (64u << 10)) {
    all_bits(0, size);
  } else {
    all_bits(0, head);
    all_bits(size - 8, size);
    std::mt19937_64 g(20);
    std::uniform_int_distribution<std::size_t> pos(head, size - 9);
    for (int i = 0; i < 4096; ++i) where.push_back({pos(g), int(g() % 8)});
  }
  Tally t;
  const int fd = ::open(path.c_str(), O_RDWR);
  EXPECT_GE(fd, 0);
  for (const auto& [pos, bit] : where) {
    flip(fd, pos, bit);
    ++t.tried;
    std::string what;
    try {
      load(path.string());
    } catch (const Error& e) {
      what = e.what();
    }
    // One line, naming the file, saying it is damaged.
    if (what.find(path.string() + ": damaged model file") == 0 && what.find('\n') == std::string::npos)
      ++t.caught;
    else if (t.tried - t.caught <= 5)
      ADD_FAILURE() << path << ": flip of bit " << bit << " of byte " << pos << " (header ends at " << head
                    << "): " << (what.empty() ? "loaded without a word" : what);
    flip(fd, pos, bit);
  }
  ::close(fd);
  EXPECT_EQ(read_bytes(path), good);
  load(path.string());  // restored: loads again
  return t;
}

}  // namespace

TEST(ModelFileDamage, EverySingleBitFlipIsCaught) {
  std::vector<std::pair<fs::path, std::function<void(const std::string&)>>> files;
  auto classical = [](const std::string& p) { load_classical_model(p); };
  auto deep = [](const std::string& p) { load_deep_model(p); };
  auto engine = [](const std::string& p) { Engine::open(p); };
  for (const char* spec : {"knn:k=3", "logreg", "svm", "forest:trees=3,max_depth=3"}) {
    const auto p = test::temp_file("plies_damage", std::string(spec).substr(0, 3) + ".plies");
    save_classical(spec, p);
    files.push_back({p, classical});
  }
  const auto lstm = test::temp_file("plies_damage", "lstm.plies");
  save_deep_model(test::random_deep_model(test::make_arch(DeepKind::Lstm, 15, 4, 64, 2), 3), lstm.string());
  files.push_back({lstm, deep});
  const auto cnn_lstm = test::temp_file("plies_damage", "cnn_lstm.plies");
  save_deep_model(test::random_deep_model(test::make_arch(DeepKind::CnnLstm, 15, 4, 16, 1), 4), cnn_lstm.string());
  files.push_back({cnn_lstm, engine});  // through the engine a controller opens
  std::size_t tried = 0, caught = 0;
  for (const auto& [p, load] : files) {
    const Tally t = flip_every_bit(p, load);
    EXPECT_EQ(t.caught, t.tried) << p;
    std::printf("%-40s %8zu bytes: %6zu of %6zu flips caught\n", p.filename().c_str(), std::size_t(fs::file_size(p)),
                t.caught, t.tried);
    tried += t.tried;
    caught += t.caught;
  }
  std::printf("all: %zu of %zu single-bit flips caught\n", caught, tried);
  EXPECT_GT(tried, 100000u);
}

TEST(ModelFileDamage, TruncationAtAnyLengthIsCaught) {
  const auto p = test::temp_file("plies_damage", "trunc.plies");
  save_classical("logreg", p);
  const std::string good = read_bytes(p);
  const auto cut = test::temp_file("plies_damage", "cut.plies");
  // From 24 bytes on, the file holds its first mark ({"__checksum__" follows
  // the length); a shorter stub is "not a plies model file ... (truncated?)".
  for (std::size_t n = 24; n < good.size(); n += 1) {
    write_bytes(cut, good.substr(0, n));
    try {
      read_model_file(cut.string());
      ADD_FAILURE() << "truncated to " << n << " bytes loaded";
    } catch (const Error& e) {
      ASSERT_NE(std::string(e.what()).find("damaged model file"), std::string::npos) << n << ": " << e.what();
    }
  }
}

// Version 1 files (before the checksum) still load, unchecked; the seal is
// the XXH3-64 of every byte before the last 8, which any Python user can check.
TEST(ModelFileDamage, VersionOneFilesStillLoadAndTheSealIsXxh3) {
  const auto p = test::temp_file("plies_damage", "v2.plies");
  save_classical("knn:k=3", p);
  const std::string v2 = read_bytes(p);
  uint64_t sum = 0;
  std::memcpy(&sum, v2.data() + v2.size() - 8, 8);
  EXPECT_EQ(sum, XXH3_64bits(v2.data(), v2.size() - 8));
  auto header = nlohmann::json::parse(v2.substr(8, header_length(v2)));
  EXPECT_EQ(header["__metadata__"]["format_version"], "2");
  ASSERT_TRUE(header.contains("__checksum__"));
  // The same model as version 1: no seal, version "1", data without the last 8 bytes.
  header.erase("__checksum__");
  header["__metadata__"]["format_version"] = "1";
  std::string h = header.dump();
  while (h.size() % 8) h += ' ';
  const uint64_t hl = h.size();
  std::string v1(reinterpret_cast<const char*>(&hl), 8);
  v1 += h + v2.substr(8 + header_length(v2), v2.size() - 8 - header_length(v2) - 8);
  const auto old = test::temp_file("plies_damage", "v1.plies");
  write_bytes(old, v1);
  const ModelFile a = read_model_file(p.string()), b = read_model_file(old.string());
  EXPECT_EQ(a.tensors.size(), b.tensors.size());
  EXPECT_EQ(a.tensors.count("__checksum__"), 0u);
  for (const auto& [name, t] : a.tensors) EXPECT_EQ(t.bytes, b.tensors.at(name).bytes) << name;
  load_classical_model(old.string());
  // Written again, it is sealed.
  write_model_file(b, old.string());
  EXPECT_EQ(read_bytes(old), v2);
  // A file may not smuggle in its own __checksum__ tensor.
  ModelFile bad = b;
  const uint8_t eight[8] = {};
  bad.tensors["__checksum__"] = Tensor{DType::U8, {8}, std::vector<uint8_t>(eight, eight + 8)};
  EXPECT_THROW(write_model_file(bad, old.string()), Error);
}

// Version 1 files carry no checksum, so a crafted one reaches the checks of
// the content: each of these loaded or failed without naming the file.
TEST(ModelFileDamage, CraftedVersionOneFilesAreRefusedNamingTheFile) {
  const auto p = test::temp_file("plies_damage", "knn2.plies");
  save_classical("knn:k=3", p);
  const std::string v2 = read_bytes(p);
  const uint64_t hl2 = header_length(v2);
  // The model as version 1, its header edited by `edit`, then its data by `poke`.
  const auto v1 = [&](const std::function<void(nlohmann::json&)>& edit,
                      const std::function<void(const nlohmann::json&, std::string&)>& poke = nullptr) {
    auto header = nlohmann::json::parse(v2.substr(8, hl2));
    header.erase("__checksum__");
    header["__metadata__"]["format_version"] = "1";
    edit(header);
    std::string data = v2.substr(8 + hl2, v2.size() - 8 - hl2 - 8);
    if (poke) poke(header, data);
    std::string h = header.dump();
    while (h.size() % 8) h += ' ';
    const uint64_t hl = h.size();
    const auto out = test::temp_file("plies_damage", "crafted.plies");
    write_bytes(out, std::string(reinterpret_cast<const char*>(&hl), 8) + h + data);
    // evaluate's reader and the engine's (plies run) refuse a file alike.
    const std::string by_engine = test::error_of([&] { Engine::open(out.string()); });
    try {
      load_classical_model(out.string());
    } catch (const Error& e) {
      EXPECT_EQ(by_engine, e.what());
      return std::string(e.what());
    }
    EXPECT_EQ(by_engine, "no error");
    return std::string("loaded");
  };
  const auto edit_config = [](const std::function<void(nlohmann::json&)>& f) {
    return [f](nlohmann::json& h) {
      auto c = nlohmann::json::parse(h["__metadata__"]["config"].get<std::string>());
      f(c);
      h["__metadata__"]["config"] = c.dump();
    };
  };
  const std::string where = test::temp_file("plies_damage", "crafted.plies").string();
  EXPECT_EQ(v1([](nlohmann::json&) {}), "loaded");
  EXPECT_EQ(v1([](nlohmann::json& h) { h["__metadata__"]["config"] = "[1, 2]"; }),
            where + ": __metadata__.config is not a JSON object");
  EXPECT_EQ(v1([](nlohmann::json& h) {
              auto c = nlohmann::json::parse(h["__metadata__"]["config"].get<std::string>());
              c["knn"]["k"] = 2.5;
              h["__metadata__"]["config"] = c.dump();
            }),
            where + ": knn config: k is 2.5, expected a whole number");
  // The family a knn file names: the engine had loaded a knn saying "deep".
  EXPECT_EQ(v1(edit_config([](nlohmann::json& c) { c["family"] = "deep"; })),
            where + ": a knn model whose config names the family 'deep', expected 'classical' (the file is damaged; "
                    "train it again)");
  // A baseline array of the wrong length is named (it said "15 channels, expected 15").
  EXPECT_EQ(v1(edit_config([](nlohmann::json& c) {
              const std::size_t C = c["channels"].size();  // 4
              c["baseline"] = {{"lo", {1.0, 2.0}}, {"hi", std::vector<double>(C, 9.0)},
                               {"centre", std::vector<double>(C, 5.0)}};
            })),
            where + ": baseline.lo has 2 values, expected one per channel (4)");
  const std::string tiny_scale = v1([](nlohmann::json&) {}, [](const nlohmann::json& h, std::string& data) {
    const float tiny = 1e-40f;  // > 0 and finite, but 1 / tiny is Inf: every reading would be NaN
    std::memcpy(data.data() + h["scaler.scale"]["data_offsets"][0].get<std::size_t>(), &tiny, 4);
  });
  EXPECT_EQ(tiny_scale.rfind(where + ": scaler channel 0 has mean ", 0), 0u) << tiny_scale;
  EXPECT_NE(tiny_scale.find(" and scale 0.000000; expected a finite mean and a finite scale > 0 (with a finite inverse)"),
            std::string::npos)
      << tiny_scale;
}

// A deep model's header edited by hand, sealed again: each edit is this
// file's plies::Error, never a json exception past the documented catch, nor
// a model that opens and predicts otherwise (0 recurrent layers had opened as
// a cnn without its LSTM; 'hidden' = 2^40 had been reported as 0).
TEST(ModelFileDamage, EditedDeepHeadersAreRefusedNamingTheFile) {
  const DeepModel m = test::random_deep_model(test::make_arch(DeepKind::CnnLstm, 4, 3, 8, 1), 5);
  const std::string where = test::temp_file("plies_damage", "deep_edit.plies").string();
  const auto open_edited = [&](const std::function<void(nlohmann::json&)>& edit) {
    ModelFile f = deep_model_to_file(m);
    edit(f.config);
    write_model_file(f, where);
    return test::error_of([&] { Engine::open(where); });
  };
  EXPECT_EQ(open_edited([](nlohmann::json&) {}), "no error");
  EXPECT_EQ(open_edited([](nlohmann::json& c) { c["arch"]["layers"] = 0; }),
            where + ": architecture field 'layers' = 0, expected 1..64");
  EXPECT_EQ(open_edited([](nlohmann::json& c) { c["arch"]["hidden"] = int64_t(1) << 40; }),
            where + ": architecture field 'hidden' = 1099511627776, expected 1..65536");
  EXPECT_EQ(open_edited([](nlohmann::json& c) { c["arch"]["dropout"] = nullptr; }),
            where + ": architecture field 'dropout' is not a number");
  const std::string numbers = open_edited([](nlohmann::json& c) { c["classes"] = {1, 2, 3}; });
  EXPECT_EQ(numbers.rfind(where + ": the model's spec, classes or channels are not text", 0), 0u) << numbers;
  // A header that names a smaller model than its weights: a tensor left over.
  EXPECT_EQ(open_edited([](nlohmann::json& c) { c["arch"]["conv"] = 1; }),
            where + ": tensor 'conv1.bias' is not one a cnn-lstm of these sizes has (conv 1, layers 1): the header and "
                    "the weights disagree");
  // Any other field of the wrong type is still this file's plies::Error.
  const std::string spec = open_edited([](nlohmann::json& c) { c["training"] = 7; c["baseline"] = "x"; });
  EXPECT_EQ(spec.rfind(where + ": ", 0), 0u) << spec;
  EXPECT_EQ(spec.find("not a plies::Error"), std::string::npos) << spec;
  EXPECT_EQ(test::error_of([] { Engine::open(""); }), "no model file given (an empty path)");
}
