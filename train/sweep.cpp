#include "train/sweep.hpp"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <climits>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <set>
#include <sstream>
#include <thread>
#include <tuple>
#include <type_traits>

#include "infer/detail/xxh3.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "src/metrics.hpp"
#include "src/number_text.hpp"
#include "src/plot.hpp"
#include "src/progress.hpp"
#include "src/rng.hpp"
#include "train/fold.hpp"

namespace fs = std::filesystem;

namespace plies {
namespace {

const char* kResults = "results.jsonl";

// Appends "key=value" to a SPEC (name or name:params).
std::string with_param(const std::string& spec, const std::string& key, const std::string& value) {
  return spec + (spec.find(':') == std::string::npos ? ":" : ",") + key + "=" + value;
}

std::string json_scalar_text(const nlohmann::json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_number_integer()) return std::to_string(v.get<long long>());
  std::ostringstream s;
  s << v.get<double>();
  return s.str();
}

// The DeepTrainOptions a sweep's "train" object may set, once for reading,
// checking and writing them: f(key, member) for each.
template <class Options, class F>
void for_each_train_key(Options& o, F&& f) {
  f("epochs", o.epochs);
  f("batch", o.batch);
  f("lr", o.lr);
  f("weight_decay", o.weight_decay);
  f("clip", o.clip);
  f("window", o.window);
  f("stride", o.stride);
  f("patience", o.patience);
  f("val_frac", o.val_frac);
  f("balanced", o.balanced);
  f("aug_offset", o.aug_offset);
  f("aug_gain", o.aug_gain);
  f("aug_noise", o.aug_noise);
  f("burn_in", o.burn_in);
}

// nlohmann's message without its "[json.exception.type_error.302] " prefix.
std::string json_error_text(const nlohmann::json::exception& e) {
  const std::string what = e.what();
  const auto end = what.find("] ");
  return end == std::string::npos ? what : what.substr(end + 2);
}

void read_train_options(const nlohmann::json& t, DeepTrainOptions& o, const std::string& where) {
  for (auto it = t.begin(); it != t.end(); ++it) {
    bool known = false;
    for_each_train_key(o, [&](const char* key, auto&) { known = known || it.key() == key; });
    if (!known) throw UsageError(where + ": unknown key train." + it.key());
  }
  for_each_train_key(o, [&](const char* key, auto& member) {
    // nlohmann casts a JSON float to int as C does: 2.5 becomes 2 silently,
    // and 1e104 is undefined behaviour (found by fuzz_sweep). Whole numbers only.
    if constexpr (std::is_same_v<std::decay_t<decltype(member)>, int>) {
      const auto it = t.find(key);
      if (it != t.end() && it->is_number() &&
          (!it->is_number_integer() || (it->is_number_unsigned() && it->template get<uint64_t>() > uint64_t(INT_MAX)) ||
           it->template get<int64_t>() < INT_MIN || it->template get<int64_t>() > INT_MAX))
        throw UsageError(where + ": train." + key + " must be a whole number, not " + it->dump());
    }
    try {
      member = t.value(key, member);
    } catch (const nlohmann::json::exception& e) {
      throw UsageError(where + ": train." + key + ": " + json_error_text(e));
    }
  });
  try {
    check_deep_train_options(o, true);
  } catch (const UsageError& e) {
    throw UsageError(where + ": " + e.what());
  }
}

// A typo in a config key must not silently run the default.
void require_known_keys(const nlohmann::json& obj, const std::set<std::string>& known, const std::string& what) {
  for (auto it = obj.begin(); it != obj.end(); ++it)
    if (!known.count(it.key())) {
      std::string list;
      for (const auto& k : known) list += (list.empty() ? "" : ", ") + k;
      throw UsageError(what + ": unknown key '" + it.key() + "' (known: " + list + ")");
    }
}

}  // namespace

// ---------------------------------------------------------------- config

SweepConfig SweepConfig::from_json(const nlohmann::json& j, const std::string& where) {
  if (!j.is_object()) throw UsageError(where + ": expected a JSON object");
  static const std::set<std::string> known = {"name", "title", "reference_note", "base", "grid", "cells",
                                              "cv", "seeds", "train", "references", "baseline",
                                              "episode_groups", "rule"};
  require_known_keys(j, known, where);
  if (j.contains("grid") && !j.contains("base")) throw UsageError(where + ": \"grid\" needs a \"base\" model SPEC");
  SweepConfig c;
  c.source = where;
  std::string at;  // the key being read, for a type error's message
  try {
    at = "name";
    c.name = j.value("name", c.name);
    c.title = j.value("title", c.name);
    c.reference_note = j.value("reference_note", "");
    at = "references";
    const auto refs = j.value("references", nlohmann::json::object());
    auto add_cell = [&](const std::string& spec, const std::string& label) {
      at = "references." + label;
      SweepCell cell{spec, label, refs.contains(label) ? refs[label].get<double>() : -1.0};
      try {
        check_model_spec(spec);
      } catch (const UsageError& e) {  // name the config, as every other config error does
        throw UsageError(where + ": cell '" + label + "': " + e.what());
      }
      // The ranking and winner.txt name cells by label: two alike would be one.
      for (const auto& other : c.cells)
        if (other.label == label)
          throw UsageError(where + ": two cells are labelled '" + label + "' (" + other.spec + " and " + spec +
                           "); give each its own label");
      c.cells.push_back(cell);
    };
    if (j.contains("base")) {
      at = "base";
      const std::string base = j["base"].get<std::string>();
      const auto grid = j.value("grid", nlohmann::json::object());
      // Cartesian product over the grid's keys.
      std::vector<std::pair<std::string, std::string>> combos = {{base, ""}};
      for (auto it = grid.begin(); it != grid.end(); ++it) {
        if (!it.value().is_array() || it.value().empty())
          throw UsageError(where + ": grid." + it.key() + " must be a non-empty list");
        std::vector<std::pair<std::string, std::string>> next;
        for (const auto& [spec, label] : combos)
          for (const auto& v : it.value()) {
            const std::string text = json_scalar_text(v);
            next.push_back({with_param(spec, it.key(), text),
                            label + (label.empty() ? "" : ",") + it.key() + "=" + text});
          }
        combos = std::move(next);
      }
      for (const auto& [spec, label] : combos) add_cell(spec, label.empty() ? spec : label);
    }
    at = "cells";
    const auto cells = j.value("cells", nlohmann::json::array());
    if (!cells.is_array()) throw UsageError(where + ": \"cells\" must be a list of SPECs or {\"spec\", \"label\"}");
    for (const auto& cell : cells) {
      at = "cells";
      if (cell.is_string()) {
        add_cell(cell.get<std::string>(), cell.get<std::string>());
        continue;
      }
      if (!cell.is_object() || !cell.contains("spec"))
        throw UsageError(where + ": a cell must be a SPEC or {\"spec\": SPEC, \"label\": NAME}, not " + cell.dump());
      require_known_keys(cell, {"spec", "label"}, where + ": a cell");
      add_cell(cell.at("spec").get<std::string>(), cell.value("label", cell.at("spec").get<std::string>()));
    }
    at = "cv";
    const auto cv = j.value("cv", nlohmann::json::object());
    require_known_keys(cv, {"scheme", "folds", "train_frac", "group_column"}, where + ": cv");
    at = "cv.scheme";
    c.split.scheme = parse_split_scheme(cv.value("scheme", "paper"));
    at = "cv.folds";
    if (cv.contains("folds")) {
      const auto& f = cv["folds"];
      if (!f.is_number_integer() || f.get<int64_t>() < 1 || f.get<int64_t>() > int64_t(kMaxFolds))
        throw UsageError(where + ": cv.folds must be a whole number in [1, " + std::to_string(kMaxFolds) + "], not " +
                         f.dump());
      c.split.folds = f.get<std::size_t>();
    }
    at = "cv.train_frac";
    c.split.train_frac = cv.value("train_frac", 0.8);
    if (!(c.split.train_frac > 0 && c.split.train_frac < 1))
      throw UsageError(where + ": cv.train_frac must be in (0, 1), not " + number_text(c.split.train_frac));
    at = "cv.group_column";
    c.group_column = cv.value("group_column", "");
    at = "seeds";
    if (j.contains("seeds")) {
      if (!j["seeds"].is_array()) throw UsageError(where + ": \"seeds\" must be a list of whole numbers >= 0");
      for (const auto& s : j["seeds"]) {
        if (!s.is_number_integer() || (!s.is_number_unsigned() && s.get<int64_t>() < 0))
          throw UsageError(where + ": seeds must be whole numbers >= 0, not " + s.dump());
      }
      c.seeds = j["seeds"].get<std::vector<uint64_t>>();
    }
    at = "baseline";
    c.baseline = j.value("baseline", "");
    at = "episode_groups";
    c.episode_groups = j.value("episode_groups", "");
    at = "rule";
    if (j.contains("rule")) {
      const std::string r = j["rule"].get<std::string>();
      if (!parse_episode_rule(r, c.rule))
        throw UsageError(where + ": rule must be one of " + kEpisodeRuleNames + ", not '" + r + "'");
    }
    at = "train";
    read_train_options(j.value("train", nlohmann::json::object()), c.train, where);
  } catch (const nlohmann::json::exception& e) {
    throw UsageError(where + ": " + at + ": " + json_error_text(e));
  }
  if (c.cells.empty()) throw UsageError(where + ": no cells (give \"base\" + \"grid\" or \"cells\")");
  if (c.seeds.empty()) throw UsageError(where + ": \"seeds\" is empty");
  if (!c.baseline.empty() &&
      std::none_of(c.cells.begin(), c.cells.end(), [&](const SweepCell& x) { return x.label == c.baseline; })) {
    std::string labels;
    for (const auto& x : c.cells) labels += (labels.empty() ? "" : ", ") + x.label;
    throw UsageError(where + ": baseline '" + c.baseline + "' is not a cell label (cells: " + labels + ")");
  }
  return c;
}

SweepConfig SweepConfig::from_file(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open sweep config");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    std::string what = e.what();
    throw UsageError(path + ": not valid JSON (" + what + ")");
  }
  return from_json(j, path);
}

SweepConfig SweepConfig::preset(const std::string& name, bool quick) {
  nlohmann::json j;
  if (name == "table3.4") {
    j = {{"name", "table3.4"},
         {"title", "Table 3.4: accuracy of each architecture (conv 4, hidden 256, 2 recurrent layers)"},
         {"reference_note", "test accuracy in the reference work"},
         {"cells", {{{"spec", "mlp:hidden=256,layers=2"}, {"label", "MLP"}},
                    {{"spec", "cnn:conv=4,hidden=256"}, {"label", "1D CNN"}},
                    {{"spec", "lstm:hidden=256,rnn=2"}, {"label", "LSTM"}},
                    {{"spec", "bilstm:hidden=256,rnn=2"}, {"label", "BiLSTM"}},
                    {{"spec", "gru:hidden=256,rnn=2"}, {"label", "GRU"}},
                    {{"spec", "cnn-lstm:conv=4,hidden=256,rnn=2"}, {"label", "CNN+LSTM"}},
                    {{"spec", "cnn-gru:conv=4,hidden=256,rnn=2"}, {"label", "CNN+GRU"}},
                    {{"spec", "knn:k=10,weights=distance"}, {"label", "kNN (reading)"}}}},
         {"references", {{"MLP", 0.24}, {"1D CNN", 0.72}, {"LSTM", 0.33}, {"BiLSTM", 0.94}, {"GRU", 0.55},
                         {"CNN+LSTM", 0.98}, {"CNN+GRU", 0.96}, {"kNN (reading)", 0.84}}}};
  } else if (name == "table3.5") {
    j = {{"name", "table3.5"},
         {"title", "Table 3.5: CNN depth with 2 LSTM layers (hidden 256)"},
         {"reference_note", "test accuracy in the reference work"},
         {"base", "cnn-lstm:hidden=256,rnn=2"},
         {"grid", {{"conv", {1, 2, 4, 8}}}},
         {"references", {{"conv=1", 0.88}, {"conv=2", 0.96}, {"conv=4", 0.96}, {"conv=8", 0.94}}}};
  } else if (name == "table3.6") {
    j = {{"name", "table3.6"},
         {"title", "Table 3.6: hidden size of the CNN and the LSTM (conv 4, 2 LSTM layers)"},
         {"reference_note", "test accuracy in the reference work"},
         {"base", "cnn-lstm:conv=4,rnn=2"},
         {"grid", {{"hidden", {128, 256, 512}}}},
         {"references", {{"hidden=128", 0.92}, {"hidden=256", 0.96}, {"hidden=512", 0.95}}}};
  } else if (name == "models") {
    // Every family once, at sizes that train in about a minute per fold on
    // one core for a few hundred episodes (hidden 64, as Table 3.4 at the
    // 2-core size), and the data-fitted window and stride.
    j = {{"name", "models"},
         {"title", "Every model family under stratified episode-grouped CV (config order; report.md ranks them)"},
         {"cells", {{{"spec", "knn:k=1"}, {"label", "kNN k=1"}},
                    {{"spec", "knn:k=10,weights=distance"}, {"label", "kNN k=10 distance"}},
                    {{"spec", "svm"}, {"label", "SVM (RBF)"}},
                    {{"spec", "logreg"}, {"label", "logistic regression"}},
                    {{"spec", "forest:trees=200"}, {"label", "random forest"}},
                    {{"spec", "mlp:hidden=64,layers=2"}, {"label", "MLP"}},
                    {{"spec", "cnn:conv=2,hidden=64"}, {"label", "1D CNN"}},
                    {{"spec", "lstm:hidden=64,rnn=2"}, {"label", "LSTM"}},
                    {{"spec", "gru:hidden=64,rnn=2"}, {"label", "GRU"}},
                    {{"spec", "bilstm:hidden=64,rnn=2"}, {"label", "BiLSTM"}},
                    {{"spec", "cnn-lstm:conv=2,hidden=64,rnn=2"}, {"label", "CNN+LSTM"}},
                    {{"spec", "cnn-gru:conv=2,hidden=64,rnn=2"}, {"label", "CNN+GRU"}}}}};
    j["cv"] = {{"scheme", "stratified-group-kfold"}, {"folds", quick ? 2 : 5}};
    j["seeds"] = std::vector<uint64_t>{0};
    j["train"] = quick ? nlohmann::json{{"epochs", 3}, {"patience", 2}} : nlohmann::json::object();
    SweepConfig c = from_json(j, "preset " + name);
    if (quick) c.name += "-quick", c.quick = true;
    return c;
  } else {
    throw UsageError("unknown preset '" + name + "' (known: table3.4, table3.5, table3.6, models)");
  }
  j["cv"] = {{"scheme", "paper"}, {"folds", quick ? 2 : 5}, {"train_frac", 0.8}};
  j["seeds"] = quick ? std::vector<uint64_t>{0} : std::vector<uint64_t>{0, 1};
  j["train"] = quick ? nlohmann::json{{"epochs", 6}, {"patience", 3}} : nlohmann::json{{"epochs", 30}};
  SweepConfig c = from_json(j, "preset " + name);
  if (quick) c.name += "-quick", c.quick = true;
  return c;
}

nlohmann::json SweepConfig::to_json() const {
  nlohmann::json cs = nlohmann::json::array(), refs = nlohmann::json::object();
  for (const auto& cell : cells) {
    cs.push_back({{"spec", cell.spec}, {"label", cell.label}});
    if (cell.reference >= 0) refs[cell.label] = cell.reference;
  }
  nlohmann::json train_json = nlohmann::json::object();
  for_each_train_key(train, [&](const char* key, const auto& member) { train_json[key] = member; });
  return {{"name", name},
          {"title", title},
          {"reference_note", reference_note},
          {"cells", cs},
          {"references", refs},
          {"cv", {{"scheme", split_scheme_name(split.scheme)}, {"folds", split.folds}, {"train_frac", split.train_frac},
                  {"group_column", group_column}}},
          {"seeds", seeds},
          {"train", train_json},
          {"baseline", baseline},
          {"episode_groups", episode_groups},
          {"rule", episode_rule_name(rule)}};
}

// ---------------------------------------------------------------- jobs

std::string SweepJob::id(const SweepConfig& c) const {
  return c.cells[cell].spec + "|seed=" + std::to_string(c.seeds[seed_index]) + "|fold=" + std::to_string(fold);
}

std::vector<SweepJob> sweep_jobs(const SweepConfig& c) {
  std::vector<SweepJob> jobs;
  for (std::size_t s = 0; s < c.seeds.size(); ++s)
    for (std::size_t f = 0; f < c.split.folds; ++f)
      for (std::size_t k = 0; k < c.cells.size(); ++k) jobs.push_back({k, s, f});
  return jobs;
}

std::vector<std::vector<Split>> sweep_splits(const Dataset& ds, const SweepConfig& c) {
  std::vector<std::vector<Split>> out;
  require_two_classes(ds);
  std::vector<int64_t> groups;
  try {
    groups = episode_groups(ds, c.group_column);
  } catch (const UsageError& e) {  // it names the CLI's option; a sweep's is a key of its config file
    std::string m = e.what();
    if (m.rfind("--group-column", 0) == 0)
      m.replace(0, 14, (c.source.empty() ? std::string("the config's") : c.source + ":") + " cv.group_column");
    throw UsageError(m);
  }
  const auto sizes = labelled_sizes(ds);
  for (const uint64_t seed : c.seeds) {
    SplitOptions so = c.split;
    so.seed = seed;
    out.push_back(dataset_splits(ds, groups, sizes, so));
  }
  return out;
}

nlohmann::json run_sweep_job(const Dataset& ds, const SweepConfig& c, const SweepJob& job,
                             const std::vector<std::vector<Split>>& splits, int threads) {
  const SweepCell& cell = c.cells[job.cell];
  const uint64_t seed = c.seeds[job.seed_index];
  nlohmann::json row = {{"job", job.id(c)},  {"cell", cell.spec}, {"label", cell.label},
                        {"seed", seed},      {"fold", job.fold}};
  try {
    DeepTrainOptions t = c.train;
    t.progress = false;
    t.group_column = c.group_column;  // early stopping grouped as the CV around it
    const FoldResult r = run_fold(ds, cell.spec, splits[job.seed_index].at(job.fold), derive_seed(seed, job.fold),
                                  threads, t, c.rule);
    const auto& cm = r.eval.reading;
    row["status"] = "ok";
    row["reading_bacc"] = cm.balanced_accuracy();
    row["episode_bacc"] = r.eval.episode.balanced_accuracy();
    row["episode_accuracy"] = r.eval.episode.accuracy();
    row["rule"] = episode_rule_name(c.rule);
    for (EpisodeRule rule : kAllEpisodeRules)
      row["episode_bacc_by_rule"][episode_rule_name(rule)] = r.eval.episode_by_rule[std::size_t(rule)].balanced_accuracy();
    row["accuracy"] = cm.accuracy();
    if (is_image_spec(cell.spec)) row["sample"] = "frame";  // reading_bacc scores camera frames here
    row["confusion"] = cm.counts;
    row["episode_confusion"] = r.eval.episode.counts;
    row["episodes"] = episode_outcomes_json(r.eval.episodes);
    row["epochs_run"] = r.epochs_run;
    row["fit_seconds"] = r.fit_seconds;
    row["predict_seconds"] = r.predict_seconds;
  } catch (const std::exception& e) {
    std::string what = e.what();
    row["status"] = "failed";
    row["error"] = what.substr(0, what.find('\n'));
  }
  return row;
}

// ---------------------------------------------------------------- results file

std::vector<nlohmann::json> read_sweep_rows(const std::string& out_dir) {
  const fs::path p = fs::path(out_dir) / kResults;
  std::vector<nlohmann::json> rows;
  std::ifstream in(p, std::ios::binary);
  if (!in) return rows;
  std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::size_t good = 0, pos = 0;
  while (pos < text.size()) {
    const std::size_t nl = text.find('\n', pos);
    if (nl == std::string::npos) break;  // a torn last line: the job reruns
    try {
      rows.push_back(nlohmann::json::parse(text.substr(pos, nl - pos)));
    } catch (const nlohmann::json::exception&) {
      throw Error(p.string() + ": line " + std::to_string(rows.size() + 1) + " is not a result row (damaged file?)");
    }
    pos = good = nl + 1;
  }
  if (good < text.size()) fs::resize_file(p, good);  // cut the torn line so appends stay line-aligned
  return rows;
}

namespace {

// A checksum of everything a job reads from the data (not the file's bytes:
// a copy or a re-write of the same recordings is the same data).
std::string dataset_fingerprint(const Dataset& ds) {
  XXH3_state_t st;
  XXH3_64bits_reset(&st);
  auto add = [&](const auto& v) {
    const uint64_t n = v.size();
    XXH3_64bits_update(&st, &n, sizeof n);
    if (n) XXH3_64bits_update(&st, v.data(), n * sizeof(v[0]));
  };
  add(ds.readings);
  add(ds.episode_offsets);
  add(ds.labels);
  add(ds.reading_labels);
  add(ds.groups);
  for (const auto* names : {&ds.classes, &ds.channels})
    for (const auto& s : *names) add(s);
  for (const auto& m : ds.episode_meta) {
    add(m.name);
    add(m.numbers);
    for (const auto& t : m.texts) add(t);
  }
  char hex[17];
  std::snprintf(hex, sizeof hex, "%016llx", static_cast<unsigned long long>(XXH3_64bits_digest(&st)));
  return hex;
}

nlohmann::json run_identity(const SweepConfig& c, const Dataset& ds, const std::string& data_path) {
  const nlohmann::json cfg = c.to_json();
  nlohmann::json j = {{"data",
                       {{"file", fs::path(data_path).filename().string()},
                        {"checksum", dataset_fingerprint(ds)},
                        {"episodes", ds.num_episodes()},
                        {"readings", ds.num_readings()}}},
                      {"cv", cfg["cv"]}};
  j["cv"]["group_column"] = grouping_name(ds, c.group_column);  // "" and "episode" group alike on data without groups
  // The training options reach deep cells only (an image cell's are in its SPEC, part of the job id).
  for (const auto& cell : c.cells)
    if (is_deep_spec(cell.spec)) j["train"] = cfg["train"];
  return j;
}

}  // namespace

void check_sweep_resume(const SweepConfig& c, const Dataset& ds, const std::string& data_path,
                        const std::string& out_dir, bool write) {
  const fs::path p = fs::path(out_dir) / "run.json";
  const nlohmann::json now = run_identity(c, ds, data_path);
  std::ifstream in(p);
  bool record = !in.is_open();
  if (!record) {
    nlohmann::json was;
    try {
      in >> was;
    } catch (const nlohmann::json::exception&) {
    }
    const auto is_object = [&](const char* k) { return !was.contains(k) || was[k].is_object(); };
    if (!was.is_object() || !was.contains("data") || !is_object("data") || !is_object("cv") || !is_object("train"))
      throw Error(p.string() + ": not a sweep's run record (a damaged sweep folder: delete it, or give another -o)");
    std::string diff;
    const auto differs = [&](const std::string& what, const nlohmann::json& a, const nlohmann::json& b) {
      if (a != b) diff += (diff.empty() ? "" : "; ") + what + " " + a.dump() + " -> " + b.dump();
    };
    if (was.value("data", nlohmann::json()).value("checksum", "") != now["data"]["checksum"]) {
      const auto& d = was.value("data", nlohmann::json::object());
      diff += "other data (" + d.value("file", std::string("?")) + ", " +
              std::to_string(d.value("episodes", 0)) + " episodes -> " + now["data"]["file"].get<std::string>() +
              ", " + std::to_string(ds.num_episodes()) + " episodes)";
    }
    for (const char* part : {"cv", "train"}) {
      if (!now.contains(part)) continue;
      if (!was.contains(part)) {  // the first deep cells of this DIR: no rows they could disagree with
        record = true;
        continue;
      }
      const nlohmann::json a = was[part], b = now[part];
      for (auto it = b.begin(); it != b.end(); ++it)
        differs(std::string(part) + "." + it.key(), a.value(it.key(), nlohmann::json()), it.value());
    }
    if (!diff.empty())
      throw UsageError(out_dir + ": its rows are of another sweep: " + diff +
                       ". Give another -o, or delete the folder to start over");
  }
  if (write && record) {
    fs::create_directories(out_dir);
    write_text_atomic(p.string(), now.dump(2) + "\n");
  }
}

void append_sweep_row(const std::string& out_dir, const nlohmann::json& row) {
  const std::string p = (fs::path(out_dir) / kResults).string();
  const std::string line = row.dump() + "\n";
  const int fd = ::open(p.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  if (fd < 0) throw Error(p + ": cannot open for appending");
  const ssize_t n = ::write(fd, line.data(), line.size());
  ::fsync(fd);
  ::close(fd);
  if (n != ssize_t(line.size())) throw Error(p + ": short write");
}

// With opt.retry_failed, the failed rows leave results.jsonl (rewritten
// whole, atomically) and `rows`, so their jobs run again; else nothing changes.
void drop_failed_rows(const SweepRunOptions& opt, std::vector<nlohmann::json>& rows) {
  if (!opt.retry_failed) return;
  const auto failed = [](const nlohmann::json& r) { return r.value("status", "") != "ok"; };
  if (std::none_of(rows.begin(), rows.end(), failed)) return;
  rows.erase(std::remove_if(rows.begin(), rows.end(), failed), rows.end());
  std::string text;
  for (const auto& r : rows) text += r.dump() + "\n";
  write_text_atomic((fs::path(opt.out_dir) / kResults).string(), text);
}

// ---------------------------------------------------------------- single process

std::vector<nlohmann::json> run_sweep(const Dataset& ds, const SweepConfig& c, const SweepRunOptions& opt) {
  // The splits first: data they refuse (one class, a missing group column,
  // too few episodes) must leave no DIR behind.
  const auto splits = sweep_splits(ds, c);
  fs::create_directories(opt.out_dir);
  check_sweep_resume(c, ds, opt.data_path, opt.out_dir, true);
  auto rows = read_sweep_rows(opt.out_dir);
  drop_failed_rows(opt, rows);
  const auto jobs = sweep_jobs(c);
  std::vector<SweepJob> todo;
  for (std::size_t i : sweep_todo(c, rows)) todo.push_back(jobs[i]);
  if (opt.max_jobs && todo.size() > opt.max_jobs) todo.resize(opt.max_jobs);
  if (opt.on_start) opt.on_start();

  const int cores = int(std::max(1u, std::thread::hardware_concurrency()));
  const int tpj = std::max(1, opt.threads_per_job);
  int workers = opt.workers > 0 ? opt.workers : std::max(1, cores / tpj);
  workers = std::max(1, std::min<int>(workers, int(todo.size())));
  set_torch_threads(tpj);

  Progress bar("sweep " + c.name, todo.size(), " jobs");
  if (!opt.progress) bar.finish();
  std::atomic<std::size_t> next{0}, running{0};
  std::mutex mu;
  auto worker = [&] {
    for (;;) {
      const std::size_t i = next.fetch_add(1);
      if (i >= todo.size()) return;
      ++running;
      nlohmann::json row = run_sweep_job(ds, c, todo[i], splits, tpj);
      row["worker"] = "local";
      --running;
      std::lock_guard lk(mu);
      append_sweep_row(opt.out_dir, row);
      rows.push_back(std::move(row));
      bar.set_suffix(std::to_string(running.load()) + " running");
      bar.advance();
    }
  };
  std::vector<std::thread> pool;
  for (int w = 1; w < workers; ++w) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
  bar.finish();
  return rows;
}

bool launched_by_mpi() {
  return std::getenv("OMPI_COMM_WORLD_SIZE") || std::getenv("PMIX_RANK") || std::getenv("PMI_RANK");
}

// ---------------------------------------------------------------- reports

namespace {

struct CellStats {
  MeanStd reading, episode;
  std::size_t ok = 0, failed = 0;
  std::string first_error;
};

// A row's cell (its "cell" spec) -> the cell's index in c.cells.
std::map<std::string, std::size_t> cell_index(const SweepConfig& c) {
  std::map<std::string, std::size_t> index;
  for (std::size_t k = 0; k < c.cells.size(); ++k) index[c.cells[k].spec] = k;
  return index;
}

// (seed, fold) -> one score of a cell's job.
using SplitScores = std::map<std::pair<uint64_t, std::size_t>, double>;

// Each cell's `key` score ("reading_bacc", "episode_bacc") on every split with an ok row.
std::vector<SplitScores> split_scores(const SweepConfig& c, const std::vector<nlohmann::json>& rows, const char* key) {
  const auto index = cell_index(c);
  std::vector<SplitScores> out(c.cells.size());
  for (const auto& r : rows) {
    const auto it = index.find(r.value("cell", ""));
    if (it == index.end() || r.value("status", "") != "ok") continue;
    out[it->second][{r["seed"].get<uint64_t>(), r["fold"].get<std::size_t>()}] = r[key].get<double>();
  }
  return out;
}

// `cell` minus `base` on the splits both have: the mean difference, its
// standard error, and on how many splits the cell was better / worse.
struct Paired {
  double mean = 0, se = 0;
  std::size_t better = 0, worse = 0, n = 0;
};
Paired paired(const SplitScores& cell, const SplitScores& base) {
  std::vector<double> d;
  Paired p;
  for (const auto& [key, v] : cell) {
    const auto b = base.find(key);
    if (b == base.end()) continue;
    d.push_back(v - b->second);
    p.better += d.back() > 1e-9;
    p.worse += d.back() < -1e-9;
  }
  p.n = d.size();
  if (d.empty()) return p;
  // Standard error: the sample sd over sqrt(n), i.e. mean_std's population sd over sqrt(n - 1).
  const MeanStd m = mean_std(d);
  p.mean = m.mean;
  p.se = d.size() > 1 ? m.std / std::sqrt(double(d.size() - 1)) : 0.0;
  return p;
}

// "mean +- se"; one split has no spread: its difference alone, not a
// +- 0.000 that reads as certainty.
std::string paired_text(const Paired& d) {
  char buf[48];
  if (d.n > 1) std::snprintf(buf, sizeof buf, "%+.3f +- %.3f", d.mean, d.se);
  else std::snprintf(buf, sizeof buf, "%+.3f", d.mean);
  return buf;
}

std::vector<CellStats> cell_stats(const SweepConfig& c, const std::vector<nlohmann::json>& rows) {
  const auto index = cell_index(c);
  std::vector<std::vector<double>> rb(c.cells.size()), eb(c.cells.size());
  std::vector<CellStats> out(c.cells.size());
  for (const auto& r : rows) {
    const auto it = index.find(r.value("cell", ""));
    if (it == index.end()) continue;
    if (r.value("status", "") == "ok") {
      rb[it->second].push_back(r["reading_bacc"].get<double>());
      eb[it->second].push_back(r["episode_bacc"].get<double>());
      ++out[it->second].ok;
    } else {
      if (!out[it->second].failed) out[it->second].first_error = r.value("error", "");
      ++out[it->second].failed;
    }
  }
  for (std::size_t k = 0; k < c.cells.size(); ++k) {
    out[k].reading = mean_std(rb[k]);
    out[k].episode = mean_std(eb[k]);
  }
  return out;
}

}  // namespace

std::string sweep_markdown(const SweepConfig& c, const std::vector<nlohmann::json>& rows, bool simulated) {
  const auto st = cell_stats(c, rows);
  std::ostringstream s;
  s << "## " << (c.title.empty() ? c.name : c.title) << "\n\n";
  if (simulated) s << "**SIMULATED DATA** (plies simulate), not the reference work's recordings.\n\n";
  s << "Episode-grouped CV: " << split_scheme_name(c.split.scheme) << ", " << c.split.folds << " folds x "
    << c.seeds.size() << " seed(s)";
  if (c.split.scheme == SplitScheme::Paper) s << ", " << c.split.train_frac << " of each class's episodes to train";
  bool any_deep = false;
  for (const auto& cell : c.cells) any_deep |= is_deep_spec(cell.spec);
  if (any_deep)
    s << "; deep cells: at most " << c.train.epochs << " epochs, window "
      << (c.train.window > 0 ? std::to_string(c.train.window) : std::string("from the episodes"));
  s << ". Balanced accuracy, mean +- std over folds and seeds.";
  for (const auto& cell : c.cells)
    if (is_image_spec(cell.spec)) {
      s << " Image cells (resnet18) score camera frames at the reading level, on the same test episodes.";
      break;
    }
  s << "\n\n";
  s << "| model | reading-level | episode-level (" << episode_rule_name(c.rule) << ") | jobs | reference" << (c.reference_note.empty() ? "" : " (" + c.reference_note + ")") << " |\n|---|---|---|---|---|\n";
  char buf[256];
  for (std::size_t k = 0; k < c.cells.size(); ++k) {
    const auto& x = st[k];
    std::string ref = c.cells[k].reference >= 0 ? std::to_string(c.cells[k].reference).substr(0, 4) : "";
    if (x.ok)
      std::snprintf(buf, sizeof buf, "| %s | %.3f +- %.3f | %.3f +- %.3f | %zu%s | %s |\n", c.cells[k].label.c_str(),
                    x.reading.mean, x.reading.std, x.episode.mean, x.episode.std, x.ok,
                    x.failed ? (" (+" + std::to_string(x.failed) + " failed)").c_str() : "", ref.c_str());
    else
      std::snprintf(buf, sizeof buf, "| %s | - | - | 0%s | %s |\n", c.cells[k].label.c_str(),
                    x.failed ? (" (" + std::to_string(x.failed) + " failed: " + x.first_error.substr(0, 80) + ")").c_str() : "",
                    ref.c_str());
    s << buf;
  }
  return s.str();
}

std::string sweep_ranking_markdown(const SweepConfig& c, const std::vector<nlohmann::json>& rows, std::size_t& winner) {
  winner = SIZE_MAX;
  const auto episode = split_scores(c, rows, "episode_bacc"), reading = split_scores(c, rows, "reading_bacc");
  const auto values = [](const SplitScores& m) {
    std::vector<double> v;
    for (const auto& [key, x] : m) v.push_back(x);
    return v;
  };
  std::vector<std::size_t> order;
  std::vector<MeanStd> ep(c.cells.size()), rd(c.cells.size());
  for (std::size_t k = 0; k < c.cells.size(); ++k) {
    if (episode[k].empty()) continue;
    ep[k] = mean_std(values(episode[k]));
    rd[k] = mean_std(values(reading[k]));
    order.push_back(k);
  }
  if (order.empty()) return "";  // no cell scored: nothing to rank, no winner
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) {
    if (ep[a].mean != ep[b].mean) return ep[a].mean > ep[b].mean;
    return rd[a].mean > rd[b].mean;
  });
  winner = order[0];
  std::ostringstream s;
  char buf[512];
  s << "\n## Ranking\n\nBy episode-level balanced accuracy (episodes decided by `" << episode_rule_name(c.rule)
    << "`; ties: reading level). Interval: 95 % Student-t over the " << (c.seeds.size() > 1 ? "(seed, fold) " : "fold ")
    << "scores; folds share training episodes, so read it as a guide. \"Minus top\": the paired difference from the top "
       "cell on the same splits, mean +- its standard error, and on how many splits it was better / worse.\n\n"
    << "| rank | model | episode-level | 95 % interval | reading-level | minus top | better / worse | splits |\n"
       "|---|---|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < order.size(); ++i) {
    const std::size_t k = order[i];
    const std::vector<double> v = values(episode[k]);
    const Interval ci = mean_interval95(v);
    std::string minus = "-", bw = "-";
    if (const Paired d = paired(episode[k], episode[winner]); i > 0 && d.n > 0) {
      minus = paired_text(d);
      bw = std::to_string(d.better) + " / " + std::to_string(d.worse);
    }
    char interval[32] = "- (one split)";
    if (v.size() > 1) std::snprintf(interval, sizeof interval, "%.3f-%.3f", std::max(0.0, ci.lo), std::min(1.0, ci.hi));
    std::snprintf(buf, sizeof buf, "| %zu | %s | %.3f | %s | %.3f | %s | %s | %zu |\n", i + 1,
                  c.cells[k].label.c_str(), ep[k].mean, interval, rd[k].mean, minus.c_str(), bw.c_str(), v.size());
    s << buf;
  }
  return s.str();
}

std::string sweep_rules_markdown(const SweepConfig& c, const std::vector<nlohmann::json>& rows) {
  const auto index = cell_index(c);
  std::vector<std::array<std::vector<double>, kEpisodeRules>> v(c.cells.size());
  for (const auto& r : rows) {
    const auto it = index.find(r.value("cell", ""));
    if (it == index.end() || r.value("status", "") != "ok" || !r.contains("episode_bacc_by_rule")) continue;
    for (EpisodeRule rule : kAllEpisodeRules)
      v[it->second][std::size_t(rule)].push_back(r["episode_bacc_by_rule"][episode_rule_name(rule)].get<double>());
  }
  std::ostringstream s;
  s << "\n### Episode decision rules\n\nEpisode-level balanced accuracy of each cell under each rule (infer/vote.hpp), "
       "mean over its jobs; the last row is the mean over cells, and how many cells each rule is best for (ties "
       "count for each).\n\n| model |";
  for (EpisodeRule rule : kAllEpisodeRules) s << " " << episode_rule_name(rule) << " |";
  s << "\n|---|";
  for (std::size_t k = 0; k < kEpisodeRules; ++k) s << "---|";
  s << "\n";
  std::array<double, kEpisodeRules> sum{};
  std::array<std::size_t, kEpisodeRules> best{};
  std::size_t cells = 0;
  char buf[64];
  for (std::size_t k = 0; k < c.cells.size(); ++k) {
    if (v[k][0].empty()) continue;
    ++cells;
    std::array<double, kEpisodeRules> m{};
    for (std::size_t r = 0; r < kEpisodeRules; ++r) m[r] = mean_std(v[k][r]).mean;
    const double top = *std::max_element(m.begin(), m.end());
    s << "| " << c.cells[k].label << " |";
    for (std::size_t r = 0; r < kEpisodeRules; ++r) {
      std::snprintf(buf, sizeof buf, " %.3f |", m[r]);
      s << buf;
      sum[r] += m[r];
      best[r] += m[r] >= top - 1e-12;
    }
    s << "\n";
  }
  if (cells == 0) return "";
  s << "| mean over " << cells << " cells (best for) |";
  for (std::size_t r = 0; r < kEpisodeRules; ++r) {
    std::snprintf(buf, sizeof buf, " %.3f (%zu) |", sum[r] / double(cells), best[r]);
    s << buf;
  }
  s << "\n";
  return s.str();
}

namespace {

// `s` as one word of a POSIX shell command: as it is when nothing in it is
// special, else in single quotes (a ' inside as '\''), so winner.txt runs
// for data at a path with spaces or quotes.
std::string shell_word(const std::string& s) {
  const bool plain = !s.empty() && std::all_of(s.begin(), s.end(), [](char ch) {
    return std::isalnum(static_cast<unsigned char>(ch)) || (ch != '\0' && std::strchr("_./-=:,+@%", ch) != nullptr);
  });
  if (plain) return s;
  std::string q = "'";
  for (char ch : s) q += ch == '\'' ? std::string("'\\''") : std::string(1, ch);
  return q + "'";
}

}  // namespace

std::vector<std::size_t> sweep_todo(const SweepConfig& c, const std::vector<nlohmann::json>& rows) {
  std::set<std::string> have;
  for (const auto& r : rows) have.insert(r.value("job", ""));
  const auto jobs = sweep_jobs(c);
  std::vector<std::size_t> todo;
  for (std::size_t i = 0; i < jobs.size(); ++i)
    if (!have.count(jobs[i].id(c))) todo.push_back(i);
  return todo;
}

std::size_t sweep_jobs_without_rows(const SweepConfig& c, const std::vector<nlohmann::json>& rows) {
  return sweep_todo(c, rows).size();
}

std::string sweep_train_command(const SweepConfig& c, std::size_t k, const std::string& data_name) {
  const SweepCell& cell = c.cells.at(k);
  // --train-frac 1: the sweep chose on its data by CV; the winner fits all of it
  // (plies train's default 0.95 would keep 5 % aside as a check).
  std::string cmd = "plies train --model " + shell_word(cell.spec) + " " + shell_word(data_name) +
                    " -o model.plies --train-frac 1";
  if (!is_deep_spec(cell.spec)) return cmd;
  // The sweep's grouping, which the deep model's early stopping was grouped by.
  if (!c.group_column.empty()) cmd += " --group-column " + shell_word(c.group_column);
  // The config's train options that differ from plies train's defaults, as flags.
  DeepTrainOptions defaults, given = c.train;
  nlohmann::json def, now;
  for_each_train_key(defaults, [&](const char* key, const auto& member) { def[key] = member; });
  for_each_train_key(given, [&](const char* key, const auto& member) { now[key] = member; });
  std::ostringstream extra;
  for (auto it = now.begin(); it != now.end(); ++it) {
    if (it.value() == def[it.key()]) continue;
    std::string flag = it.key();
    std::replace(flag.begin(), flag.end(), '_', '-');
    if (it.value().is_boolean()) extra << (it.value().get<bool>() ? "" : " --no-balance");
    else extra << " --" << flag << " " << it.value().dump();
  }
  return cmd + extra.str();
}

void check_sweep_against_data(const SweepConfig& c, const Dataset& ds) {
  // An image cell (resnet18) needs frames: said once, before any job runs.
  for (const auto& cell : c.cells)
    if (is_image_spec(cell.spec) && ds.frames.empty())
      throw Error("cell '" + cell.label + "' is an image model: the data has no camera frames (plies simulate "
                  "--camera, or import --frames)");
  if (c.episode_groups.empty() || ds.meta(c.episode_groups)) return;
  std::string names;
  for (const auto& m : ds.episode_meta) names += (names.empty() ? "" : ", ") + m.name;
  throw UsageError("episode_groups: the data has no episode column '" + c.episode_groups + "' (it has: " +
                   (names.empty() ? "none" : names) + ")");
}

std::string sweep_analysis_markdown(const SweepConfig& c, const std::vector<nlohmann::json>& rows, const Dataset& ds) {
  const auto index = cell_index(c);
  std::ostringstream s;
  char buf[512];
  if (!c.baseline.empty()) {
    std::size_t base = 0;
    while (c.cells[base].label != c.baseline) ++base;
    const auto score = split_scores(c, rows, "reading_bacc");
    s << "\n### Paired against " << c.baseline
      << "\n\nReading-level balanced accuracy minus the baseline's on the same (seed, fold): mean +- its standard "
         "error, and on how many splits the cell was better / worse.\n\n"
      << "| model | minus " << c.baseline << " | better / worse | splits |\n|---|---|---|---|\n";
    for (std::size_t k = 0; k < c.cells.size(); ++k) {
      if (k == base) continue;
      const Paired d = paired(score[k], score[base]);
      if (d.n == 0)
        std::snprintf(buf, sizeof buf, "| %s | - | - | 0 |\n", c.cells[k].label.c_str());
      else
        std::snprintf(buf, sizeof buf, "| %s | %s | %zu / %zu | %zu |\n", c.cells[k].label.c_str(),
                      paired_text(d).c_str(), d.better, d.worse, d.n);
      s << buf;
    }
  }
  // Per-episode outcomes, grouped by (class, group value).
  const MetaColumn* groups = c.episode_groups.empty() ? nullptr : ds.meta(c.episode_groups);
  struct Tally {
    std::size_t right = 0, n = 0;
    double acc = 0;
  };
  using Key = std::tuple<int32_t, double, std::string>;  // class, numeric group value, its text
  std::map<Key, std::vector<Tally>> tally;
  for (const auto& r : rows) {
    const auto it = index.find(r.value("cell", ""));
    if (it == index.end() || r.value("status", "") != "ok" || !r.contains("episodes")) continue;
    for (const auto& o : r["episodes"]) {
      const auto e = o["episode"].get<std::size_t>();
      if (e >= ds.num_episodes()) continue;
      const Key key{o["label"].get<int32_t>(), groups && groups->is_numeric ? groups->numbers[e] : 0.0,
                    groups ? groups->text(e) : ""};
      auto& t = tally[key];
      t.resize(c.cells.size());
      t[it->second].right += o["vote"] == o["label"];
      t[it->second].n += 1;
      t[it->second].acc += o["reading_accuracy"].get<double>();
    }
  }
  if (tally.empty()) return s.str();
  s << "\n### Per-episode outcomes\n\nTest episodes over all jobs: votes right / episodes, mean reading accuracy; by class"
    << (groups ? " and " + c.episode_groups : "") << ".\n\n| test episodes |";
  for (const auto& cell : c.cells) s << ' ' << cell.label << " |";
  s << "\n|---|";
  for (std::size_t k = 0; k < c.cells.size(); ++k) s << "---|";
  s << '\n';
  for (const auto& [key, t] : tally) {
    const auto label = std::size_t(std::get<0>(key));
    s << "| " << (label < ds.classes.size() ? ds.classes[label] : std::to_string(label))
      << (groups ? ", " + c.episode_groups + " " + std::get<2>(key) : "") << " |";
    for (const auto& x : t) {
      if (x.n) std::snprintf(buf, sizeof buf, " %zu/%zu, %.3f |", x.right, x.n, x.acc / double(x.n));
      else std::snprintf(buf, sizeof buf, " - |");
      s << buf;
    }
    s << '\n';
  }
  return s.str();
}

void write_sweep_report(const SweepConfig& c, const std::vector<nlohmann::json>& rows, const std::string& out_dir,
                        const std::string& data_name, bool simulated, const Dataset* ds) {
  // report.md goes first and comes back last: a report.md is never beside the
  // results.csv, bars.png or winner.txt of other rows (a killed run leaves none).
  std::error_code ec;
  fs::remove(fs::path(out_dir) / "report.md", ec);
  const auto st = cell_stats(c, rows);
  std::ostringstream csv;
  csv << "label,spec,jobs,failed,reading_bacc_mean,reading_bacc_std,episode_bacc_mean,episode_bacc_std,reference\n";
  for (std::size_t k = 0; k < c.cells.size(); ++k)
    csv << '"' << c.cells[k].label << "\",\"" << c.cells[k].spec << "\"," << st[k].ok << ',' << st[k].failed << ','
        << st[k].reading.mean << ',' << st[k].reading.std << ',' << st[k].episode.mean << ',' << st[k].episode.std
        << ',' << (c.cells[k].reference >= 0 ? std::to_string(c.cells[k].reference) : "") << "\n";
  write_text_atomic((fs::path(out_dir) / "results.csv").string(), csv.str());

  std::vector<std::string> labels;
  plot::BarGroup reading{"reading-level", {}, {}}, episode{"episode-level", {}, {}}, ref{"reference", {}, {}};
  bool any_ref = false;
  for (std::size_t k = 0; k < c.cells.size(); ++k) {
    labels.push_back(c.cells[k].label);
    reading.values.push_back(st[k].reading.mean);
    reading.errors.push_back(st[k].reading.std);
    episode.values.push_back(st[k].episode.mean);
    episode.errors.push_back(st[k].episode.std);
    ref.values.push_back(std::max(0.0, c.cells[k].reference));
    ref.errors.push_back(0);
    any_ref |= c.cells[k].reference >= 0;
  }
  std::vector<plot::BarGroup> groups = {reading, episode};
  if (any_ref) groups.push_back(ref);
  plot::write_bar_chart((fs::path(out_dir) / "bars.png").string(), labels, groups,
                        (c.title.empty() ? c.name : c.title) + (simulated ? " [SIMULATED]" : ""),
                        "balanced accuracy");
  std::size_t winner = SIZE_MAX;
  std::string ranking = sweep_ranking_markdown(c, rows, winner);
  // A sweep stopped early (--max-jobs, a kill) ranks the jobs it has, but
  // names no winner: the top of a few folds of a few cells is not the top.
  const std::size_t total = sweep_jobs(c).size(), missing = sweep_jobs_without_rows(c, rows);
  if (missing > 0) {
    fs::remove(fs::path(out_dir) / "winner.txt", ec);
    if (winner != SIZE_MAX)
      ranking = "\n**Incomplete sweep:** " + std::to_string(missing) + " of " + std::to_string(total) +
                " jobs have no row yet (rerun the same command to run them). The ranking below covers only the jobs "
                "done, and no `winner.txt` is written until every job has a row.\n" + ranking;
    winner = SIZE_MAX;
  }
  if (winner != SIZE_MAX) {
    const std::string cmd = sweep_train_command(c, winner, data_name);
    ranking += "\nThe top cell, " + c.cells[winner].label + ", trained on all of `" + data_name +
               "` (also in `winner.txt`):\n\n    " + cmd + "\n\nand its episodes decided with `--rule " +
               episode_rule_name(c.rule) + "` (plies evaluate / predict; the engine's Vote::decide).\n";
    write_text_atomic((fs::path(out_dir) / "winner.txt").string(),
                      cmd + "\n# rank 1 of the sweep " + c.name + ": " + c.cells[winner].label +
                          "; decide episodes with --rule " + episode_rule_name(c.rule) + "\n" +
                          (c.quick ? "# --quick: a smoke run's folds and epochs; rerun the sweep without --quick to "
                                   "choose the model to deploy\n"
                                 : ""));
  }
  std::string md = "# Sweep " + c.name + "\n\n- data: `" + data_name + "`\n- results: `results.jsonl` (one row per job), `results.csv`\n\n" +
                   sweep_markdown(c, rows, simulated) + ranking + sweep_rules_markdown(c, rows) +
                   (ds ? sweep_analysis_markdown(c, rows, *ds) : "") +
                   "\n![balanced accuracy per cell](bars.png)\n";
  write_text_atomic((fs::path(out_dir) / "report.md").string(), md);
}

}  // namespace plies
