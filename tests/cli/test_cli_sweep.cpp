// plies sweep end to end: a real SIGKILL midway and a rerun that finishes
// only the missing jobs, and `mpirun -np 2` giving the single-process rows.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <iterator>
#include <map>
#include <nlohmann/json.hpp>
#include <set>

#include "tests/cli/cli_test_util.hpp"

namespace fs = std::filesystem;
using plies::test::fresh_dir;
using plies::test::plies_bin;
using plies::test::run;

namespace {

// 4 cells x 3 folds: two classical, two small deep models (deterministic at 1 thread).
const char* kConfig = R"({
  "name": "ci", "title": "4 cells x 3 folds",
  "cells": ["knn:k=10,weights=distance", "logreg",
            {"spec": "gru:hidden=8,rnn=1", "label": "GRU"},
            {"spec": "cnn-lstm:conv=1,hidden=8,rnn=1,kernel=3", "label": "CNN+LSTM"}],
  "cv": {"scheme": "paper", "folds": 3, "train_frac": 0.8},
  "seeds": [0],
  "train": {"epochs": 2, "window": 64, "stride": 64, "batch": 16}
})";

struct Fixture {
  fs::path dir, data, config;
};

const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture x;
    x.dir = fresh_dir("sweep");
    x.data = x.dir / "sim.h5";
    x.config = x.dir / "ci.json";
    std::ofstream(x.config) << kConfig;
    const auto r = run(plies_bin() + " simulate --episodes-per-class 5 --seed 3 -q -o " + x.data.string());
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return x;
  }();
  return f;
}

std::vector<nlohmann::json> rows_of(const fs::path& dir) {
  std::vector<nlohmann::json> rows;
  std::ifstream in(dir / "results.jsonl");
  for (std::string line; std::getline(in, line);) rows.push_back(nlohmann::json::parse(line));
  return rows;
}

// Rows keyed by job, without what legitimately differs between runs.
std::map<std::string, nlohmann::json> comparable(const std::vector<nlohmann::json>& rows) {
  std::map<std::string, nlohmann::json> m;
  for (auto r : rows) {
    for (const char* k : {"fit_seconds", "predict_seconds", "worker"}) r.erase(k);
    m[r["job"].get<std::string>()] = r;
  }
  return m;
}

std::string sweep_cmd(const fs::path& out) {
  return plies_bin() + " sweep " + fixture().config.string() + " " + fixture().data.string() + " -q -o " + out.string();
}

}  // namespace

TEST(CliSweep, KilledSweepRerunFinishesOnlyTheMissingJobs) {
  const auto out = fresh_dir("killed");
  // Start the sweep, SIGKILL it as soon as two rows are on disk.
  const std::string script = "(" + sweep_cmd(out) + " >/dev/null 2>&1 & pid=$!; " +
                             "while [ \"$(cat " + (out / "results.jsonl").string() +
                             " 2>/dev/null | wc -l)\" -lt 2 ]; do sleep 0.05; done; kill -9 $pid; wait $pid)";
  run("bash -c '" + script + "'");
  const auto before = rows_of(out);
  ASSERT_GE(before.size(), 2u);
  ASSERT_LT(before.size(), 12u) << "the sweep finished before the kill; make the jobs longer";
  const auto r = run(sweep_cmd(out));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto after = rows_of(out);
  EXPECT_EQ(after.size(), 12u);
  std::set<std::string> ids;
  for (const auto& row : after) EXPECT_TRUE(ids.insert(row["job"].get<std::string>()).second) << "ran twice: " << row["job"];
  for (std::size_t i = 0; i < before.size(); ++i) EXPECT_EQ(after[i], before[i]) << "a finished row changed";
  EXPECT_TRUE(fs::exists(out / "report.md"));
  EXPECT_TRUE(fs::exists(out / "bars.png"));
}

// Rerunning a sweep from the config it saved in DIR leaves that file as it
// was (it used to be rewritten with the overrides of the rerun baked in).
TEST(CliSweep, RerunFromItsOwnConfigKeepsTheFile) {
  const auto out = fresh_dir("own_config");
  std::ofstream(out / "knn.json") << R"({"cells": ["knn"], "cv": {"folds": 2}, "seeds": [0]})";
  const std::string data = fixture().data.string();
  ASSERT_EQ(run(plies_bin() + " sweep " + (out / "knn.json").string() + " " + data + " -q -o " + out.string()).exit_code, 0);
  std::ifstream in(out / "config.json");
  const std::string saved((std::istreambuf_iterator<char>(in)), {});
  const auto r = run(plies_bin() + " sweep " + (out / "config.json").string() + " " + data + " -q -o " + out.string() +
                     " --epochs 3");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  std::ifstream again(out / "config.json");
  EXPECT_EQ(std::string((std::istreambuf_iterator<char>(again)), {}), saved);
}

// Rows are matched by job id; DIR/run.json says what they were computed
// from, so a rerun into DIR with other data or settings is refused (the rows
// of the first data had been reported under the second's name), while the
// same data and settings resume, and --dry-run makes no folder.
TEST(CliSweep, RerunWithOtherDataOrSettingsIsRefused) {
  const auto dir = fresh_dir("other_run");
  const auto out = dir / "out";
  std::ofstream(dir / "mix.json") << R"({"cells": ["knn", {"spec": "mlp:hidden=4", "label": "MLP"}],
                                         "cv": {"folds": 2}, "seeds": [0], "train": {"epochs": 1}})";
  const std::string cfg = (dir / "mix.json").string(), data = fixture().data.string();
  auto r = run(plies_bin() + " sweep " + cfg + " " + data + " -q -o " + out.string() + " --dry-run");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_FALSE(fs::exists(out)) << "--dry-run made the folder";
  ASSERT_EQ(run(plies_bin() + " sweep " + cfg + " " + data + " -q -o " + out.string()).exit_code, 0);
  const auto rows = rows_of(out).size();
  r = run(plies_bin() + " sweep " + cfg + " " + data + " -q -o " + out.string());  // the same: resumes, runs nothing
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(rows_of(out).size(), rows);
  const auto other = (dir / "other.h5").string();
  ASSERT_EQ(run(plies_bin() + " simulate --episodes-per-class 5 --seed 4 -q -o " + other).exit_code, 0);
  r = run(plies_bin() + " sweep " + cfg + " " + other + " -q -o " + out.string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_EQ(r.output, "plies: " + out.string() +
                          ": its rows are of another sweep: other data (sim.h5, 20 episodes -> other.h5, 20 episodes). "
                          "Give another -o, or delete the folder to start over\n");
  for (const auto& [extra, needle] : std::vector<std::pair<std::string, std::string>>{
           {" --folds 3", "cv.folds 2 -> 3"},
           {" --epochs 2", "train.epochs 1 -> 2"},
           {" --group-column layers", "cv.group_column \"episode\" -> \"layers\""}}) {
    r = run(plies_bin() + " sweep " + cfg + " " + data + " -q -o " + out.string() + extra);
    EXPECT_EQ(r.exit_code, 2) << extra << ": " << r.output;
    EXPECT_NE(r.output.find(needle), std::string::npos) << r.output;
    EXPECT_EQ(std::count(r.output.begin(), r.output.end(), '\n'), 1) << r.output;
  }
  EXPECT_EQ(rows_of(out).size(), rows);  // nothing was added
  r = run(plies_bin() + " sweep " + cfg + " " + data + " -q -o " + out.string() + " --group-column episode");
  EXPECT_EQ(r.exit_code, 0) << "the grouping it had: " << r.output;
  r = run(plies_bin() + " sweep " + cfg + " " + data + " -q -o " + (dir / "never").string() + " --group-column session");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_EQ(r.output.rfind("plies: --group-column 'session': no such per-episode column (known: episode", 0), 0u)
      << r.output;
  EXPECT_FALSE(fs::exists(dir / "never"));
}

TEST(CliSweep, MpiTwoRanksGiveTheSingleProcessRows) {
  if (run("command -v mpirun").exit_code != 0) GTEST_SKIP() << "mpirun not installed";
  const auto single = fresh_dir("single"), mpi = fresh_dir("mpi");
  auto r = run(sweep_cmd(single));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run("OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1 "
          "mpirun -np 2 " + sweep_cmd(mpi));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto a = rows_of(single), b = rows_of(mpi);
  ASSERT_EQ(a.size(), 12u);
  ASSERT_EQ(b.size(), 12u);
  EXPECT_EQ(comparable(a), comparable(b));
  std::set<std::string> workers;
  for (const auto& row : b) workers.insert(row["worker"].get<std::string>());
  EXPECT_EQ(workers.size(), 2u) << "both ranks should have run jobs";
}

TEST(CliSweep, BadConfigIsAUsageError) {
  const auto dir = fresh_dir("badcfg");
  std::ofstream(dir / "bad.json") << R"({"cells": ["knn:k=10"], "cv": {"folds": 3}, "sedes": [1]})";
  const auto r = run(plies_bin() + " sweep " + (dir / "bad.json").string() + " " + fixture().data.string() + " -o " +
                     (dir / "out").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("unknown key 'sedes'"), std::string::npos) << r.output;
}

// A new user's path on real recordings of varying length (the Japanese
// vowels' training split, 7 to 26 readings per episode): import, rank every
// model family in one command, train the winner with the command it wrote.
TEST(CliSweep, ModelsPresetRanksEveryFamilyAndItsWinnerTrains) {
  const auto dir = fresh_dir("models_preset");
  const std::string jv = plies::test::data_dir() + "/japanese-vowels/train";
  const auto data = (dir / "jv.h5").string();
  auto r = run(plies_bin() + " import csv " + jv + " --labels " + jv + "/labels.csv --label-column label -o " + data);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run(plies_bin() + " sweep --preset models --quick " + data + " -q -o " + (dir / "rank").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("24 of 24 jobs have rows (0 failed)"), std::string::npos) << r.output;
  std::ifstream md(dir / "rank" / "report.md");
  const std::string report((std::istreambuf_iterator<char>(md)), std::istreambuf_iterator<char>());
  EXPECT_NE(report.find("## Ranking"), std::string::npos) << report;
  for (int rank = 1; rank <= 12; ++rank)
    EXPECT_NE(report.find("\n| " + std::to_string(rank) + " | "), std::string::npos) << "rank " << rank;
  EXPECT_NE(report.find("### Episode decision rules"), std::string::npos);
  std::ifstream w(dir / "rank" / "winner.txt");
  std::string cmd;
  std::getline(w, cmd);
  ASSERT_EQ(cmd.rfind("plies train --model ", 0), 0u) << cmd;
  ASSERT_NE(cmd.find(" " + data + " -o model.plies"), std::string::npos) << cmd;
  // Run it as written (the binary's path for `plies`, the model into the test's folder).
  cmd.replace(0, 5, plies_bin());
  cmd.replace(cmd.find("-o model.plies"), 14, "-o " + (dir / "winner.plies").string());
  r = run(cmd);
  ASSERT_EQ(r.exit_code, 0) << cmd << "\n" << r.output;
  EXPECT_TRUE(fs::exists(dir / "winner.plies"));
}
