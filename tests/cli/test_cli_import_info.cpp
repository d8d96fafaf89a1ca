// End-to-end: `plies import` + `plies info` on the real recordings, exit
// codes, one-line errors, no partial output, and h5py reading our file.
#include <gtest/gtest.h>

#include <fstream>
#include <nlohmann/json.hpp>

#include "tests/cli/cli_test_util.hpp"

namespace fs = std::filesystem;
using plies::test::count_lines;
using plies::test::fresh_dir;
using plies::test::plies_bin;
using plies::test::run;

namespace {

std::string slip_dir() { return plies::test::data_dir() + "/eflesh/slip"; }

std::string import_slip(const fs::path& out) {
  return plies_bin() + " import csv " + slip_dir() + " --labels " + slip_dir() +
         "/labels.csv --label-column slip -o " + out.string();
}

}  // namespace

TEST(Cli, ImportSlipThenInfoReportsTheRecordings) {
  const auto out = fresh_dir("slip") / "slip.h5";
  auto r = run(import_slip(out));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run(plies_bin() + " info " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("episodes   137"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("readings   41100"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("channels   30"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("camera     (no frames)"), std::string::npos) << r.output;

  r = run(plies_bin() + " info --json " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["episodes"], 137);
  EXPECT_EQ(j["readings"], 41100);
  EXPECT_EQ(j["channels"], 30);
  EXPECT_EQ(j["rate_hz"], 100.0);
  EXPECT_EQ(j["classes"][0]["episodes"], 34);
  EXPECT_EQ(j["classes"][1]["episodes"], 103);
  EXPECT_EQ(j["simulated"], false);
  EXPECT_EQ(j["channel_stats"].size(), 30u);
  EXPECT_TRUE(j["frames"].is_null());
}

// A model file: the class order its labels index, its channels, its weights
// (it was "not an HDF5 file"; nothing in the CLI showed a model's classes).
TEST(Cli, InfoOnAModelFileShowsItsClassesAndChannels) {
  const auto d = fresh_dir("model_info");
  auto r = run(import_slip(d / "slip.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const std::string model = (d / "knn.plies").string();
  r = run(plies_bin() + " train --model knn:k=3 " + (d / "slip.h5").string() + " --train-frac 1 -o " + model);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run(plies_bin() + " info " + model);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("model      knn (classical), spec knn:k=3"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("classes    2, in the engine's label order:\n    0    0\n    1    1\n"), std::string::npos)
      << r.output;
  EXPECT_NE(r.output.find("channels   30, in the order it reads them: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("  written by plies "), std::string::npos) << r.output;
  r = run(plies_bin() + " info --json " + model);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  const auto ds = nlohmann::json::parse(run(plies_bin() + " info --json " + (d / "slip.h5").string()).output);
  EXPECT_EQ(j["family"], "classical");
  EXPECT_EQ(j["kind"], "knn");
  // Which release wrote it: the one that trained it, as --version names it.
  const auto version = run(plies_bin() + " --version").output;
  EXPECT_EQ(j["written_by"].get<std::string>() + "\n", version);
  EXPECT_EQ(j["classes"], nlohmann::json::array({"0", "1"}));
  ASSERT_EQ(j["channels"].size(), 30u);
  for (std::size_t c = 0; c < 30; ++c) EXPECT_EQ(j["channels"][c], ds["channel_stats"][c]["name"]);
  EXPECT_GE(j["tensors"].get<int>(), 3);
  EXPECT_GT(j["values"].get<long long>(), 41100LL * 30);  // the training readings are the weights
}

// A comma list takes one argument: before, `--channels 'b1_*' DIR` took DIR
// as a second pattern, `--classes , --rate 100` took `--rate` as a class, and
// `--classes 0,` dropped the empty name.
TEST(Cli, CommaListsTakeOneArgument) {
  const auto out = fresh_dir("lists") / "slip.h5";
  auto r = run(plies_bin() + " import csv --channels 'b1_*' --classes 1,0 " + slip_dir() + " --labels " + slip_dir() +
               "/labels.csv --label-column slip -o " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run(plies_bin() + " info --json " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(r.output);
  EXPECT_EQ(j["channels"], 15);
  EXPECT_EQ(j["classes"][0]["name"], "1");
  for (const std::string bad : {",", "0,", ",1"}) {
    r = run(plies_bin() + " import csv " + slip_dir() + " --labels " + slip_dir() + "/labels.csv --label-column slip " +
            "--classes " + bad + " --rate 100 -o " + out.string() + "2");
    EXPECT_EQ(r.exit_code, 2) << bad << ": " << r.output;
    EXPECT_EQ(r.output, "plies: --classes '" + bad + "': expected names separated by commas, with none empty\n");
  }
}

// The file is plain HDF5: h5py (Debian's python3-h5py) reads it without plies.
TEST(Cli, H5pyReadsPliesFile) {
  const auto dir = fresh_dir("h5py");
  const auto out = dir / "slip.h5";
  ASSERT_EQ(run(import_slip(out)).exit_code, 0);
  const auto script = dir / "check.py";
  std::ofstream(script) << R"PY(
import sys, csv, h5py, numpy as np
f = h5py.File(sys.argv[1], "r")
x, off, y = f["readings"][:], f["episode_offsets"][:], f["labels"][:]
assert x.dtype == np.float32 and x.shape == (41100, 30), (x.dtype, x.shape)
assert off.dtype == np.int64 and off.shape == (138,) and off[0] == 0 and off[-1] == 41100
assert y.dtype == np.int32 and y.shape == (137,)
assert np.bincount(y).tolist() == [34, 103]
classes = [c.decode() if isinstance(c, bytes) else c for c in f.attrs["classes"]]
channels = [c.decode() if isinstance(c, bytes) else c for c in f.attrs["channels"]]
assert classes == ["0", "1"], classes
assert channels[0] == "b0_m0_x" and len(channels) == 30
assert float(f.attrs["rate_hz"]) == 100.0
# values equal the source CSV of the third episode, cell for cell
rows = list(csv.reader(open(sys.argv[2] + "/seq_002.csv")))[1:]
ref = np.array(rows, dtype=np.float32)
assert np.array_equal(x[off[2]:off[3]], ref), "episode 2 differs from seq_002.csv"
files = [s.decode() if isinstance(s, bytes) else s for s in f["episodes/file"][:]]
assert files[2] == "seq_002.csv"
print("h5py ok")
)PY";
  const auto r = run("/usr/bin/python3 " + script.string() + " " + out.string() + " " + slip_dir());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("h5py ok"), std::string::npos) << r.output;
}

TEST(Cli, UsageErrorsExitTwoWithOneLine) {
  for (const std::string args : {"", "frobnicate", "info", "info a.h5 --bogus", "import csv",
                                 "import csv DIR -o x.h5", "import reskin-dir", "import frobnicate", "plot frobnicate",
                                 "simulate --episodes-per-class 1 -o ''", "simulate --seed -1 -o x.h5",
                                 "run --model m.plies --replay d.h5 --duration nan", "cv --model knn d.h5 --json ''",
                                 "cv --model knn d.h5 --folds ' 5'", "plot episodes d.h5 -o ''"}) {
    const auto r = run(plies_bin() + " " + args);
    EXPECT_EQ(r.exit_code, 2) << "plies " << args << ": " << r.output;
    EXPECT_EQ(count_lines(r.output), 1) << "plies " << args << ": " << r.output;
  }
}

TEST(Cli, HelpListsSubcommandsAndExitsZero) {
  auto r = run(plies_bin() + " --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("import"), std::string::npos);
  EXPECT_NE(r.output.find("info"), std::string::npos);
  r = run(plies_bin() + " import csv --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("--label-column"), std::string::npos);
}

// `plies` links no LibTorch (its start-up costs seconds) and hands the
// commands that need it to plies-torch, unchanged: the user sees one tool.
TEST(Cli, PliesLinksNoLibTorchAndHandsTheOtherCommandsOver) {
  auto r = run("ldd " + plies_bin());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output.find("libtorch"), std::string::npos) << r.output;
  EXPECT_NE(run("ldd " + plies_bin() + "-torch").output.find("libtorch"), std::string::npos);
  r = run(plies_bin() + " --help");  // handed over: every subcommand listed
  EXPECT_EQ(r.exit_code, 0);
  for (const char* sub : {"import", "info", "simulate", "cv", "train", "export", "run", "sweep", "reproduce"})
    EXPECT_NE(r.output.find(std::string("  ") + sub), std::string::npos) << sub << ": " << r.output;
  r = run(plies_bin() + " cv --help");
  EXPECT_EQ(r.exit_code, 0);
  EXPECT_NE(r.output.find("Cross-validate"), std::string::npos) << r.output;
  r = run(plies_bin() + " train --model knn:k=abc x.h5 -o y.plies");  // exit codes survive the hand-over
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_EQ(count_lines(r.output), 1) << r.output;
  r = run(plies_bin() + " --version");
  EXPECT_EQ(r.output, "plies 0.1.0\n");
}

// Seeds are uint64: the largest is a seed, not an error (and -1 is refused, not wrapped).
TEST(Cli, LargestSeedIsASeed) {
  const auto out = fresh_dir("seed") / "s.h5";
  auto r = run(plies_bin() + " simulate --layers 0,1 --episodes-per-class 1 --seed 18446744073709551615 -q -o " +
               out.string());
  EXPECT_EQ(r.exit_code, 0) << r.output;
  r = run(plies_bin() + " info " + out.string());
  EXPECT_NE(r.output.find("--seed 18446744073709551615"), std::string::npos) << r.output;
}

TEST(Cli, RuntimeErrorsExitOneAndLeaveNoFile) {
  const auto dir = fresh_dir("bad");
  // An episode with a non-numeric cell, next to a valid one.
  std::ofstream(dir / "a.csv") << "x,y\n1,2\n";
  std::ofstream(dir / "b.csv") << "x,y\n1,zz\n";
  std::ofstream(dir / "labels.csv") << "file,k\na.csv,0\nb.csv,1\n";
  const auto out = dir / "out.h5";
  auto r = run(plies_bin() + " import csv " + dir.string() + " --labels " + (dir / "labels.csv").string() +
               " --label-column k -o " + out.string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_EQ(count_lines(r.output), 1) << r.output;
  EXPECT_NE(r.output.find("b.csv:2: column 2 (y): 'zz' is not a number"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(out));
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp"), std::string::npos) << e.path();

  // A missing labels file and a non-dataset file are runtime errors too.
  r = run(plies_bin() + " import csv " + dir.string() + " --labels " + (dir / "nope.csv").string() +
          " --label-column k -o " + out.string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("nope.csv"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
  r = run(plies_bin() + " info " + (dir / "a.csv").string());
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("a.csv: not an HDF5 file"), std::string::npos) << r.output;
}

TEST(Cli, FailedImportKeepsExistingOutput) {
  const auto dir = fresh_dir("keep");
  const auto out = dir / "slip.h5";
  ASSERT_EQ(run(import_slip(out)).exit_code, 0);
  const auto size = fs::file_size(out);
  std::ofstream(dir / "a.csv") << "x\nnan\n";
  std::ofstream(dir / "labels.csv") << "file,k\na.csv,0\n";
  const auto r = run(plies_bin() + " import csv " + dir.string() + " --labels " + (dir / "labels.csv").string() +
                     " --label-column k -o " + out.string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(fs::file_size(out), size);
  EXPECT_EQ(run(plies_bin() + " info " + out.string()).exit_code, 0);
}

// A time column that disagrees with --rate (a 250 Hz recording imported at
// the default 100 Hz) is said once, with the rate to give.
TEST(Cli, ImportNotesATimeColumnAtAnotherRate) {
  const auto dir = fresh_dir("rate_note");
  for (const char* name : {"a.csv", "b.csv"}) {
    std::ofstream f(dir / name);
    f << "t,x\n";
    for (int i = 0; i < 20; ++i) f << i * 0.004 << "," << i << "\n";  // 250 Hz
  }
  std::ofstream(dir / "labels.csv") << "file,k\na.csv,0\nb.csv,1\n";
  const std::string cmd = plies_bin() + " import csv " + dir.string() + " --labels " + (dir / "labels.csv").string() +
                          " --label-column k --time-column t -o " + (dir / "out.h5").string();
  auto r = run(cmd);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("the time column's median step is 0.004 s (250 Hz), --rate says 100 Hz"), std::string::npos)
      << r.output;
  r = run(cmd + " --rate 250");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output.find("median step"), std::string::npos) << r.output;
}
