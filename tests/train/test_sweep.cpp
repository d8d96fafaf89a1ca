// Sweeps: config expansion, resume after a stop (only missing jobs run),
// a torn last row from a kill, and failed jobs recorded without stopping.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <set>

#include "src/error.hpp"
#include "src/rng.hpp"
#include "train/sweep.hpp"

namespace fs = std::filesystem;
using namespace plies;

namespace {

Dataset blobs() {
  Dataset ds;
  ds.classes = {"a", "b", "c"};
  ds.channels = {"x", "y", "z"};
  ds.rate_hz = 100;
  ds.source = "test blobs";
  Rng rng(5);
  std::vector<float> rows(30 * 3);
  for (int e = 0; e < 18; ++e) {
    for (auto& v : rows) v = float(rng.normal(e % 3, 0.8));
    ds.add_episode(rows.data(), 30, e % 3);
  }
  return ds;
}

fs::path fresh(const std::string& name) {
  auto d = fs::temp_directory_path() / ("plies_sweep_" + std::to_string(::getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

SweepConfig four_cells() {
  return SweepConfig::from_json(
      {{"name", "t"}, {"base", "knn:weights=distance"}, {"grid", {{"k", {1, 3, 5, 7}}}},
       {"cv", {{"scheme", "paper"}, {"folds", 3}, {"train_frac", 0.8}}}, {"seeds", {0}}},
      "test");
}

std::multiset<std::string> job_ids(const std::vector<nlohmann::json>& rows) {
  std::multiset<std::string> s;
  for (const auto& r : rows) s.insert(r["job"].get<std::string>());
  return s;
}

}  // namespace

TEST(SweepConfig, GridExpandsAndStrictKeys) {
  const auto c = four_cells();
  ASSERT_EQ(c.cells.size(), 4u);
  EXPECT_EQ(c.cells[2].spec, "knn:weights=distance,k=5");
  EXPECT_EQ(c.cells[2].label, "k=5");
  EXPECT_EQ(sweep_jobs(c).size(), 12u);
  EXPECT_THROW(SweepConfig::from_json({{"base", "knn"}, {"grdi", {{"k", {1}}}}}, "x"), UsageError);
  EXPECT_THROW(SweepConfig::from_json({{"cells", {"knn:q=1"}}}, "x"), UsageError);
  EXPECT_THROW(SweepConfig::from_json({{"cells", {"knn"}}, {"train", {{"epoch", 3}}}}, "x"), UsageError);
  // Typos one level down are errors too, naming the key: none runs a default.
  const auto message = [](const nlohmann::json& j) {
    try {
      SweepConfig::from_json(j, "x");
    } catch (const UsageError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message({{"cells", {"knn"}}, {"cv", {{"foldz", 7}}}}).find("x: cv: unknown key 'foldz'"), std::string::npos);
  EXPECT_NE(message({{"cells", {{{"spec", "knn"}, {"lable", "K"}}}}}).find("a cell: unknown key 'lable'"),
            std::string::npos);
  EXPECT_NE(message({{"cells", {"knn"}}, {"grid", {{"k", {1}}}}}).find("\"grid\" needs a \"base\""), std::string::npos);
  // Values are checked when the config is read, naming the key, before any job runs.
  EXPECT_EQ(message({{"cells", {"knn"}}, {"train", {{"stride", -1}}}}), "x: train.stride must be at least 1 (or 0: from the episodes' lengths), not -1");
  EXPECT_EQ(message({{"cells", {"knn"}}, {"train", {{"balanced", "yes"}}}}),
            "x: train.balanced: type must be boolean, but is string");
  EXPECT_NE(message({{"cells", {"knn"}}, {"cv", {{"folds", -2}}}}).find("x: cv.folds must be a whole number in [1, 100000]"),
            std::string::npos);
  EXPECT_NE(message({{"cells", {"knn"}}, {"cv", {{"train_frac", 2}}}}).find("x: cv.train_frac must be in (0, 1)"),
            std::string::npos);
  EXPECT_NE(message({{"cells", {"knn"}}, {"seeds", {-1}}}).find("seeds must be whole numbers >= 0, not -1"),
            std::string::npos);
  // Found by fuzz_sweep (issue 20): a float where a whole number belongs was
  // truncated (2.5 epochs ran 2) or, out of int's range, undefined behaviour.
  EXPECT_EQ(message({{"cells", {"knn"}}, {"train", {{"window", 1.2777e104}}}}),
            "x: train.window must be a whole number, not 1.2777e+104");
  EXPECT_EQ(message({{"cells", {"knn"}}, {"train", {{"epochs", 2.5}}}}), "x: train.epochs must be a whole number, not 2.5");
  EXPECT_EQ(message({{"cells", {"knn"}}, {"train", {{"batch", 4294967296}}}}),
            "x: train.batch must be a whole number, not 4294967296");
  EXPECT_NE(message({{"cells", "knn"}}).find("\"cells\" must be a list"), std::string::npos);
  EXPECT_NE(message({{"cells", {{{"label", "x"}}}}}).find("a cell must be a SPEC or"), std::string::npos);
  const auto p = SweepConfig::preset("table3.5", true);
  ASSERT_EQ(p.cells.size(), 4u);
  EXPECT_EQ(p.cells[3].label, "conv=8");
  EXPECT_DOUBLE_EQ(p.cells[3].reference, 0.94);
  EXPECT_THROW(SweepConfig::preset("table9", false), UsageError);
}

TEST(Sweep, StopThenRerunRunsOnlyTheMissingJobs) {
  const Dataset ds = blobs();
  const auto dir = fresh("resume");
  SweepRunOptions o;
  o.out_dir = dir.string();
  o.progress = false;
  o.max_jobs = 5;  // the "kill": stop after 5 of 12 jobs
  const auto first = run_sweep(ds, four_cells(), o);
  ASSERT_EQ(first.size(), 5u);
  o.max_jobs = 0;
  const auto all = run_sweep(ds, four_cells(), o);
  EXPECT_EQ(all.size(), 12u);
  const auto ids = job_ids(read_sweep_rows(dir.string()));
  EXPECT_EQ(ids.size(), 12u);
  EXPECT_EQ(std::set<std::string>(ids.begin(), ids.end()).size(), 12u) << "a job ran twice";
  // A third run has nothing to do.
  EXPECT_EQ(run_sweep(ds, four_cells(), o).size(), 12u);
  EXPECT_EQ(read_sweep_rows(dir.string()).size(), 12u);
}

TEST(Sweep, TornLastRowIsCutAndItsJobReruns) {
  const Dataset ds = blobs();
  const auto dir = fresh("torn");
  SweepRunOptions o;
  o.out_dir = dir.string();
  o.progress = false;
  o.max_jobs = 3;
  run_sweep(ds, four_cells(), o);
  std::ofstream(dir / "results.jsonl", std::ios::app) << "{\"job\": \"knn:weights=distance,k=7|se";  // killed mid-write
  EXPECT_EQ(read_sweep_rows(dir.string()).size(), 3u);
  o.max_jobs = 0;
  run_sweep(ds, four_cells(), o);
  EXPECT_EQ(job_ids(read_sweep_rows(dir.string())).size(), 12u);
}

TEST(Sweep, FailedJobIsRecordedAndTheSweepGoesOn) {
  const Dataset ds = blobs();
  const auto dir = fresh("failed");
  auto c = SweepConfig::from_json({{"cells", {"knn:k=3", "knn:k=100000"}},
                                   {"cv", {{"scheme", "paper"}, {"folds", 2}}}},
                                  "test");
  SweepRunOptions o;
  o.out_dir = dir.string();
  o.progress = false;
  const auto rows = run_sweep(ds, c, o);
  ASSERT_EQ(rows.size(), 4u);
  int ok = 0, failed = 0;
  for (const auto& r : rows) {
    if (r["status"] == "ok") ++ok;
    else {
      ++failed;
      EXPECT_NE(r["error"].get<std::string>().find("k"), std::string::npos) << r.dump();
    }
  }
  EXPECT_EQ(ok, 2);
  EXPECT_EQ(failed, 2);
  write_sweep_report(c, rows, dir.string(), "blobs", false);
  EXPECT_TRUE(fs::exists(dir / "report.md"));
  EXPECT_TRUE(fs::exists(dir / "bars.png"));
  EXPECT_TRUE(fs::exists(dir / "results.csv"));
  // A rerun leaves a failed job as it is; --retry-failed runs it again in
  // place of its row (here it fails again, as a deterministic failure does).
  EXPECT_EQ(run_sweep(ds, c, o).size(), 4u);
  EXPECT_EQ(read_sweep_rows(dir.string()).size(), 4u);
  o.retry_failed = true;
  o.max_jobs = 1;
  const auto again = run_sweep(ds, c, o);
  ASSERT_EQ(again.size(), 3u);  // the 2 ok rows, and the one failed job retried so far
  EXPECT_EQ(read_sweep_rows(dir.string()).size(), 3u);
  EXPECT_EQ(sweep_jobs_without_rows(c, again), 1u);  // the other failed job: no row until it is rerun
}

TEST(Sweep, SameRowsForAnyWorkerCount) {
  const Dataset ds = blobs();
  auto run = [&](int workers, const std::string& name) {
    SweepRunOptions o;
    o.out_dir = fresh(name).string();
    o.progress = false;
    o.workers = workers;
    auto rows = run_sweep(ds, four_cells(), o);
    std::map<std::string, double> by;
    for (const auto& r : rows) by[r["job"]] = r["reading_bacc"].get<double>();
    return by;
  };
  EXPECT_EQ(run(1, "w1"), run(3, "w3"));
}

TEST(SweepReport, PairsAgainstTheBaselineAndTalliesEpisodesByGroup) {
  Dataset ds;
  ds.classes = {"a", "b"};
  ds.labels = {0, 1, 1};
  MetaColumn felt;
  felt.name = "felt";
  felt.is_numeric = true;
  felt.numbers = {0, 1, 1};
  ds.episode_meta.push_back(felt);
  const auto c = SweepConfig::from_json({{"cells", {{{"spec", "knn:k=1"}, {"label", "A"}}, {{"spec", "knn:k=3"}, {"label", "B"}}}},
                                         {"baseline", "B"},
                                         {"episode_groups", "felt"}},
                                        "test");
  auto row = [](const std::string& cell, std::size_t fold, double bacc) {
    return nlohmann::json{{"cell", cell}, {"seed", 0}, {"fold", fold}, {"status", "ok"}, {"reading_bacc", bacc}};
  };
  std::vector<nlohmann::json> rows = {row("knn:k=1", 0, 0.9), row("knn:k=1", 1, 0.8), row("knn:k=3", 0, 0.7),
                                      row("knn:k=3", 1, 0.8)};
  rows[0]["episodes"] = {{{"episode", 0}, {"label", 0}, {"vote", 0}, {"reading_accuracy", 1.0}},
                         {{"episode", 1}, {"label", 1}, {"vote", 0}, {"reading_accuracy", 0.25}}};
  rows[1]["episodes"] = {{{"episode", 2}, {"label", 1}, {"vote", 1}, {"reading_accuracy", 0.75}}};
  check_sweep_against_data(c, ds);
  const std::string md = sweep_analysis_markdown(c, rows, ds);
  // Differences +0.2 and 0.0: mean 0.1, sample sd 0.141, standard error 0.1.
  EXPECT_NE(md.find("| A | +0.100 +- 0.100 | 1 / 0 | 2 |"), std::string::npos) << md;
  EXPECT_EQ(md.find("| B | +"), std::string::npos) << md;  // the baseline is not paired with itself
  EXPECT_NE(md.find("| a, felt 0 | 1/1, 1.000 | - |"), std::string::npos) << md;
  EXPECT_NE(md.find("| b, felt 1 | 1/2, 0.500 | - |"), std::string::npos) << md;

  // A baseline that is no cell, and a group column the data lacks: usage errors naming them.
  try {
    SweepConfig::from_json({{"cells", {"knn:k=1"}}, {"baseline", "Z"}}, "cfg.json");
    FAIL() << "no error";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("baseline 'Z'"), std::string::npos) << e.what();
  }
  auto bad = c;
  bad.episode_groups = "nope";
  try {
    check_sweep_against_data(bad, ds);
    FAIL() << "no error";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("'nope' (it has: felt)"), std::string::npos) << e.what();
  }
}

// The ranking: cells ordered by episode-level balanced accuracy (ties: the
// reading level), a Student-t interval over the folds, the paired difference
// from the top cell; the rules table; the winner's training command.
TEST(SweepReport, RanksCellsAndWritesTheWinnersCommand) {
  auto c = SweepConfig::from_json({{"cells",
                                    {{{"spec", "knn:k=1"}, {"label", "A"}},
                                     {{"spec", "svm"}, {"label", "B"}},
                                     {{"spec", "gru:hidden=8"}, {"label", "C"}}}},
                                   {"rule", "mean-proba"},
                                   {"cv", {{"scheme", "group-kfold"}, {"folds", 3}}},
                                   {"train", {{"epochs", 12}, {"balanced", false}}}},
                                  "test");
  EXPECT_EQ(c.rule, EpisodeRule::MeanProba);
  auto row = [&c](const std::string& cell, std::size_t fold, double ep, double rd) {
    std::size_t k = 0;
    while (c.cells[k].spec != cell) ++k;
    nlohmann::json r{{"cell", cell}, {"seed", 0}, {"fold", fold}, {"status", "ok"}, {"reading_bacc", rd},
                     {"episode_bacc", ep}, {"job", SweepJob{k, 0, fold}.id(c)}};
    r["episode_bacc_by_rule"] = {{"mode", ep - 0.1}, {"log-proba", ep}, {"mean-proba", ep}, {"last", 0.5}};
    return r;
  };
  // A: 0.8, 0.9, 1.0 (mean 0.9); B: 0.9, 0.9, 0.9 (mean 0.9, better reading level); C: 0.6, 0.7, 0.8.
  std::vector<nlohmann::json> rows = {row("knn:k=1", 0, 0.8, 0.7),      row("knn:k=1", 1, 0.9, 0.7),
                                      row("knn:k=1", 2, 1.0, 0.7),      row("svm", 0, 0.9, 0.8),
                                      row("svm", 1, 0.9, 0.8),          row("svm", 2, 0.9, 0.8),
                                      row("gru:hidden=8", 0, 0.6, 0.6), row("gru:hidden=8", 1, 0.7, 0.6),
                                      row("gru:hidden=8", 2, 0.8, 0.6)};
  std::size_t winner = 99;
  const std::string md = sweep_ranking_markdown(c, rows, winner);
  EXPECT_EQ(winner, 1u) << md;  // B: tied with A at the episode level, ahead at the reading level
  EXPECT_NE(md.find("episodes decided by `mean-proba`"), std::string::npos) << md;
  EXPECT_NE(md.find("| 1 | B | 0.900 | 0.900-0.900 | 0.800 | - | - | 3 |"), std::string::npos) << md;
  // A: sample sd 0.1, t(2) = 4.30: 0.9 +- 0.248; minus B: -0.1, 0, +0.1.
  EXPECT_NE(md.find("| 2 | A | 0.900 | 0.652-1.000 | 0.700 | +0.000 +- 0.058 | 1 / 1 | 3 |"), std::string::npos) << md;
  EXPECT_NE(md.find("| 3 | C | 0.700 |"), std::string::npos) << md;
  EXPECT_NE(md.find("-0.200 +- 0.058 | 0 / 3 | 3 |"), std::string::npos) << md;
  // Commands: a classical winner needs no deep options; a deep cell gets the non-default ones.
  EXPECT_EQ(sweep_train_command(c, 1, "data.h5"), "plies train --model svm data.h5 -o model.plies --train-frac 1");
  EXPECT_EQ(sweep_train_command(c, 2, "data.h5"),
            "plies train --model gru:hidden=8 data.h5 -o model.plies --train-frac 1 --no-balance --epochs 12");
  // The sweep's grouping reaches a deep winner's early stopping (--group-column).
  {
    SweepConfig g = c;
    g.group_column = "session";
    EXPECT_EQ(sweep_train_command(g, 2, "data.h5"), "plies train --model gru:hidden=8 data.h5 -o model.plies "
                                                    "--train-frac 1 --group-column session --no-balance --epochs 12");
    EXPECT_EQ(sweep_train_command(g, 1, "data.h5"), "plies train --model svm data.h5 -o model.plies --train-frac 1");
  }
  const std::string rules = sweep_rules_markdown(c, rows);
  EXPECT_NE(rules.find("| B | 0.800 | 0.900 | 0.900 | 0.500 |"), std::string::npos) << rules;
  EXPECT_NE(rules.find("| mean over 3 cells (best for) | 0.733 (0) | 0.833 (3) | 0.833 (3) | 0.500 (0) |"),
            std::string::npos)
      << rules;
  // The report writes winner.txt with the command and the rule.
  const auto dir = fresh("ranked");
  write_sweep_report(c, rows, dir.string(), "data.h5", false);
  std::ifstream in(dir / "winner.txt");
  std::string first;
  std::getline(in, first);
  EXPECT_EQ(first, "plies train --model svm data.h5 -o model.plies --train-frac 1");
  in.close();
  // A path the shell would split is one quoted word (winner.txt is run as it is).
  EXPECT_EQ(sweep_train_command(c, 1, "my data/it's.h5"),
            "plies train --model svm 'my data/it'\\''s.h5' -o model.plies --train-frac 1");
  // A sweep with a job still to run ranks what it has but names no winner (and removes an old one).
  auto partial = rows;
  partial.pop_back();
  EXPECT_EQ(sweep_jobs_without_rows(c, rows), 0u);
  EXPECT_EQ(sweep_jobs_without_rows(c, partial), 1u);
  write_sweep_report(c, partial, dir.string(), "data.h5", false);
  EXPECT_FALSE(fs::exists(dir / "winner.txt"));
  std::ifstream rep(dir / "report.md");
  const std::string report((std::istreambuf_iterator<char>(rep)), std::istreambuf_iterator<char>());
  EXPECT_NE(report.find("**Incomplete sweep:** 1 of 9 jobs have no row yet"), std::string::npos) << report;
  EXPECT_EQ(report.find("winner.txt`):"), std::string::npos) << report;
  // One split has no interval and no standard error (they read as certainty at 0.000).
  c.split.folds = 1;
  const std::vector<nlohmann::json> one = {row("knn:k=1", 0, 0.8, 0.7), row("svm", 0, 0.9, 0.8)};
  const std::string md1 = sweep_ranking_markdown(c, one, winner);
  EXPECT_NE(md1.find("| 1 | B | 0.900 | - (one split) | 0.800 | - | - | 1 |"), std::string::npos) << md1;
  EXPECT_NE(md1.find("| 2 | A | 0.800 | - (one split) | 0.700 | -0.100 | 0 / 1 | 1 |"), std::string::npos) << md1;
  // A bad rule in a config is refused, naming the rules.
  try {
    SweepConfig::from_json({{"cells", {"knn"}}, {"rule", "majority"}}, "cfg.json");
    FAIL() << "no error";
  } catch (const UsageError& e) {
    EXPECT_NE(std::string(e.what()).find("rule must be one of mode, log-proba"), std::string::npos) << e.what();
  }
  // The models preset: every family, stratified episode-grouped CV.
  const auto models = SweepConfig::preset("models", false);
  EXPECT_EQ(models.cells.size(), 12u);
  EXPECT_EQ(models.split.scheme, SplitScheme::StratifiedGroupKFold);
  EXPECT_EQ(models.train.window, 0);  // from the data
}
