#include "reproduce/sweeps.hpp"

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <map>
#include <set>

#include "models/spec.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "src/rng.hpp"

namespace plies::reproduce {

namespace fs = std::filesystem;

namespace {

bool same_protocol(const SweepConfig& a, const SweepConfig& b) {
  const auto ja = a.to_json(), jb = b.to_json();
  return ja["cv"] == jb["cv"] && ja["seeds"] == jb["seeds"] && ja["train"] == jb["train"];
}

std::string read_small_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

}  // namespace

const std::vector<std::string>& sweep_tables() {
  static const std::vector<std::string> t = {"table3.4", "table3.5", "table3.6"};
  return t;
}

std::string quick_hidden(long long ref) { return std::to_string(std::max(8LL, ref / kQuickHiddenDivisor)); }

SweepConfig sweep_config(const std::string& table, bool quick, uint64_t seed) {
  SweepConfig c = SweepConfig::preset(table, quick);
  c.seeds = quick ? std::vector<uint64_t>{seed} : std::vector<uint64_t>{seed, seed + 1};
  for (auto& cell : c.cells) {
    ModelSpec ms = ModelSpec::parse(cell.spec);
    if (quick && ms.has("hidden")) {
      const long long ref_hidden = ms.get_int("hidden", 256);
      ms.params["hidden"] = quick_hidden(ref_hidden);
      if (cell.label.rfind("hidden=", 0) == 0)
        cell.label = "hidden=" + ms.params["hidden"] + " (ref. " + std::to_string(ref_hidden) + ")";
    }
    cell.spec = ms.str();
  }
  if (quick) {
    c.split.folds = kQuickFolds;
    c.train.epochs = kQuickEpochs;
    c.train.patience = kQuickPatience;
    // Short: the sweep library draws it as the bar chart's title.
    const std::string h = quick_hidden(256);
    c.title = table == "table3.4"   ? "Table 3.4 --quick: architectures, hidden " + h + " (ref. 256), conv 4, rnn 2"
              : table == "table3.5" ? "Table 3.5 --quick: CNN depth, 2 LSTM layers, hidden " + h + " (ref. 256)"
                                    : "Table 3.6 --quick: hidden " + quick_hidden(128) + "/" + h + "/" +
                                          quick_hidden(512) + " (ref. 128/256/512), conv 4, rnn 2";
  }
  return c;
}

std::string data_fingerprint(const Dataset& ds) {
  uint64_t h = fnv1a(ds.readings.data(), ds.readings.size() * sizeof(float));
  h = fnv1a(ds.episode_offsets.data(), ds.episode_offsets.size() * sizeof(int64_t), h);
  h = fnv1a(ds.labels.data(), ds.labels.size() * sizeof(int32_t), h);
  h = fnv1a(ds.reading_labels.data(), ds.reading_labels.size() * sizeof(int32_t), h);
  char b[32];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(h));
  return b;
}

SweepOutcome run_table_sweep(const Dataset& gray, const std::string& table, const SweepStepOptions& o,
                             const fs::path& sweeps_dir, const std::vector<SweepOutcome>& earlier) {
  const auto t0 = std::chrono::steady_clock::now();
  SweepOutcome out{sweep_config(table, o.quick, o.seed), {}, "", 0, 0, 0};
  const SweepConfig& c = out.config;
  out.dir_name = c.name;
  const fs::path dir = sweeps_dir / c.name;
  const std::string cfg_text = c.to_json().dump(2) + "\n";
  const std::string fingerprint = data_fingerprint(gray) + "\n";
  if (fs::exists(dir)) {
    nlohmann::json old;
    try {
      old = nlohmann::json::parse(read_small_file(dir / "config.json"));
    } catch (const nlohmann::json::exception&) {
    }
    // Another grid or other data: start over.
    if (old != c.to_json() || read_small_file(dir / "data.fingerprint") != fingerprint) fs::remove_all(dir);
  }
  std::error_code ec;
  fs::create_directories(dir, ec);
  if (ec) throw Error(dir.string() + ": cannot create folder (" + ec.message() + ")");
  write_text_atomic((dir / "config.json").string(), cfg_text);
  write_text_atomic((dir / "data.fingerprint").string(), fingerprint);
  std::set<std::string> done;
  for (const auto& r : read_sweep_rows(dir.string())) done.insert(r.value("job", ""));
  out.resumed = done.size();
  std::map<std::string, std::string> label_of;
  for (const auto& cell : c.cells) label_of[cell.spec] = cell.label;
  for (const auto& e : earlier) {
    if (!same_protocol(e.config, c)) continue;
    for (const auto& r : e.rows) {
      const std::string job = r.value("job", "");
      const auto it = label_of.find(r.value("cell", ""));
      if (it == label_of.end() || done.count(job) || r.value("status", "") != "ok") continue;
      nlohmann::json copy = r;
      copy["label"] = it->second;
      copy["copied_from"] = e.dir_name;
      append_sweep_row(dir.string(), copy);
      done.insert(job);
      ++out.reused;
    }
  }
  SweepRunOptions ro;
  ro.out_dir = dir.string();
  ro.data_path = "data/gray_towel.h5";
  ro.workers = o.threads;  // 0 = one job per core
  ro.threads_per_job = 1;
  ro.progress = o.progress;
  out.rows = run_sweep(gray, c, ro);
  write_sweep_report(c, out.rows, dir.string(), "data/gray_towel.h5", gray.is_simulated(), &gray);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace plies::reproduce
