// The table of bad inputs in docs/robustness.md (issue 20), generated here
// from what the real `plies` binary says, so it cannot go stale: each case
// runs in a fixture folder, must exit with its code (1 runtime, 2 usage),
// print exactly one line and leave no output file; the table built from the
// real messages must equal the one between the markers in the doc.
//   PLIES_UPDATE_DOCS=1 ctest -R BadInputs     rewrites the doc's table.
#include <gtest/gtest.h>
#include <sys/stat.h>

#include <cmath>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "src/hdf5_store.hpp"
#include "src/rng.hpp"
#include "tests/cli/cli_test_util.hpp"

#include "infer/detail/xxh3.hpp"

namespace fs = std::filesystem;
using plies::test::plies_bin;
using plies::test::run;

namespace {

struct Case {
  const char* kind;     // options, dataset file, CSV import, model file, readings, sweep config
  const char* wrong;    // what is wrong, in words
  const char* command;  // as typed in the fixture folder ("plies ..." runs the real binary)
  int exit_code;
  const char* output = "";  // a file it must not leave behind
};

// The cases, in the table's order.
const std::vector<Case>& cases() {
  static const std::vector<Case> c = {
      {"options", "unknown subcommand", "plies frobnicate", 2},
      {"options", "a number that is not one", "plies simulate --episodes-per-class abc -o sim.h5", 2, "sim.h5"},
      {"options", "unknown cloth", "plies simulate --cloth velvet -o sim.h5", 2, "sim.h5"},
      {"options", "missing required option", "plies simulate", 2},
      {"options", "unknown model", "plies cv --model nosuch good.h5", 2},
      {"options", "unknown SPEC parameter", "plies cv --model knn:q=1 good.h5", 2},
      {"options", "SPEC parameter without a value", "plies cv --model knn:k good.h5", 2},
      {"options", "SPEC value out of range", "plies cv --model lstm:hidden=0 good.h5", 2},
      {"options", "SPEC value not an integer", "plies cv --model knn:k=ten good.h5", 2},
      {"options", "zero folds", "plies cv --model knn --folds 0 good.h5", 2},
      {"options", "unknown CV scheme", "plies cv --model knn --scheme random good.h5", 2},
      {"options", "unknown episode rule", "plies evaluate knn.plies good.h5 --rule majority", 2},
      {"options", "output over its own input", "plies predict knn.plies good.h5 -o good.h5", 2},
      {"options", "zero epochs", "plies train --model lstm --epochs 0 good.h5 -o lstm.plies", 2, "lstm.plies"},
      {"options", "zero replay rate", "plies run --model knn.plies --replay good.h5 --rate 0", 2},
      {"options", "unknown export format", "plies export knn.plies --format onnx -o knn.onnx", 2, "knn.onnx"},
      {"options", "an output that is a FIFO (a rename would replace it)", "plies predict knn.plies good.h5 -o fifo.csv", 2},
      {"options", "an output folder that does not exist (found before training)",
       "plies train --model mlp:hidden=4 --epochs 1 good.h5 -o nodir/mlp.plies --metrics m.jsonl", 1, "m.jsonl"},
      {"options", "the emulator's link over an existing file", "plies emulate --replay good.h5 --link notes.txt", 2},
      {"options", "--resume without --checkpoint (nothing to resume from)",
       "plies train --model mlp:hidden=4 --epochs 1 --resume good.h5 -o mlp.plies", 2, "mlp.plies"},
      {"options", "ResNet-18 weights that are no weights (found before the long pipeline)",
       "plies reproduce --quick --image-weights notes.txt -o rep", 1, "rep"},
      {"options", "a confusion matrix too large to draw", "plies plot confusion big.json -o big.png", 1, "big.png"},
      {"options", "an episode number no class has", "plies plot episodes good.h5 --nth 100 -o plots", 1, "plots"},
      {"options", "more threads than any machine has cores (a deep fit started 17,479)",
       "plies train --model mlp:hidden=4 --epochs 1 --threads 100000 good.h5 -o mlp.plies", 2, "mlp.plies"},
      {"options", "a vote window past the engine's", "plies run --model knn.plies --replay good.h5 --vote 100000000", 2},
      {"options", "a board option with --replay (it was ignored)", "plies run --model knn.plies --replay good.h5 --chips 5",
       2},
      {"options", "reduced precision for a classical model (it was ignored)",
       "plies run --model knn.plies --replay good.h5 --precision int8", 2},
      {"options", "--json - where the table is on stdout", "plies evaluate knn.plies good.h5 --json -", 2, "-"},
      {"options", "a deep training option for a classical model (it was ignored)",
       "plies train --model knn good.h5 --epochs 3 -o k.plies", 2, "k.plies"},

      {"sweep config", "misspelt key", "plies sweep typo.json good.h5 -o sweep", 2, "sweep"},
      {"sweep config", "not JSON", "plies sweep broken.json good.h5 -o sweep", 2, "sweep"},
      {"sweep config", "grid without a base", "plies sweep nobase.json good.h5 -o sweep", 2, "sweep"},
      {"sweep config", "a cell's SPEC is bad", "plies sweep badcell.json good.h5 -o sweep", 2, "sweep"},
      {"sweep config", "two cells of one label", "plies sweep duplabel.json good.h5 -o sweep", 2, "sweep"},
      {"sweep config", "a CV group column the data lacks", "plies sweep nogroup.json good.h5 -o sweep", 2, "sweep"},
      {"sweep config", "data of one class only (the sweep's own check)", "plies sweep knn.json oneclass.h5 -o sweep", 1,
       "sweep"},
      {"dataset file", "missing", "plies info missing.h5", 1},
      {"dataset file", "not HDF5", "plies info notes.txt", 1},
      {"dataset file", "truncated", "plies info cut.h5", 1},
      {"dataset file", "HDF5 but not a plies dataset", "plies info other.h5", 1},
      {"dataset file", "one bit flipped in /readings", "plies info flipped.h5", 1},
      {"dataset file", "a directory given as the dataset", "plies info csvok", 1},
      {"dataset file", "a symbolic link to itself (it said 'no such file')", "plies info loop.h5", 1},
      {"dataset file", "two classes of one name", "plies info dupclass.h5", 1},
      {"dataset file", "camera frames whose sensor lies outside the frame", "plies info farsensor.h5", 1},
      {"dataset file", "one class only (nothing to tell apart)", "plies train --model knn oneclass.h5 -o one.plies", 1,
       "one.plies"},
      {"readings", "a NaN reading in the dataset", "plies info nan.h5", 1},
      {"readings", "CSV cell that is not a number",
       "plies import csv badcell --labels badcell/labels.csv --label-column slip -o x.h5", 1, "x.h5"},
      {"readings", "CSV cell past a 32-bit float's range",
       "plies import csv bigcell --labels bigcell/labels.csv --label-column slip -o x.h5", 1, "x.h5"},
      {"readings", "CSV cell that is NaN",
       "plies import csv nancell --labels nancell/labels.csv --label-column slip -o x.h5", 1, "x.h5"},
      {"readings", "reskin-dir row with 16 columns", "plies import reskin-dir shortrow -o x.h5", 1, "x.h5"},
      {"readings", "reskin-dir label out of range", "plies import reskin-dir badlabel -o x.h5", 1, "x.h5"},
      {"readings", "data with 3 channels, model with 15", "plies evaluate knn.plies three.h5", 1},
      {"readings", "replay with 3 channels, model with 15", "plies run --model knn.plies --replay three.h5", 1},
      {"readings", "replay of 15 channels, not the model's (it was a warning)",
       "plies run --model knn.plies --replay taxels.h5", 1},
      {"CSV import", "labels file lacks the label column",
       "plies import csv csvok --labels csvok/labels.csv --label-column layers -o x.h5", 1, "x.h5"},
      {"CSV import", "labels file names a missing episode file",
       "plies import csv nofile --labels nofile/labels.csv --label-column slip -o x.h5", 1, "x.h5"},
      {"CSV import", "a header that names a column twice",
       "plies import csv dupcol --labels dupcol/labels.csv --label-column slip -o x.h5", 1, "x.h5"},
      {"CSV import", "labels file names the label column twice",
       "plies import csv duplabel --labels duplabel/labels.csv --label-column slip -o x.h5", 1, "x.h5"},
      {"CSV import", "directory does not exist", "plies import reskin-dir nodir -o x.h5", 1, "x.h5"},
      {"CSV import", "a quote left open in the labels file",
       "plies import csv openquote --labels openquote/labels.csv --label-column slip -o x.h5", 1, "x.h5"},
      {"CSV import", "a dataset named .csv (it is HDF5; the next import of the folder read it as an episode)",
       "plies import csv csvok --labels csvok/labels.csv --label-column slip -o csvok/data.csv", 2, "csvok/data.csv"},
      {"model file", "missing", "plies evaluate missing.plies good.h5", 1},
      {"model file", "a dataset given as the model", "plies evaluate good.h5 good.h5", 1},
      {"model file", "a zip archive (a TorchScript export) given as the model", "plies evaluate model.pt good.h5", 1},
      {"model file", "one bit flipped in the weights", "plies evaluate flipped.plies good.h5", 1},
      {"model file", "one bit flipped in the JSON header", "plies evaluate header.plies good.h5", 1},
      {"model file", "truncated", "plies evaluate cut.plies good.h5", 1},
      {"model file", "a newer format version", "plies evaluate newer.plies good.h5", 1},
      {"model file", "damaged, opened by the engine", "plies run --model flipped.plies --replay good.h5", 1},
      {"model file", "its class names are not the data's", "plies evaluate knn.plies renamed.h5", 1},
      {"model file", "a replay of other classes than the model's (it crashed, or printed garbage)",
       "plies run --model knn.plies --replay renamed.h5", 1},
  };
  return c;
}

void write(const fs::path& p, const std::string& s) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary | std::ios::trunc) << s;
}

std::string read(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

plies::Dataset dataset(std::size_t C) {
  plies::Dataset ds;
  for (std::size_t c = 0; c < C; ++c) ds.channels.push_back("m" + std::to_string(c / 3) + "_" + "xyz"[c % 3]);
  ds.classes = {"0 layers", "1 layer", "2 layers", "3 layers"};
  ds.rate_hz = 400;
  ds.source = "bad-input fixture";
  plies::Rng rng(5);
  std::vector<float> rows(60 * C);
  for (int e = 0; e < 12; ++e) {
    for (std::size_t i = 0; i < rows.size(); ++i) rows[i] = float(rng.normal(100.0 * (e % 4), 20.0));
    ds.add_episode(rows.data(), 60, e % 4);
  }
  return ds;
}

// The fixture folder: every file the cases read.
void make_fixtures(const fs::path& d) {
  const plies::Dataset good = dataset(15);
  plies::write_dataset(good, (d / "good.h5").string());
  plies::write_dataset(dataset(3), (d / "three.h5").string());
  plies::Dataset renamed = good;
  renamed.classes = {"none", "one", "two", "three"};
  plies::write_dataset(renamed, (d / "renamed.h5").string());
  plies::Dataset other_sensor = good;  // 15 channels, not the model's
  for (std::size_t c = 0; c < other_sensor.channels.size(); ++c) other_sensor.channels[c] = "taxel" + std::to_string(c);
  plies::write_dataset(other_sensor, (d / "taxels.h5").string());
  ASSERT_EQ(::mkfifo((d / "fifo.csv").c_str(), 0600), 0);
  fs::create_symlink("loop.h5", d / "loop.h5");
  const std::string h5 = read(d / "good.h5");
  write(d / "cut.h5", h5.substr(0, h5.size() / 2));
  // A flipped bit in the first reading (found by its bytes).
  std::string f = h5;
  const auto at = f.find(std::string(reinterpret_cast<const char*>(good.readings.data()), 64));
  ASSERT_NE(at, std::string::npos);
  f[at + 5] = char(f[at + 5] ^ 0x10);
  write(d / "flipped.h5", f);
  write(d / "notes.txt", "grasp notes, not data\n");
  const auto py = run("cd " + d.string() + " && /usr/bin/python3 -c \"import h5py, shutil; "
                      "h5py.File('other.h5', 'w')['x'] = [1, 2, 3]; shutil.copy('good.h5', 'nan.h5'); "
                      "g = h5py.File('nan.h5', 'r+'); g['readings'][3, 2] = float('nan'); g.close(); "
                      "shutil.copy('good.h5', 'dupclass.h5'); g = h5py.File('dupclass.h5', 'r+'); "
                      "c = list(g.attrs['classes']); c[1] = c[0]; g.attrs['classes'] = c; g.close()\"");
  ASSERT_EQ(run("cd " + d.string() + " && " + plies_bin() +
                " simulate --camera --camera-width 48 --episodes-per-class 1 -q -o cam.h5").exit_code, 0);
  const auto far = run("cd " + d.string() + " && /usr/bin/python3 -c \"import h5py, shutil; "
                       "shutil.copy('cam.h5', 'farsensor.h5'); g = h5py.File('farsensor.h5', 'r+'); "
                       "g['frames'].attrs['sensor_x'] = -1e9; g.close()\"");
  ASSERT_EQ(far.exit_code, 0) << far.output;
  ASSERT_EQ(py.exit_code, 0) << py.output;
  const auto tr = run("cd " + d.string() + " && " + plies_bin() + " train --model knn:k=3 good.h5 -o knn.plies");
  ASSERT_EQ(tr.exit_code, 0) << tr.output;
  const std::string m = read(d / "knn.plies");
  uint64_t hl = 0;
  std::memcpy(&hl, m.data(), 8);
  std::string w = m;
  w[8 + hl + (m.size() - 8 - hl) / 2] ^= 0x04;  // a weight
  write(d / "flipped.plies", w);
  std::string h = m;
  h[8 + hl / 2] ^= 0x01;  // the JSON header
  write(d / "header.plies", h);
  write(d / "cut.plies", m.substr(0, m.size() / 2));
  std::string newer = m;  // as a newer plies would write it: version 9, sealed
  const auto v = newer.find("\"format_version\":\"2\"");
  ASSERT_NE(v, std::string::npos);
  newer[v + 18] = '9';
  // ... by a later release: this plies' version with every digit a 9 (the same length, so no offset moves).
  const std::string by = "\"written_by\":\"plies ";
  auto i = newer.find(by);
  ASSERT_NE(i, std::string::npos);
  for (i += by.size(); i < newer.size() && newer[i] != '"'; ++i)
    if (newer[i] >= '0' && newer[i] <= '8') newer[i] = '9';
  const uint64_t sum = XXH3_64bits(newer.data(), newer.size() - 8);
  std::memcpy(newer.data() + newer.size() - 8, &sum, 8);
  write(d / "newer.plies", newer);
  // Sweep configs.
  write(d / "typo.json", R"({"cells": ["knn"], "seed": [0]})");
  write(d / "broken.json", "{\"cells\": [\"knn\",]\n");
  write(d / "nobase.json", R"({"grid": {"k": [1, 3]}})");
  write(d / "badcell.json", R"({"cells": ["knn:k=1", "svm:C=-1,kernel=poly"]})");
  write(d / "nogroup.json", R"({"cells": ["knn:k=1"], "cv": {"scheme": "group-kfold", "group_column": "cloth"}})");
  write(d / "knn.json", R"({"cells": ["knn:k=1"]})");
  write(d / "duplabel.json", R"({"cells": ["knn:k=1", {"spec": "knn:k=3", "label": "knn:k=1"}]})");
  std::string big;  // 101 classes (the size is refused before the cells are read)
  for (int k = 0; k < 101; ++k) big += (k ? ",\"" : "\"") + std::to_string(k) + "\"";
  write(d / "big.json", "{\"classes\": [" + big + "], \"confusion\": []}");
  plies::Dataset one = good;
  for (auto& l : one.labels) l = 0;
  plies::write_dataset(one, (d / "oneclass.h5").string());
  // CSV folders: one CSV per episode plus labels.csv.
  const std::string header = "t,m0_x,m0_y,m0_z\n", rows = "0,1.5,2.5,3.5\n1,1.6,2.4,3.6\n2,1.7,2.3,3.7\n";
  for (const char* dir : {"csvok", "badcell", "bigcell", "nancell", "nofile", "dupcol", "duplabel", "openquote"}) {
    write(d / dir / "labels.csv", "file,slip\na.csv,0\nb.csv,1\n");
    write(d / dir / "a.csv", header + rows);
    write(d / dir / "b.csv", header + rows);
  }
  write(d / "badcell" / "b.csv", header + "0,1.5,2.5,3.5\n1,1.6,abc,3.6\n");
  write(d / "nancell" / "b.csv", header + "0,1.5,2.5,3.5\n1,1.6,nan,3.6\n");
  write(d / "bigcell" / "b.csv", header + "0,1.5,2.5,3.5\n1,1.6,1e39,3.6\n");
  write(d / "duplabel" / "labels.csv", "file,slip,slip\na.csv,0,1\nb.csv,1,0\n");
  write(d / "openquote" / "labels.csv", "file,slip\na.csv,0\n\"b.csv,1\n");
  // A zip archive's signature, as plies export --format torchscript writes one.
  write(d / "model.pt", std::string("PK\x03\x04\x14\x00\x00\x00\x08\x00", 10) + std::string(200, 'z'));
  fs::remove(d / "nofile" / "b.csv");
  write(d / "dupcol" / "a.csv", "t,m0_x,m0_x,m0_z\n" + rows);
  write(d / "dupcol" / "b.csv", "t,m0_x,m0_x,m0_z\n" + rows);
  // reskin-dir: CLASS/EPISODE/reskin_data_cmd.csv, 15 values, label, one more.
  std::string row15;
  for (int c = 0; c < 15; ++c) row15 += std::to_string(100 + c) + ".5,";
  write(d / "shortrow" / "1 layer" / "ep0" / "reskin_data_cmd.csv", row15 + "2,0\n" + row15 + "2\n");
  write(d / "badlabel" / "1 layer" / "ep0" / "reskin_data_cmd.csv", row15 + "2,0\n" + row15 + "99,0\n");
}

std::string escape_cell(std::string s) {
  std::string out;
  for (char ch : s) {
    if (ch == '|') out += '\\';
    out += ch;
  }
  return out;
}

const char* kBegin = "<!-- bad-inputs:begin (generated by tests/cli/test_cli_bad_inputs.cpp; PLIES_UPDATE_DOCS=1 rewrites it) -->";
const char* kEnd = "<!-- bad-inputs:end -->";

}  // namespace

TEST(BadInputs, TableInDocsIsWhatPliesSays) {
  const fs::path d = plies::test::fresh_dir("bad_inputs");
  make_fixtures(d);
  if (HasFatalFailure()) return;
  std::ostringstream table;
  table << "| # | kind | what is wrong | command | what plies says (stderr, one line) | exit |\n"
        << "|---|---|---|---|---|---|\n";
  int n = 0;
  for (const Case& c : cases()) {
    const std::string cmd = c.command;
    const auto r = run("cd " + d.string() + " && " + plies_bin() + cmd.substr(5) + " </dev/null");
    std::string line = r.output;
    EXPECT_EQ(r.exit_code, c.exit_code) << cmd << ": " << r.output;
    EXPECT_EQ(plies::test::count_lines(line), 1) << cmd << ": " << r.output;
    if (!line.empty() && line.back() == '\n') line.pop_back();
    // The table must not depend on where the tree is checked out.
    for (std::size_t at; (at = line.find(PLIES_SOURCE_DIR)) != std::string::npos;)
      line.replace(at, std::strlen(PLIES_SOURCE_DIR), "<source>");
    // The message names what was wrong; on a failure, nothing is written.
    if (*c.output) {
      EXPECT_FALSE(fs::exists(d / c.output)) << cmd << " left " << c.output;
    }
    table << "| " << ++n << " | " << c.kind << " | " << c.wrong << " | `" << escape_cell(cmd) << "` | `"
          << escape_cell(line) << "` | " << r.exit_code << " |\n";
  }
  EXPECT_GE(n, 30);
  EXPECT_EQ(read(d / "notes.txt"), "grasp notes, not data\n") << "a failed command changed a file it was not given to write";
  EXPECT_EQ(fs::status(d / "fifo.csv").type(), fs::file_type::fifo);
  const fs::path doc = fs::path(PLIES_SOURCE_DIR) / "docs" / "robustness.md";
  std::string text = read(doc);
  const auto b = text.find(kBegin), e = text.find(kEnd);
  ASSERT_TRUE(b != std::string::npos && e != std::string::npos && b < e)
      << doc << " lacks the markers " << kBegin << " ... " << kEnd;
  const std::size_t from = b + std::strlen(kBegin) + 1;
  const std::string generated = table.str();
  if (const char* u = std::getenv("PLIES_UPDATE_DOCS"); u && std::string(u) == "1") {
    text.replace(from, e - from, generated);
    write(doc, text);
    std::printf("rewrote the bad-input table of %s (%d cases)\n", doc.c_str(), n);
    return;
  }
  EXPECT_EQ(text.substr(from, e - from), generated)
      << "docs/robustness.md's bad-input table differs from what plies says now; if the new messages are right, "
         "rerun with PLIES_UPDATE_DOCS=1 to rewrite it";
}

// A run whose loss goes to NaN fails and writes no model (it used to write one
// that every later command refused as damaged). Not in the table: train first
// prints the windows it chose, so its output is two lines.
TEST(BadInputs, DivergedTrainingWritesNoModel) {
  const fs::path d = plies::test::fresh_dir("bad_inputs_diverge");
  plies::write_dataset(dataset(15), (d / "good.h5").string());
  const auto r = run("cd " + d.string() + " && " + plies_bin() +
                     " train --model mlp:hidden=8 --epochs 2 --lr 1e30 good.h5 -o mlp.plies </dev/null");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("plies: error: training diverged in epoch "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find(": the loss is not finite; lower --lr (now 1e+30); no model was written"),
            std::string::npos)
      << r.output;
  EXPECT_FALSE(fs::exists(d / "mlp.plies"));
}
