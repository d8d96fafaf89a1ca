// plies reproduce [--quick] -o DIR: the main job. From nothing, in this
// process: simulate the training cloth and the two unseen cloths, Table 3.1
// (kNN cross-validation, cross-cloth), Tables 3.4-3.6 (deep ablation
// sweeps), the deployed kNN, Tables 3.2/3.3 (grasp-policy trials through the
// engine), and DIR/report.md with its figures, every table beside the
// reference work's. Everything is on SIMULATED data and says so.
//
// Output is staged in DIR/.work and moved into DIR when every step has
// succeeded (report.md last). A failed run leaves DIR/.work; the same
// command again resumes the sweeps from their results.jsonl, and so does a
// rerun on a finished DIR (same grid, same data fingerprint; --fresh: never).
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "cli/commands.hpp"
#include "datasets/simulator.hpp"
#include "infer/classical.hpp"
#include "infer/engine.hpp"
#include "models/spec.hpp"
#include "policy/experiment.hpp"
#include "policy/policies.hpp"
#include "policy/reference_tables.hpp"
#include "policy/trial_world.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/metrics.hpp"
#include "src/plot.hpp"
#include "src/rng.hpp"
#include "src/splits.hpp"
#include "train/cv.hpp"
#include "train/sweep.hpp"

namespace plies::cli {

namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr const char* kKnnSpec = "knn:k=10,weights=distance";
const std::vector<std::string> kCloths = {"gray_towel", "white_towel", "patterned_cloth"};
const std::vector<std::string> kSweepTables = {"table3.4", "table3.5", "table3.6"};

// ---------------------------------------------------------------- the reference work's figures

// Table 3.1 (REFERENCE.md; thesis Table 3.1).
constexpr double kRefBacc = 0.84, kRefBaccStd = 0.06;
const std::vector<double> kRefConfusion = {1.000, 0.000, 0.000, 0.000,  //
                                           0.000, 0.999, 0.000, 0.001,  //
                                           0.030, 0.003, 0.866, 0.100,  //
                                           0.128, 0.256, 0.138, 0.478};

// Tables 3.2 / 3.3: policy/reference_tables.hpp (10 real trials per cell).
constexpr int kRefTrials = 10;
using RefCell = policy::ReferenceCell;

// ---------------------------------------------------------------- small helpers

// Exact two-sided McNemar test (binomial on the discordant pairs).
double mcnemar_p(int b, int c) {
  const int n = b + c, m = std::min(b, c);
  if (n == 0) return 1.0;
  double tail = 0.0;
  for (int i = 0; i <= m; ++i) tail += std::exp(std::lgamma(n + 1.0) - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) -
                                                n * std::log(2.0));
  return std::min(1.0, 2.0 * tail);
}

std::string fmt(const char* f, double a) {
  char b[64];
  std::snprintf(b, sizeof b, f, a);
  return b;
}
std::string fmt2(const char* f, double a, double c) {
  char b[96];
  std::snprintf(b, sizeof b, f, a, c);
  return b;
}
std::string interval_text(int k, int n) {
  const Interval w = wilson_interval(k, n);
  char b[96];
  std::snprintf(b, sizeof b, "%d/%d (%.2f-%.2f)", k, n, w.lo, w.hi);
  return b;
}

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

std::string utc_now() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char b[32];
  std::strftime(b, sizeof b, "%Y-%m-%d %H:%M:%S UTC", &tm);
  return b;
}

void make_dirs(const fs::path& p) {
  std::error_code ec;
  fs::create_directories(p, ec);
  if (ec) throw Error(p.string() + ": cannot create folder (" + ec.message() + ")");
}

// ---------------------------------------------------------------- options, steps

struct ReproduceOptions {
  bool quick = false;
  std::string out;
  uint64_t seed = 1;
  int trials = 100;
  int threads = 0;
  bool quiet = false;
  bool fresh = false;  // ignore sweep rows of earlier runs
  bool skip_sweeps = false;  // leave Tables 3.4-3.6 out (the report says so)

  std::string command() const {
    std::string c = "plies reproduce";
    if (quick) c += " --quick";
    c += " -o " + out + " --seed " + std::to_string(seed) + " --trials " + std::to_string(trials);
    if (threads) c += " --threads " + std::to_string(threads);
    if (fresh) c += " --fresh";
    if (skip_sweeps) c += " --skip-sweeps";
    return c;
  }
};

struct StepTime {
  std::string name, what;
  double seconds = 0;
};

// Prints "[k/6] name: what (12.3 s)" and records it.
class Steps {
 public:
  void done(const std::string& name, const std::string& what, Clock::time_point t0) {
    steps_.push_back({name, what, seconds_since(t0)});
    std::printf("[%zu/6] %s: %s (%.1f s)\n", steps_.size(), name.c_str(), what.c_str(), steps_.back().seconds);
    std::fflush(stdout);
  }
  const std::vector<StepTime>& all() const { return steps_; }

 private:
  std::vector<StepTime> steps_;
};

// ---------------------------------------------------------------- sweeps

// The --quick grids: every hidden size divided by kQuickHiddenDivisor, fewer
// folds, one seed, fewer epochs. Sized so the whole --quick run stays well
// under 15 minutes on 2 cores (the sweeps take about half of it).
constexpr long long kQuickHiddenDivisor = 4;
constexpr std::size_t kQuickFolds = 3;
constexpr int kQuickEpochs = 10, kQuickPatience = 4;

std::string quick_hidden(long long ref) { return std::to_string(std::max(8LL, ref / kQuickHiddenDivisor)); }

// The grids of Tables 3.4-3.6. Full: the presets (the reference sizes:
// hidden 256, conv 4, 2 recurrent layers; 5 folds x 2 seeds, 30 epochs).
// Quick: the same cells, smaller (above). Specs are canonical
// (ModelSpec::str) so a cell shared by two tables (cnn-lstm conv 4, hidden
// 256, rnn 2) has one job id and runs once.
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

bool same_protocol(const SweepConfig& a, const SweepConfig& b) {
  const auto ja = a.to_json(), jb = b.to_json();
  return ja["cv"] == jb["cv"] && ja["seeds"] == jb["seeds"] && ja["train"] == jb["train"];
}

struct SweepOutcome {
  SweepConfig config;
  std::vector<nlohmann::json> rows;
  std::string dir_name;  // under sweeps/
  double seconds = 0;
  std::size_t resumed = 0;  // rows already there (an interrupted or earlier run of the same grid on the same data)
  std::size_t reused = 0;   // rows taken over from an earlier table
};

// FNV-1a over the training data: sweep rows are only resumed for the same data.
std::string data_fingerprint(const Dataset& ds) {
  uint64_t h = fnv1a(ds.readings.data(), ds.readings.size() * sizeof(float));
  h = fnv1a(ds.episode_offsets.data(), ds.episode_offsets.size() * sizeof(int64_t), h);
  h = fnv1a(ds.labels.data(), ds.labels.size() * sizeof(int32_t), h);
  h = fnv1a(ds.reading_labels.data(), ds.reading_labels.size() * sizeof(int32_t), h);
  char b[32];
  std::snprintf(b, sizeof b, "%016llx", static_cast<unsigned long long>(h));
  return b;
}

std::string read_small_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

// One table: resume from its folder when its config is unchanged, take over
// the rows of identical jobs already run for an earlier table, run the rest.
SweepOutcome run_table_sweep(const Dataset& gray, const std::string& table, const ReproduceOptions& o,
                             const fs::path& sweeps_dir, const std::vector<SweepOutcome>& earlier) {
  const auto t0 = Clock::now();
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
  make_dirs(dir);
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
  ro.workers = o.threads;  // 0 = one job per core
  ro.threads_per_job = 1;
  ro.progress = !o.quiet;
  out.rows = run_sweep(gray, c, ro);
  write_sweep_report(c, out.rows, dir.string(), "data/gray_towel.h5", gray.is_simulated(), &gray);
  out.seconds = seconds_since(t0);
  return out;
}

// ---------------------------------------------------------------- trials

struct TrialTable {
  int layers = 1;
  std::vector<policy::CellResult> cells;
};

std::string ref_success_text(const RefCell* rc) {
  return rc ? interval_text(rc->successes, kRefTrials) : "-";
}
std::string ref_detail_text(const RefCell* rc) {
  if (!rc) return "- | - | -";
  std::string s = rc->prediction_failures < 0 ? "-" : std::to_string(rc->prediction_failures) + "/10";
  const std::string att = rc->attempts_std < 0 ? std::string("1 (fixed)")
                                                : fmt2("%.1f +- %.1f", rc->attempts_mean, rc->attempts_std);
  return s + " | " + std::to_string(rc->grasp_failures) + "/10 | " + att;
}

// Our rows (cell_markdown_row) with the reference's cell appended, then the
// reference's rows plies cannot run (the image classifier).
std::string trial_table_markdown(const TrialTable& t, const std::vector<std::string>& methods) {
  std::ostringstream s;
  s << "| cloth | method | success (95 % Wilson) | prediction failure | grasp failure | attempts | "
       "reference success (of 10, 95 % Wilson) | ref. prediction failure | ref. grasp failure | ref. attempts |\n"
       "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : t.cells) {
    const RefCell* rc = policy::reference_cell(r.spec.cloth, r.spec.method, t.layers);
    s << policy::cell_markdown_row(r, ref_success_text(rc) + " | " + ref_detail_text(rc)) << "\n";
  }
  std::ostringstream only;
  for (const auto& rc : policy::kReferenceCells) {
    if (rc.layers != t.layers || std::find(methods.begin(), methods.end(), rc.method) != methods.end()) continue;
    only << "| " << rc.cloth << " | " << rc.method << " | " << ref_success_text(&rc) << " | " << ref_detail_text(&rc)
         << " |\n";
  }
  if (!only.str().empty())
    s << "\nReference rows plies does not run (image classifier; plies simulates no camera):\n\n"
         "| cloth | method | reference success (of 10) | prediction failure | grasp failure | attempts |\n"
         "|---|---|---|---|---|---|\n"
      << only.str();
  return s.str();
}

// Interval plot of one table: x = cloth (1, 2, 3), one colour per method, a
// vertical line from the Wilson interval's low to high end with a tick at
// the rate. `from_reference`: the reference's 10-trial cells instead of ours.
plot::Panel interval_panel(const TrialTable& t, const std::vector<std::string>& methods, bool from_reference) {
  plot::Panel p;
  p.title = from_reference ? "reference work, " + std::to_string(t.layers) + " layer" + (t.layers > 1 ? "s" : "") +
                                 " (10 real trials per cell)"
                           : "plies, " + std::to_string(t.layers) + " layer" + (t.layers > 1 ? "s" : "") + " (" +
                                 std::to_string(t.cells.empty() ? 0 : t.cells[0].spec.trials) +
                                 " SIMULATED trials per cell)";
  p.xlabel = "1 gray_towel (train)   2 white_towel   3 patterned_cloth";
  p.ylabel = "success rate, 95 % Wilson";
  const double nan = std::nan("");
  const double span = 0.6, tick = 0.03;
  for (std::size_t m = 0; m < methods.size(); ++m) {
    plot::Series s;
    s.name = methods[m];
    const double dx = methods.size() > 1 ? -span / 2 + span * double(m) / double(methods.size() - 1) : 0.0;
    bool any = false;
    for (std::size_t ci = 0; ci < kCloths.size(); ++ci) {
      int k = -1, n = 0;
      if (from_reference) {
        if (const RefCell* rc = policy::reference_cell(kCloths[ci], methods[m], t.layers)) k = rc->successes, n = kRefTrials;
      } else {
        for (const auto& r : t.cells)
          if (r.spec.cloth == kCloths[ci] && r.spec.method == methods[m]) k = r.successes, n = r.spec.trials;
      }
      if (k < 0) continue;
      any = true;
      const Interval w = wilson_interval(k, n);
      const double x = double(ci + 1) + dx, rate = double(k) / n;
      s.x.insert(s.x.end(), {x, x, nan, x - tick, x + tick, nan});
      s.y.insert(s.y.end(), {w.lo, w.hi, nan, rate, rate, nan});
    }
    if (!any) s.name += from_reference ? " (not in ref.)" : " (not in plies)";
    p.series.push_back(std::move(s));
  }
  // Lines at 0 and 1: both panels on the same scale.
  const double x0 = 1.0 - span / 2 - 0.1, x1 = double(kCloths.size()) + span / 2 + 0.1;
  p.series.push_back({"0 and 100 %", {x0, x1, nan, x0, x1}, {0.0, 0.0, nan, 1.0, 1.0}});
  return p;
}

struct Verdict {
  std::string markdown;  // plain words for the report
  nlohmann::json json;
};

// Belief-tactile against feedback-tactile, 2 layers, unseen cloths: do the
// 95 % Wilson intervals separate? (Plus the paired exact McNemar test, since
// trial i is the same stack for both methods.)
Verdict belief_verdict(const std::vector<TrialTable>& tables) {
  Verdict v;
  v.json = nlohmann::json::array();
  const TrialTable* two = nullptr;
  for (const auto& t : tables)
    if (t.layers == 2) two = &t;
  auto find = [&](const std::string& cloth, const std::string& method) -> const policy::CellResult* {
    if (!two) return nullptr;
    for (const auto& r : two->cells)
      if (r.spec.cloth == cloth && r.spec.method == method) return &r;
    return nullptr;
  };
  std::ostringstream s;
  std::vector<std::string> outside, inside;
  for (const std::string cloth : {"white_towel", "patterned_cloth"}) {
    const auto* b = find(cloth, "belief-tactile");
    const auto* f = find(cloth, "feedback-tactile");
    if (!b || !f) {
      s << "- " << cloth << ": belief-tactile or feedback-tactile was not run; no comparison.\n";
      continue;
    }
    const Interval wb = wilson_interval(b->successes, b->spec.trials), wf = wilson_interval(f->successes, f->spec.trials);
    const bool separated = wb.lo > wf.hi;
    const bool reversed = wf.lo > wb.hi;
    int disc_b = 0, disc_f = 0;
    const bool paired = b->trials.size() == f->trials.size() && !b->trials.empty();
    if (paired)
      for (std::size_t i = 0; i < b->trials.size(); ++i) {
        const bool sb = b->trials[i].outcome == policy::Outcome::Success;
        const bool sf = f->trials[i].outcome == policy::Outcome::Success;
        disc_b += sb && !sf;
        disc_f += sf && !sb;
      }
    const double p = mcnemar_p(disc_b, disc_f);
    s << "- **" << cloth << "**, 2 layers: belief-tactile " << interval_text(b->successes, b->spec.trials)
      << " vs feedback-tactile " << interval_text(f->successes, f->spec.trials) << ". ";
    if (separated)
      s << "Belief-tactile is better by a margin **outside** the 95 % intervals (its lower end " << fmt("%.2f", wb.lo)
        << " is above feedback-tactile's upper end " << fmt("%.2f", wf.hi) << ").";
    else if (reversed)
      s << "Belief-tactile is **worse**: feedback-tactile's interval lies wholly above it.";
    else if (b->successes > f->successes)
      s << "Belief-tactile succeeds more often, but the intervals **overlap** (" << fmt2("%.2f-%.2f", wb.lo, wb.hi)
        << " and " << fmt2("%.2f-%.2f", wf.lo, wf.hi) << "): not a margin outside the confidence intervals.";
    else if (b->successes == f->successes)
      s << "The two succeed equally often: **no** margin.";
    else
      s << "Belief-tactile succeeds **less** often, within the intervals.";
    if (paired)
      s << " Paired on the same " << b->trials.size() << " stacks: belief-only successes " << disc_b
        << ", feedback-only " << disc_f << ", exact McNemar p = " << fmt("%.2g", p) << ".";
    s << "\n";
    (separated ? outside : inside).push_back(cloth);
    v.json.push_back({{"cloth", cloth},
                      {"belief", {{"successes", b->successes}, {"trials", b->spec.trials}, {"ci", {wb.lo, wb.hi}}}},
                      {"feedback", {{"successes", f->successes}, {"trials", f->spec.trials}, {"ci", {wf.lo, wf.hi}}}},
                      {"intervals_separate", separated},
                      {"belief_worse_outside_intervals", reversed},
                      {"mcnemar", {{"belief_only", disc_b}, {"feedback_only", disc_f}, {"p", p}}}});
  }
  std::ostringstream head;
  head << "**Does belief-tactile beat feedback-tactile on 2-layer grasps of the unseen cloths by a margin outside "
          "the confidence intervals?** ";
  if (!outside.empty() && inside.empty())
    head << "Yes, on both unseen cloths (simulated trials).";
  else if (!outside.empty())
    head << "Only on " << outside[0] << "; on " << inside[0] << " it does not.";
  else
    head << "No: on neither unseen cloth do the 95 % Wilson intervals separate in belief-tactile's favour.";
  head << "\n\n";
  v.markdown = head.str() + s.str();
  return v;
}

// ---------------------------------------------------------------- the job

void reproduce(const ReproduceOptions& o) {
  const auto t_all = Clock::now();
  const fs::path out(o.out), work = out / ".work";
  if (fs::exists(out) && !fs::is_directory(out)) throw UsageError("-o " + o.out + ": exists and is not a folder");
  make_dirs(out);
  // Keep only the sweeps of this run's grids (resumable); everything else is redone.
  std::set<std::string> keep_sweeps;
  for (const auto& t : kSweepTables) keep_sweeps.insert(sweep_config(t, o.quick, o.seed).name);
  if (o.fresh) fs::remove_all(work);
  if (fs::exists(work)) {
    for (const auto& e : fs::directory_iterator(work))
      if (e.path().filename() != "sweeps") fs::remove_all(e.path());
    if (fs::exists(work / "sweeps"))
      for (const auto& e : fs::directory_iterator(work / "sweeps"))
        if (!keep_sweeps.count(e.path().filename().string())) fs::remove_all(e.path());
  }
  for (const char* d : {"data", "models", "figures", "table3.1", "sweeps"}) make_dirs(work / d);
  // The sweeps of a finished earlier run in DIR: resumed like an interrupted
  // one (only for the same grid and the same data; --fresh: never).
  if (!o.fresh)
    for (const auto& name : keep_sweeps)
      if (!fs::exists(work / "sweeps" / name) && fs::exists(out / "sweeps" / name / "results.jsonl"))
        fs::copy(out / "sweeps" / name, work / "sweeps" / name, fs::copy_options::recursive);

  std::printf("plies reproduce%s -> %s [SIMULATED DATA throughout; seed %llu, %d trials per cell]\n",
              o.quick ? " --quick" : "", o.out.c_str(), static_cast<unsigned long long>(o.seed), o.trials);
  std::fflush(stdout);
  Steps steps;
  nlohmann::json summary = {{"command", o.command()},
                            {"simulated", true},
                            {"quick", o.quick},
                            {"seed", o.seed},
                            {"trials_per_cell", o.trials},
                            {"started", utc_now()}};

  // 1. Data: the training cloth and the two unseen cloths at the reference scale.
  auto t0 = Clock::now();
  const SimConfig sim_cfg = load_sim_config();
  std::vector<Dataset> data;
  std::ostringstream data_md;
  data_md << "| cloth | file | episodes | readings | labelled readings | command |\n|---|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < kCloths.size(); ++i) {
    SimOptions so;
    so.cloth = kCloths[i];
    so.seed = o.seed + i;  // own noise per cloth; each file is `plies simulate --cloth C --seed S+i`
    so.threads = o.threads;
    so.progress = !o.quiet;
    so.command = "plies simulate --cloth " + so.cloth + " --seed " + std::to_string(so.seed);
    data.push_back(simulate_dataset(sim_cfg, so));
    write_dataset(data.back(), (work / "data" / (kCloths[i] + ".h5")).string());
    const auto sizes = labelled_sizes(data.back());
    std::size_t labelled = 0;
    for (auto n : sizes) labelled += n;
    data_md << "| " << kCloths[i] << " | `data/" << kCloths[i] << ".h5` | " << data.back().num_episodes() << " | "
            << data.back().num_readings() << " | " << labelled << " | `" << so.command << "` |\n";
  }
  const Dataset& gray = data[0];
  steps.done("simulate", "3 cloths, " + std::to_string(gray.num_episodes()) + " episodes each [SIMULATED]", t0);

  // 2. Table 3.1: kNN under the paper protocol.
  t0 = Clock::now();
  CvOptions cvo;
  cvo.spec = kKnnSpec;
  cvo.split.scheme = SplitScheme::Paper;
  cvo.split.folds = o.quick ? 20 : 100;
  cvo.split.train_frac = 0.8;
  cvo.split.seed = o.seed;
  cvo.threads = o.threads;
  cvo.progress = !o.quiet;
  CvResult cv = run_cv(gray, cvo);
  cv.data = "data/gray_towel.h5";
  const std::size_t K = gray.num_classes();
  write_text_atomic((work / "table3.1" / "cv.json").string(), cv_json(cv).dump(2) + "\n");
  write_text_atomic((work / "table3.1" / "cv.md").string(), cv_markdown(cv));
  plot::write_heatmap((work / "figures" / "confusion.png").string(), matrix_rows(cv.confusion, K), gray.classes,
                      gray.classes,
                      "plies kNN, mean of " + std::to_string(cv.folds.size()) + " paper splits [SIMULATED]");
  const bool ref_shape = K == 4;
  if (ref_shape)
    plot::write_heatmap((work / "figures" / "confusion_reference.png").string(), matrix_rows(kRefConfusion, 4),
                        gray.classes, gray.classes, "reference work, Table 3.1 (real ReSkin data)");
  std::ostringstream t31;
  t31 << "| | balanced accuracy (readings, mean +- std over splits) | splits |\n|---|---|---|\n"
      << "| plies kNN [SIMULATED] | " << fmt2("%.3f +- %.3f", cv.balanced_accuracy.mean, cv.balanced_accuracy.std)
      << " | " << cv.folds.size() << " |\n"
      << "| reference work | " << fmt2("%.2f +- %.2f", kRefBacc, kRefBaccStd) << " | 100 |\n\n"
      << "plies (average normalised confusion matrix, readings, SIMULATED):\n\n"
      << confusion_markdown(cv.confusion, gray.classes) << "\nReference work (Table 3.1):\n\n"
      << (ref_shape ? confusion_markdown(kRefConfusion, gray.classes) : std::string("(class count differs)\n"));
  std::printf("\n## Table 3.1: %s, paper protocol, %zu splits [SIMULATED]\n\n%s\n", kKnnSpec, cv.folds.size(),
              t31.str().c_str());
  summary["table3.1"] = {{"balanced_accuracy", {cv.balanced_accuracy.mean, cv.balanced_accuracy.std}},
                         {"episode_balanced_accuracy", {cv.episode_balanced_accuracy.mean, cv.episode_balanced_accuracy.std}},
                         {"splits", cv.folds.size()},
                         {"confusion", cv.confusion},
                         {"reference", {{"balanced_accuracy", {kRefBacc, kRefBaccStd}}, {"confusion", kRefConfusion}}}};
  steps.done("table3.1", "kNN, " + std::to_string(cv.folds.size()) + " paper splits, balanced accuracy " +
                             fmt2("%.3f +- %.3f", cv.balanced_accuracy.mean, cv.balanced_accuracy.std),
             t0);

  // 3. Tables 3.4-3.6: the deep ablation sweeps.
  t0 = Clock::now();
  std::vector<SweepOutcome> sweeps;
  for (const auto& table : o.skip_sweeps ? std::vector<std::string>{} : kSweepTables) {
    sweeps.push_back(run_table_sweep(gray, table, o, work / "sweeps", sweeps));
    const auto& sw = sweeps.back();
    std::printf("\n%s\n(%zu jobs: %zu resumed from an earlier run, %zu taken over from an earlier table; %.1f s)\n",
                sweep_markdown(sw.config, sw.rows, gray.is_simulated()).c_str(), sw.rows.size(), sw.resumed,
                sw.reused, sw.seconds);
    std::fflush(stdout);
  }
  {
    std::size_t jobs = 0, failed = 0;
    nlohmann::json js = nlohmann::json::object();
    for (const auto& sw : sweeps) {
      jobs += sw.rows.size();
      for (const auto& r : sw.rows) failed += r.value("status", "") != "ok";
      js[sw.dir_name] = {{"config", sw.config.to_json()}, {"seconds", sw.seconds}, {"jobs", sw.rows.size()}};
    }
    summary["sweeps"] = js;
    steps.done("sweeps",
               o.skip_sweeps ? std::string("skipped (--skip-sweeps)")
                             : "Tables 3.4-3.6, " + std::to_string(jobs) + " jobs (" + std::to_string(failed) + " failed)",
               t0);
  }

  // 4. The deployed kNN: 95 % of the gray episodes (paper-scheme split), saved, loaded as an engine model.
  t0 = Clock::now();
  const Split deploy_split = train_split(gray, labelled_sizes(gray), 0.95, o.seed);
  const ClassicalModel knn = fit_classical_model(gray, deploy_split.train, kKnnSpec, o.seed, o.threads > 0 ? o.threads : 1);
  const std::string model_path = (work / "models" / "knn.plies").string();
  save_classical_model(knn, model_path);
  const std::shared_ptr<const EngineModel> engine_model = EngineModel::load(model_path);
  if (engine_model->classes != gray.classes)
    throw Error(model_path + ": the engine read other classes than were trained");
  // Cross-cloth: the deployed kNN on the held-out gray episodes and on every episode of the unseen cloths.
  std::ostringstream xc;
  xc << "| data | episodes | balanced accuracy (readings) | balanced accuracy (episodes, " << episode_rule_name(kDefaultEpisodeRule)
     << "; mode) |\n"
        "|---|---|---|---|\n";
  nlohmann::json xcj = nlohmann::json::array();
  std::vector<std::vector<double>> unseen_confusions;
  for (std::size_t i = 0; i < data.size(); ++i) {
    std::vector<std::size_t> eps;
    if (i == 0) {
      eps = deploy_split.test;
    } else {
      check_model_matches(knn, data[i], model_path, "data/" + kCloths[i] + ".h5");
      const auto sizes = labelled_sizes(data[i]);
      for (std::size_t e = 0; e < data[i].num_episodes(); ++e)
        if (sizes[e]) eps.push_back(e);
    }
    const Evaluation ev = evaluate_classical(knn, data[i], eps);
    const std::string name = i == 0 ? "gray_towel, held-out 5 % (training cloth)" : kCloths[i] + " (unseen, all)";
    xc << "| " << name << " | " << eps.size() << " | " << fmt("%.3f", ev.reading.balanced_accuracy()) << " | "
       << fmt("%.3f", ev.episode.balanced_accuracy()) << "; "
       << fmt("%.3f", ev.episode_by_rule[std::size_t(EpisodeRule::Mode)].balanced_accuracy()) << " |\n";
    xcj.push_back({{"data", kCloths[i]},
                   {"episodes", eps.size()},
                   {"reading_balanced_accuracy", ev.reading.balanced_accuracy()},
                   {"episode_balanced_accuracy", ev.episode.balanced_accuracy()},
                   {"confusion", ev.reading.normalised()}});
    if (i > 0) {
      plot::write_heatmap((work / "figures" / ("confusion_" + kCloths[i] + ".png")).string(),
                          matrix_rows(ev.reading.normalised(), K), gray.classes, gray.classes,
                          "deployed kNN (gray_towel) on " + kCloths[i] + " [SIMULATED]");
      unseen_confusions.push_back(ev.reading.normalised());
    }
  }
  summary["cross_cloth"] = xcj;
  summary["deployed_model"] = {{"path", "models/knn.plies"},
                               {"spec", knn.spec},
                               {"train_episodes", deploy_split.train.size()},
                               {"held_out_episodes", deploy_split.test.size()}};
  std::printf("\n## Cross-cloth: the deployed kNN (95 %% of gray_towel's episodes) [SIMULATED]\n\n%s\n",
              xc.str().c_str());
  steps.done("deploy", "kNN on " + std::to_string(deploy_split.train.size()) + " of " +
                           std::to_string(gray.num_episodes()) + " gray episodes, models/knn.plies, engine kind " +
                           engine_model->kind,
             t0);

  // 5. Tables 3.2 / 3.3: every method x cloth x layers through the engine.
  t0 = Clock::now();
  const policy::TrialWorldParams wp;
  const policy::PolicyParams pp = policy::policy_params_for(sim_cfg, wp);
  const std::vector<std::string> methods = policy::policy_names();
  std::vector<TrialTable> tables;
  nlohmann::json cells_json = nlohmann::json::array();
  for (const int layers : {1, 2}) {
    TrialTable t;
    t.layers = layers;
    for (const auto& cloth : kCloths)
      for (const auto& method : methods) {
        policy::CellSpec spec;
        spec.method = method;
        spec.cloth = cloth;
        spec.layers = layers;
        spec.trials = o.trials;
        spec.seed = o.seed;
        spec.threads = o.threads;
        spec.progress = !o.quiet;
        policy::CellResult r = policy::run_cell(spec, engine_model, sim_cfg, wp, pp);
        std::printf("  %d layer%s, %-15s %-17s %s (%.1f s)\n", layers, layers > 1 ? "s" : " ", cloth.c_str(),
                    method.c_str(), interval_text(r.successes, r.spec.trials).c_str(), r.wall_s);
        std::fflush(stdout);
        try {
          cells_json.push_back(nlohmann::json::parse(policy::cell_json(r, true)));
        } catch (const nlohmann::json::exception& e) {
          throw Error(std::string("policy::cell_json gave invalid JSON: ") + e.what());
        }
        t.cells.push_back(std::move(r));
      }
    std::printf("\n## Table 3.%d: grasping %d layer%s, %d trials per cell [SIMULATED]\n\n%s\n", layers + 1, layers,
                layers > 1 ? "s" : "", o.trials, trial_table_markdown(t, methods).c_str());
    std::fflush(stdout);
    tables.push_back(std::move(t));
  }
  {
    nlohmann::json tj = {{"command", o.command()},
                         {"simulated", true},
                         {"seed", o.seed},
                         {"trials_per_cell", o.trials},
                         {"model", "models/knn.plies"},
                         {"methods", methods},
                         {"cloths", kCloths},
                         {"cells", cells_json}};
    write_text_atomic((work / "trials.json").string(), tj.dump(1) + "\n");
  }
  const Verdict verdict = belief_verdict(tables);
  std::printf("%s\n", verdict.markdown.c_str());
  summary["belief_vs_feedback_2_layers_unseen"] = verdict.json;
  {
    nlohmann::json tj = nlohmann::json::array();
    for (const auto& t : tables)
      for (const auto& r : t.cells) {
        const Interval w = wilson_interval(r.successes, r.spec.trials);
        tj.push_back({{"cloth", r.spec.cloth},
                      {"method", r.spec.method},
                      {"layers", t.layers},
                      {"successes", r.successes},
                      {"trials", r.spec.trials},
                      {"wilson95", {w.lo, w.hi}}});
      }
    summary["trials"] = tj;
  }
  steps.done("trials", std::to_string(tables[0].cells.size() + tables[1].cells.size()) + " cells x " +
                           std::to_string(o.trials) + " trials",
             t0);

  // 6. Figures and the report.
  t0 = Clock::now();
  std::vector<std::string> plot_methods = methods;
  for (const auto& rc : policy::kReferenceCells)
    if (std::find(plot_methods.begin(), plot_methods.end(), rc.method) == plot_methods.end())
      plot_methods.push_back(rc.method);
  for (const auto& t : tables) {
    const std::string f = "success_" + std::to_string(t.layers) + "layer.png";
    plot::write_line_plots((work / "figures" / f).string(),
                           {interval_panel(t, plot_methods, false), interval_panel(t, plot_methods, true)}, 2, 820,
                           380);
  }
  for (const auto& sw : sweeps) {
    // The sweep library draws bars.png (ours with error bars beside the reference's bars).
    const fs::path bars = work / "sweeps" / sw.dir_name / "bars.png";
    if (fs::exists(bars)) fs::copy_file(bars, work / "figures" / ("ablation_" + sw.dir_name + ".png"),
                                        fs::copy_options::overwrite_existing);
  }

  std::ostringstream md;
  md << "# plies reproduce: every table of the reference work, on SIMULATED data\n\n"
     << "> **Everything here is on SIMULATED data** (the plies physics simulator, docs/simulator.md), not the "
        "reference work's ReSkin recordings or robot. The reference columns are the reference work's real-robot "
        "figures, for orientation: data, sizes and splits differ.\n\n"
     << "- command: `" << o.command() << "`\n"
     << "- seed: " << o.seed << "; trials per policy cell: " << o.trials << "; mode: "
     << (o.quick ? "--quick (small sweeps, 20 CV splits)" : "full (reference sizes, 100 CV splits)") << "\n"
     << "- started " << summary["started"].get<std::string>() << " on " << std::thread::hardware_concurrency()
     << " cores\n\n"
     << "## Wall time per step\n\n| step | what | wall time (s) |\n|---|---|---|\n";
  for (const auto& s : steps.all()) md << "| " << s.name << " | " << s.what << " | " << fmt("%.1f", s.seconds) << " |\n";
  md << "| report | figures and this file | (see total) |\n"
     << "| total | | " << fmt("%.1f", seconds_since(t_all)) << " |\n\n";

  md << "## Data [SIMULATED]\n\n" << data_md.str() << "\n";

  md << "## Table 3.1: the kNN classifier (" << kKnnSpec << ")\n\n"
     << "Paper protocol: " << cv.folds.size()
     << " random episode splits, 80 % of each class's episodes to train, scaler fitted on the training split; "
        "reading level (details: `table3.1/cv.md`).\n\n"
     << t31.str() << "\n"
     << "| plies [SIMULATED] | reference work |\n|---|---|\n| ![plies confusion](figures/confusion.png) | "
     << (ref_shape ? "![reference confusion](figures/confusion_reference.png)" : "-") << " |\n\n"
     << "### Cross-cloth: the deployed kNN on unseen cloths [SIMULATED]\n\n"
     << "Trained on " << deploy_split.train.size() << " of " << gray.num_episodes()
     << " gray_towel episodes (95 %, paper-scheme split), evaluated on the held-out gray episodes and on every "
        "episode of the unseen cloths. The reference work reports no offline figure for this; its robot trials "
        "(Tables 3.2 / 3.3) are the cross-cloth test there.\n\n"
     << xc.str() << "\n| white_towel | patterned_cloth |\n|---|---|\n"
     << "| ![white](figures/confusion_white_towel.png) | ![patterned](figures/confusion_patterned_cloth.png) |\n\n";

  md << "## Tables 3.4-3.6: deep classifiers (episode-grouped CV on gray_towel)\n\n";
  if (o.skip_sweeps)
    md << "**Skipped** (`--skip-sweeps`): run `plies reproduce` without it, or `plies sweep --preset table3.4` "
          "(docs/sweeps.md).\n\n";
  else if (o.quick)
    md << "**--quick sizes**: every hidden size is the reference's divided by " << kQuickHiddenDivisor
       << " (hidden " << quick_hidden(256) << " for 256; Table 3.6 " << quick_hidden(128) << "/" << quick_hidden(256)
       << "/" << quick_hidden(512) << " for 128/256/512), " << sweeps[0].config.split.folds << " folds, "
       << sweeps[0].config.seeds.size() << " seed, at most " << sweeps[0].config.train.epochs
       << " epochs. These are small runs: a test fold holds 2 to 4 episodes per class, so differences under "
          "about 0.15 mean nothing.\n\n";
  if (!o.skip_sweeps)
    md << "Our columns: balanced accuracy, mean +- std over folds and seeds. The reference column is the reference "
        "work's test accuracy at its own sizes and split (real data). A cell shared by two tables (same SPEC, "
        "same splits) is run once and its rows taken over.\n\n";
  for (const auto& sw : sweeps) {
    std::string t = sweep_markdown(sw.config, sw.rows, gray.is_simulated());
    if (t.rfind("## ", 0) == 0) t = "#" + t;  // one level below this section
    md << t << "\n![" << sw.dir_name << " bars: ours (SIMULATED) beside the reference](figures/ablation_"
       << sw.dir_name << ".png)\n\nRaw rows: `sweeps/" << sw.dir_name << "/results.jsonl`; " << fmt("%.1f", sw.seconds)
       << " s";
    if (sw.resumed) md << "; " << sw.resumed << " of " << sw.rows.size() << " jobs resumed from an earlier run";
    md << ".\n\n";
  }

  md << "## Tables 3.2 / 3.3: grasp policies [SIMULATED trial world]\n\n"
     << "Every method of plies (" << methods.size() << ") on every cloth, " << o.trials
     << " simulated trials per cell, through the engine with the deployed kNN (`models/knn.plies`), the vote's "
        "mode over the hold's predictions, at most T = 10 attempts. Trials are paired: trial i is the same stack "
        "for every method. Success with its 95 % Wilson interval; the reference work ran 10 real trials per cell, "
        "so its intervals are wide. Per-trial outcomes: `trials.json`.\n\n";
  for (const auto& t : tables) {
    md << "### Table 3." << t.layers + 1 << ": " << t.layers << " layer" << (t.layers > 1 ? "s" : "") << "\n\n"
       << trial_table_markdown(t, methods) << "\n![success rates, " << t.layers
       << " layer(s): plies SIMULATED (left) beside the reference work (right)](figures/success_" << t.layers
       << "layer.png)\n\n";
  }
  md << "## Belief-tactile against feedback-tactile\n\n" << verdict.markdown << "\n"
     << "Interval separation is a conservative test; the paired McNemar test uses that both methods met the same "
        "stacks. All of this is the simulated trial world (docs/policy.md): it says how the policies compare "
        "under the simulator's assumptions, not on a robot.\n\n"
     << "## Files\n\n"
     << "- `data/*.h5`: the simulated datasets; `models/knn.plies`: the deployed kNN (engine file)\n"
     << "- `table3.1/cv.json`, `table3.1/cv.md`: the full cross-validation result\n"
     << "- `sweeps/*/`: results.jsonl, results.csv, report.md, bars.png, config.json per table\n"
     << "- `trials.json`: every policy cell with per-trial outcomes; `summary.json`: the headline numbers\n"
     << "- `figures/*.png`\n";

  steps.done("report", "figures and report.md", t0);
  summary["steps"] = nlohmann::json::array();
  for (const auto& s : steps.all()) summary["steps"].push_back({{"step", s.name}, {"what", s.what}, {"seconds", s.seconds}});
  summary["total_seconds"] = seconds_since(t_all);
  write_text_atomic((work / "summary.json").string(), summary.dump(2) + "\n");
  write_text_atomic((work / "report.md").string(), md.str());

  // Publish: replace this run's entries in DIR, report.md last. The old
  // report.md goes first: a report.md is never beside entries of another run
  // (a run killed while publishing leaves none; the same command again
  // publishes a whole run).
  {
    std::error_code ec;
    fs::remove(out / "report.md", ec);
    if (ec) throw Error((out / "report.md").string() + ": cannot remove the earlier run's report (" + ec.message() + ")");
  }
  std::vector<fs::path> entries;
  for (const auto& e : fs::directory_iterator(work))
    if (e.path().filename() != "report.md") entries.push_back(e.path());
  entries.push_back(work / "report.md");
  for (const auto& p : entries) {
    const fs::path target = out / p.filename();
    std::error_code ec;
    fs::remove_all(target, ec);
    fs::rename(p, target, ec);
    if (ec) throw Error(target.string() + ": cannot move the result into place (" + ec.message() + ")");
  }
  fs::remove_all(work);
  std::printf("\nreport: %s [SIMULATED DATA], total %.1f s\n", (out / "report.md").c_str(), seconds_since(t_all));
}

}  // namespace

void add_reproduce(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "reproduce",
      "The main job: reproduce every table of the reference work from nothing, in this process, on SIMULATED data.\n"
      "  1. simulate gray_towel (training) and the unseen white_towel and patterned_cloth -> DIR/data/*.h5\n"
      "  2. Table 3.1: kNN (knn:k=10,weights=distance) under the paper protocol (100 splits; --quick 20), and\n"
      "     the deployed kNN on the unseen cloths (cross-cloth)\n"
      "  3. Tables 3.4-3.6: the deep ablation sweeps (reference sizes; --quick: hidden / 4, 3 folds, 10 epochs)\n"
      "  4. the deployed kNN: 95 % of the gray episodes -> DIR/models/knn.plies, loaded by the engine\n"
      "  5. Tables 3.2 / 3.3: every grasp policy x cloth x 1 / 2 layers, --trials each -> DIR/trials.json\n"
      "  6. DIR/report.md with figures, every table beside the reference work's figures\n"
      "Output is staged in DIR/.work and moved into DIR at the end (report.md last). The sweeps resume: the same\n"
      "command after a failure, or again on a finished DIR, reruns only sweep jobs that have no row for the same\n"
      "grid and data (--fresh: all). --quick takes about 4 minutes on 2 idle cores; the full run takes many hours\n"
      "(the reference-size sweeps; `mpirun ... plies sweep --preset` spreads those over machines).\n"
      "Examples:\n"
      "  plies reproduce --quick -o out/repro\n"
      "  plies reproduce -o out/repro_full --seed 1 --trials 100\n"
      "  plies reproduce --quick -o /tmp/r --trials 20 --threads 2");
  auto o = std::make_shared<ReproduceOptions>();
  sub->add_flag("--quick", o->quick, "Small sweeps and 20 CV splits (the policy trials keep --trials)");
  sub->add_option("-o,--output", o->out, "Output folder (created; this run's entries in it are replaced)")->check(non_empty_path())->required();
  sub->add_option("--seed", o->seed, "Seed of everything: data (cloth i: seed + i), splits, models, trials")
      ->capture_default_str()->check(whole_number(0));
  sub->add_option("--trials", o->trials, "Trials per policy cell (method x cloth x layers)")->capture_default_str();
  sub->add_option("--threads", o->threads, "Worker threads (0 = all cores)")->capture_default_str();
  sub->add_flag("-q,--quiet", o->quiet, "No progress bars");
  sub->add_flag("--skip-sweeps", o->skip_sweeps,
                "Leave out Tables 3.4-3.6 (the deep sweeps, most of the time); the report says they were skipped");
  sub->add_flag("--fresh", o->fresh,
                "Rerun every sweep job (default: jobs of an earlier or interrupted run with the same grid and data are "
                "kept)");
  sub->callback([o] {
    if (o->trials < 1) throw UsageError("--trials must be at least 1, got " + std::to_string(o->trials));
    if (o->trials > 1'000'000) throw UsageError("--trials: at most 1000000");
    if (o->threads < 0) throw UsageError("--threads must be >= 0, got " + std::to_string(o->threads));
    if (o->out.empty()) throw UsageError("-o: empty folder name");
    try {
      reproduce(*o);
    } catch (const UsageError&) {
      throw;
    } catch (const std::exception& e) {
      throw Error(std::string(e.what()) + " (partial work kept in " + (fs::path(o->out) / ".work").string() +
                  "; the same command again resumes the sweeps)");
    }
  });
}

}  // namespace plies::cli
