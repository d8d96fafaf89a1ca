// End-to-end: `plies cv`, `train`, `evaluate`, `predict` on the real eFlesh
// slip recordings (board 1, 15 channels), and one-line errors with the right
// exit code for bad input, leaving no partial output file.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>
#include <iterator>
#include <vector>
#include <nlohmann/json.hpp>

#include "src/hdf5_store.hpp"
#include "tests/cli/cli_test_util.hpp"

namespace fs = std::filesystem;
using plies::test::count_lines;
using plies::test::fresh_dir;
using plies::test::plies_bin;
using plies::test::run;

namespace {

std::string slip_dir() { return plies::test::data_dir() + "/eflesh/slip"; }

// Imports the slip recordings once per test binary.
const fs::path& slip_h5() {
  static const fs::path p = [] {
    const auto out = fresh_dir("classical_data") / "slip15.h5";
    const auto r = run(plies_bin() + " import csv " + slip_dir() + " --labels " + slip_dir() +
                       "/labels.csv --label-column slip --channels 'b1_*' -o " + out.string());
    EXPECT_EQ(r.exit_code, 0) << r.output;
    return out;
  }();
  return p;
}

}  // namespace

TEST(CliClassical, CvWritesJsonAndReport) {
  const auto dir = fresh_dir("cv");
  const auto r = run(plies_bin() + " cv --model knn:k=10,weights=distance " + slip_h5().string() +
                     " --folds 4 --scheme paper --seed 1 --json " + (dir / "cv.json").string() + " --report " +
                     (dir / "rep").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("| true \\ predicted |"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("balanced accuracy"), std::string::npos);
  const auto j = nlohmann::json::parse(std::ifstream(dir / "cv.json"));
  EXPECT_EQ(j["folds"], 4);
  EXPECT_EQ(j["model"], "knn:k=10,weights=distance");
  EXPECT_GT(j["reading"]["balanced_accuracy"]["mean"].get<double>(), 0.8);
  EXPECT_EQ(j["reading"]["confusion_normalised_mean"].size(), 2u);
  EXPECT_EQ(j["per_fold"].size(), 4u);
  EXPECT_TRUE(fs::exists(dir / "rep" / "report.md"));
  EXPECT_TRUE(fs::exists(dir / "rep" / "cv.json"));
  EXPECT_GT(fs::file_size(dir / "rep" / "confusion.png"), 1000u);
  // plot confusion reads cv's own JSON, either level.
  for (const std::string level : {"reading", "episode"}) {
    const auto png = dir / ("cv_" + level + ".png");
    const auto p = run(plies_bin() + " plot confusion " + (dir / "cv.json").string() + " --level " + level + " -o " +
                       png.string());
    ASSERT_EQ(p.exit_code, 0) << p.output;
    EXPECT_GT(fs::file_size(png), 1000u);
  }
  // The same seed gives the same result; group k-fold runs too.
  const auto again = run(plies_bin() + " cv --model knn:k=10,weights=distance " + slip_h5().string() +
                         " --folds 4 --seed 1 --threads 1 --json " + (dir / "cv2.json").string());
  ASSERT_EQ(again.exit_code, 0) << again.output;
  const auto j2 = nlohmann::json::parse(std::ifstream(dir / "cv2.json"));
  EXPECT_EQ(j2["reading"]["balanced_accuracy"], j["reading"]["balanced_accuracy"]);
  const auto g = run(plies_bin() + " cv --model knn:k=3 " + slip_h5().string() +
                     " --scheme stratified-group-kfold --folds 3");
  EXPECT_EQ(g.exit_code, 0) << g.output;
}

TEST(CliClassical, TrainEvaluatePredict) {
  const auto dir = fresh_dir("train");
  const auto model = (dir / "knn.plies").string();
  auto r = run(plies_bin() + " train --model knn:k=10,weights=distance " + slip_h5().string() + " -o " + model);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("held out"), std::string::npos) << r.output;
  r = run(plies_bin() + " evaluate " + model + " " + slip_h5().string() + " --json " + (dir / "eval.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto j = nlohmann::json::parse(std::ifstream(dir / "eval.json"));
  EXPECT_GT(j["reading"]["balanced_accuracy"].get<double>(), 0.9);  // mostly its own training data
  r = run(plies_bin() + " plot confusion " + (dir / "eval.json").string() + " --level episode -o " +
          (dir / "eval.png").string());  // evaluate's JSON plots too
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_GT(fs::file_size(dir / "eval.png"), 1000u);
  // A negative cell is refused naming it (it was drawn).
  std::ofstream(dir / "neg.json") << R"({"classes": ["a", "b"], "confusion": [[1, -5], [0, 1]]})";
  r = run(plies_bin() + " plot confusion " + (dir / "neg.json").string() + " -o " + (dir / "neg.png").string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "plies: error: " + (dir / "neg.json").string() +
                          ": \"confusion\" row 0 cell 1 is -5, expected a count or a fraction (>= 0)\n");
  EXPECT_FALSE(fs::exists(dir / "neg.png"));
  // Data of one class: the other class has no accuracy ('-'; it printed 0.000).
  {
    const plies::Dataset slip = plies::read_dataset(slip_h5().string());
    plies::Dataset only = slip;
    only.readings.clear();
    only.labels.clear();
    only.reading_labels.clear();
    only.timestamps.clear();
    only.groups.clear();
    only.episode_meta.clear();
    only.episode_offsets = {0};
    for (std::size_t e = 0; e < slip.num_episodes(); ++e)
      if (slip.labels[e] == 0)
        only.add_episode(slip.reading(std::size_t(slip.episode_offsets[e])), slip.episode_length(e), 0);
    plies::write_dataset(only, (dir / "only0.h5").string());
  }
  r = run(plies_bin() + " evaluate " + model + " " + (dir / "only0.h5").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const plies::Dataset slip = plies::read_dataset(slip_h5().string());
  EXPECT_NE(r.output.find("| " + slip.classes[1] + " | 0 / 0 | - |"), std::string::npos) << r.output;
  r = run(plies_bin() + " predict " + model + " " + slip_h5().string() + " -o " + (dir / "pred.csv").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream f(dir / "pred.csv");
  std::string header, row;
  std::getline(f, header);
  EXPECT_EQ(header, "episode,index,predicted,p_0,p_1");
  std::getline(f, row);
  EXPECT_EQ(row.rfind("0,0,", 0), 0u) << row;
  int n = 1;
  while (std::getline(f, row)) ++n;
  EXPECT_EQ(n, 41100);
}

// The episode decision is one piece of code: predict --episodes decides every
// episode as evaluate does, under each --rule; an unknown rule is a usage error.
TEST(CliClassical, PredictEpisodesDecideAsEvaluateDoes) {
  const auto dir = fresh_dir("rules");
  const auto model = (dir / "knn.plies").string();
  auto r = run(plies_bin() + " train --model knn:k=10,weights=distance " + slip_h5().string() + " -o " + model +
               " --train-frac 0.5");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const plies::Dataset ds = plies::read_dataset(slip_h5().string());
  ASSERT_EQ(ds.episode_meta.size(), 1u);  // the labels file's "file" column
  for (const std::string rule : {"mode", "log-proba", "mean-proba", "last"}) {
    const auto ej = (dir / ("eval_" + rule + ".json")).string(), ec = (dir / ("ep_" + rule + ".csv")).string();
    r = run(plies_bin() + " evaluate " + model + " " + slip_h5().string() + " --rule " + rule + " --json " + ej);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_NE(r.output.find("(episodes, " + rule + ", 137)"), std::string::npos) << r.output;
    r = run(plies_bin() + " predict " + model + " " + slip_h5().string() + " -o " + (dir / "p.csv").string() +
            " --episodes " + ec + " --rule " + rule);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const auto j = nlohmann::json::parse(std::ifstream(ej));
    EXPECT_EQ(j["episode"]["rule"], rule);
    std::ifstream f(ec);
    std::string line;
    std::getline(f, line);
    EXPECT_EQ(line, "episode,label,decided,decided_name,rule,readings_voted,file");
    std::size_t i = 0;
    while (std::getline(f, line)) {
      ASSERT_LT(i, j["episodes"].size());
      const auto& o = j["episodes"][i++];
      const std::string want = std::to_string(o["episode"].get<int>()) + "," + std::to_string(o["label"].get<int>()) +
                               "," + std::to_string(o["vote"].get<int>()) + ",";
      EXPECT_EQ(line.rfind(want, 0), 0u) << rule << ": " << line << " against " << o.dump();
      // ... and ends with the recording it came from.
      EXPECT_EQ(line.substr(line.rfind(',') + 1), ds.episode_meta[0].text(o["episode"].get<std::size_t>())) << line;
      EXPECT_EQ(o["decisions"][rule], o["vote"]);
    }
    EXPECT_EQ(i, 137u) << rule;
  }
  r = run(plies_bin() + " evaluate " + model + " " + slip_h5().string() + " --rule majority");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("unknown rule 'majority' (known: mode, log-proba, mean-proba, last)"), std::string::npos)
      << r.output;
  EXPECT_EQ(count_lines(r.output), 1) << r.output;
}

// What the robot deploys: `plies run` votes over the last --vote 160
// predictions, evaluate over the whole episode. `evaluate --vote 160` gives
// run's episode decisions (simulated grasps: 340-360 labelled readings,
// longer than the vote).
TEST(CliClassical, EvaluateVoteDecidesAsPliesRunDoes) {
  const auto dir = fresh_dir("eval_vote");
  const auto data = (dir / "sim.h5").string(), model = (dir / "knn.plies").string();
  ASSERT_EQ(run(plies_bin() + " simulate -q --episodes-per-class 3 --seed 5 -o " + data).exit_code, 0);
  ASSERT_EQ(run(plies_bin() + " train --model knn:k=10 " + data + " --train-frac 1 -o " + model).exit_code, 0);
  const auto sim = (dir / "other.h5").string();
  ASSERT_EQ(run(plies_bin() + " simulate -q --episodes-per-class 3 --seed 6 -o " + sim).exit_code, 0);
  const auto whole = (dir / "eval_whole.json").string();
  ASSERT_EQ(run(plies_bin() + " evaluate " + model + " " + sim + " --rule mode --json " + whole).exit_code, 0);
  const auto w = nlohmann::json::parse(std::ifstream(whole));
  EXPECT_EQ(w["episode"]["vote"], "episode");
  for (const int m : {160, 40}) {
    const auto ej = (dir / ("eval" + std::to_string(m) + ".json")).string();
    const auto rj = (dir / ("run" + std::to_string(m) + ".json")).string();
    auto r = run(plies_bin() + " evaluate " + model + " " + sim + " --rule mode --vote " + std::to_string(m) +
                 " --json " + ej);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_NE(r.output.find("(episodes, mode, last " + std::to_string(m) + ", "), std::string::npos) << r.output;
    r = run(plies_bin() + " run --model " + model + " --replay " + sim + " --rate 50000 --vote " + std::to_string(m) +
            " --json " + rj);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    const auto e = nlohmann::json::parse(std::ifstream(ej)), j = nlohmann::json::parse(std::ifstream(rj));
    EXPECT_EQ(e["episode"]["vote"], m);
    EXPECT_EQ(j["episodes"], e["episodes"].size());
    // The same decisions, class by class: run's [true][vote] counts are evaluate's episode confusion.
    EXPECT_EQ(j["confusion_true_by_vote"], e["episode"]["confusion_counts"]) << m;
    // ... and over the last 40 they are not the whole episode's (so --vote is what is compared).
    if (m == 40) {
      std::size_t differ = 0;
      for (std::size_t i = 0; i < e["episodes"].size(); ++i) differ += e["episodes"][i]["vote"] != w["episodes"][i]["vote"];
      EXPECT_GT(differ, 0u);
    }
  }
  const auto r = run(plies_bin() + " evaluate " + model + " " + sim + " --vote 0");
  EXPECT_EQ(r.exit_code, 2) << r.output;
}

// cv --vote M reaches the deep folds as it reaches evaluate: the same seed
// trains the same models, so what differs between the two runs is the span voted over.
TEST(CliClassical, CvVoteReachesDeepFolds) {
  const auto dir = fresh_dir("cv_vote");
  const auto data = (dir / "sim.h5").string();
  ASSERT_EQ(run(plies_bin() + " simulate -q --episodes-per-class 3 --seed 5 -o " + data).exit_code, 0);
  const std::string cv = plies_bin() + " cv --model mlp " + data + " --scheme group-kfold --folds 2 --epochs 1 --rule mode";
  auto r = run(cv + " --vote 40 --json " + (dir / "last40.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("Episodes are decided over their last 40 labelled predictions"), std::string::npos) << r.output;
  r = run(cv + " --json " + (dir / "whole.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto a = nlohmann::json::parse(std::ifstream(dir / "last40.json"));
  const auto b = nlohmann::json::parse(std::ifstream(dir / "whole.json"));
  EXPECT_EQ(a["episode"]["vote"], 40);
  EXPECT_EQ(b["episode"]["vote"], "episode");
  EXPECT_EQ(a["reading"]["confusion_counts"], b["reading"]["confusion_counts"]);  // the same models
  std::size_t differ = 0;
  for (std::size_t f = 0; f < 2; ++f)
    for (std::size_t i = 0; i < a["per_fold"][f]["episodes"].size(); ++i)
      differ += a["per_fold"][f]["episodes"][i]["vote"] != b["per_fold"][f]["episodes"][i]["vote"];
  EXPECT_GT(differ, 0u);
  r = run(plies_bin() + " cv --model resnet18 " + data + " --vote 40");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--vote is for tactile models"), std::string::npos) << r.output;
}

TEST(CliClassical, BadInputIsOneLineError) {
  const auto dir = fresh_dir("bad");
  struct Case {
    std::string args;
    int code;
    std::string says;
  };
  const std::string data = slip_h5().string();
  const std::vector<Case> cases = {
      {"cv --model kmeans " + data, 2, "unknown model 'kmeans'"},
      {"cv --model knn:q=3 " + data, 2, "unknown parameter 'q'"},
      {"cv --model knn:k=x " + data, 2, "not an integer"},
      {"cv --model knn " + data + " --scheme bogus", 2, "unknown split scheme 'bogus'"},
      {"cv --model knn:k=50000 " + data + " --folds 2", 2, "larger than the training set"},
      {"cv --model knn " + data + " --group-column nope", 2, "no such per-episode column"},
      {"cv --model knn " + data + " --scheme group-kfold --folds 500", 2, "more than the 137 groups"},
      {"cv --model knn " + data + " --folds 0", 2, "--folds: must be a whole number in [1, 100000], not '0'"},
      {"cv --model knn " + (dir / "missing.h5").string(), 1, "missing.h5"},
      {"evaluate " + data + " " + data, 1, "not a plies model file"},
      {"train --model knn " + data + " --train-frac 1.5 -o " + (dir / "m.plies").string(), 2, "--train-frac"},
      {"train --model knn " + data + " --threads -1 -o " + (dir / "m.plies").string(), 2,
       "--threads: must be a whole number in [0, 1024], not '-1'"},
  };
  for (const auto& c : cases) {
    const bool json = c.args.rfind("train", 0) != 0;  // cv and evaluate take --json
    const auto r = run(plies_bin() + " " + c.args + (json ? " --json " + (dir / "out.json").string() : ""));
    EXPECT_EQ(r.exit_code, c.code) << c.args << "\n" << r.output;
    EXPECT_NE(r.output.find(c.says), std::string::npos) << c.args << "\n" << r.output;
    EXPECT_EQ(count_lines(r.output), 1) << c.args << "\n" << r.output;
    EXPECT_FALSE(fs::exists(dir / "out.json")) << c.args;
  }
}

std::string file_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), {});
}

// An output path that names an input is refused before any work, and the
// input is left as it was (these commands used to replace it).
TEST(CliClassical, NoCommandOverwritesItsInput) {
  const auto dir = fresh_dir("overwrite");
  const auto data = dir / "data.h5", model = dir / "knn.plies";
  fs::copy_file(slip_h5(), data);
  ASSERT_EQ(run(plies_bin() + " train --model knn " + data.string() + " -o " + model.string()).exit_code, 0);
  const std::string d = data.string(), m = model.string();
  const auto data_before = file_bytes(data), model_before = file_bytes(model);
  for (const std::string& args :
       {"train --model knn " + d + " -o " + d, "cv --model knn " + d + " --folds 2 --json " + d,
        "evaluate " + m + " " + d + " --json " + m, "predict " + m + " " + d + " -o " + d,
        "export " + m + " --format native -o " + m, "run --model " + m + " --replay " + d + " --json " + d,
        "trials --method feedback-tactile --layers 1 --trials 1 --model " + m + " --json " + m}) {
    const auto r = run(plies_bin() + " " + args);
    EXPECT_EQ(r.exit_code, 2) << args << "\n" << r.output;
    EXPECT_NE(r.output.find("is an input of this command"), std::string::npos) << args << "\n" << r.output;
    EXPECT_EQ(count_lines(r.output), 1) << args << "\n" << r.output;
  }
  EXPECT_EQ(file_bytes(data), data_before);
  EXPECT_EQ(file_bytes(model), model_before);
  // Files written into a folder count too: cv --report DIR onto DIR/cv.json.
  fs::copy_file(data, dir / "cv.json");
  const auto cv_json_before = file_bytes(dir / "cv.json");
  auto rc = run(plies_bin() + " cv --model knn " + (dir / "cv.json").string() + " --folds 2 --report " + dir.string());
  EXPECT_EQ(rc.exit_code, 2) << rc.output;
  EXPECT_EQ(file_bytes(dir / "cv.json"), cv_json_before);
  // An import's episode files are inputs whatever their extension.
  const auto rec = dir / "rec";
  fs::create_directories(rec);
  std::ofstream(rec / "a.dat") << "t,x\n0,1\n1,2\n";
  std::ofstream(rec / "b.dat") << "t,x\n0,5\n1,6\n";
  std::ofstream(rec / "labels.csv") << "file,k\na.dat,0\nb.dat,1\n";
  const auto a_before = file_bytes(rec / "a.dat");
  rc = run(plies_bin() + " import csv " + rec.string() + " --labels " + (rec / "labels.csv").string() +
           " --label-column k -o " + (rec / "a.dat").string());
  EXPECT_EQ(rc.exit_code, 2) << rc.output;
  EXPECT_EQ(file_bytes(rec / "a.dat"), a_before);
  // Two outputs of one command may not name one file either.
  const auto r = run(plies_bin() + " train --model mlp:hidden=4 " + d + " -o " + (dir / "x").string() +
                     " --metrics " + (dir / "x").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("-o and --metrics both name"), std::string::npos) << r.output;
}

TEST(CliClassical, ClassWithTooFewEpisodes) {
  // Three recordings: one of class 0, two of class 1.
  const auto dir = fresh_dir("few");
  fs::create_directories(dir / "seq");
  std::ofstream lab(dir / "seq" / "labels.csv");
  lab << "file,slip\n";
  const char* files[] = {"seq_000.csv", "seq_001.csv", "seq_002.csv"};
  const int labels[] = {0, 1, 1};
  for (int i = 0; i < 3; ++i) {
    fs::copy_file(slip_dir() + "/" + files[i], dir / "seq" / files[i]);
    lab << files[i] << "," << labels[i] << "\n";
  }
  lab.close();
  const auto h5 = (dir / "few.h5").string();
  ASSERT_EQ(run(plies_bin() + " import csv " + (dir / "seq").string() + " --labels " + (dir / "seq/labels.csv").string() +
                " --label-column slip -o " + h5).exit_code, 0);
  const auto r = run(plies_bin() + " cv --model knn " + h5 + " --folds 3");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("class '0' has 1 episode"), std::string::npos) << r.output;
  EXPECT_EQ(count_lines(r.output), 1) << r.output;
}

namespace {
// Imports the first n slip recordings with the given labels (a labels column
// of free text) into DIR/name.h5.
std::string import_labelled(const fs::path& dir, const std::string& name, const std::vector<std::string>& labels) {
  fs::create_directories(dir / name);
  std::ofstream lab(dir / name / "labels.csv");
  lab << "file,kind\n";
  for (std::size_t i = 0; i < labels.size(); ++i) {
    char file[32];
    std::snprintf(file, sizeof file, "seq_%03zu.csv", i);
    fs::copy_file(slip_dir() + "/" + file, dir / name / file);
    lab << file << "," << labels[i] << "\n";
  }
  lab.close();
  const auto h5 = (dir / (name + ".h5")).string();
  const auto r = run(plies_bin() + " import csv " + (dir / name).string() + " --labels " +
                     (dir / name / "labels.csv").string() + " --label-column kind --channels 'b1_*' -o " + h5);
  EXPECT_EQ(r.exit_code, 0) << r.output;
  return h5;
}
}  // namespace

// A class name that CSV must quote (a quote here; a comma alike) is quoted in
// predict's two files, so that a CSV reader sees one cell (RFC 4180).
TEST(CliClassical, PredictQuotesClassNamesThatNeedIt) {
  const auto dir = fresh_dir("quoted");
  const auto h5 = import_labelled(dir, "seq", {"5\"", "b", "5\"", "b"});
  const auto model = (dir / "knn.plies").string();
  auto r = run(plies_bin() + " train --model knn:k=1 " + h5 + " --train-frac 1 -o " + model);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run(plies_bin() + " predict " + model + " " + h5 + " -o " + (dir / "p.csv").string() + " --episodes " +
          (dir / "e.csv").string() + " --rule mode");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream p(dir / "p.csv"), e(dir / "e.csv");
  std::string line;
  std::getline(p, line);
  EXPECT_EQ(line, "episode,index,predicted,\"p_5\"\"\",p_b");
  std::getline(e, line);
  std::getline(e, line);
  EXPECT_EQ(line.rfind("0,0,0,\"5\"\"\",mode,", 0), 0u) << line;
}

// One class is nothing to tell apart: train and cv refuse it (cv scored it 1.000).
TEST(CliClassical, OneClassIsRefused) {
  const auto dir = fresh_dir("one_class");
  const auto h5 = import_labelled(dir, "seq", {"0", "0", "0"});
  for (const std::string& cmd : {"train --model knn " + h5 + " -o " + (dir / "m.plies").string(),
                                "cv --model knn " + h5 + " --folds 3"}) {
    const auto r = run(plies_bin() + " " + cmd);
    EXPECT_EQ(r.exit_code, 1) << cmd << ": " << r.output;
    EXPECT_EQ(r.output, "plies: error: " + h5 + ": every labelled reading is of class '0'; a classifier needs "
                        "labelled readings of at least 2 classes\n") << cmd;
  }
  EXPECT_FALSE(fs::exists(dir / "m.plies"));
  // A class in one episode cannot be both trained on and tested: the error names the file too.
  const auto few_dir = fresh_dir("one_of_a_class");
  const auto few = import_labelled(few_dir, "seq", {"0", "0", "1"});
  {  // the import says so (a typo in a label, most often), and goes on
    const auto again = run(plies_bin() + " import csv " + (few_dir / "seq").string() + " --labels " +
                           (few_dir / "seq" / "labels.csv").string() + " --label-column kind -o " +
                           (few_dir / "again.h5").string());
    EXPECT_EQ(again.exit_code, 0) << again.output;
    EXPECT_NE(again.output.find("plies import: note: class '1' has 1 episode (a typo in a label?"), std::string::npos)
        << again.output;
  }
  const auto r = run(plies_bin() + " cv --model knn " + few + " --scheme paper");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_EQ(r.output, "plies: error: " + few + ": class '1' has 1 episode group; the paper split needs at least 2 "
                      "per class (one to train, one to test) (grouped by episode)\n");
  // train's held-out share is that split: it says how to train without one.
  const auto t = run(plies_bin() + " train --model knn " + few + " -o " + (few_dir / "k.plies").string());
  EXPECT_EQ(t.exit_code, 1) << t.output;
  EXPECT_NE(t.output.find("the paper split needs at least 2 per class (one to train, one to test); --train-frac 1 "
                          "trains on every episode, with no held-out score\n"),
            std::string::npos)
      << t.output;
  EXPECT_FALSE(fs::exists(few_dir / "k.plies"));
}

// The model records its training data's rate; data at another rate is noted
// after the work by evaluate, predict and run for a deep model (its windows
// and state span time), not for a classical one (each reading alone).
TEST(CliClassical, DataAtAnotherRateIsNotedForADeepModel) {
  const auto dir = fresh_dir("rate");
  const auto knn = (dir / "knn.plies").string(), mlp = (dir / "mlp.plies").string();
  const auto slow = (dir / "slip50.h5").string();
  ASSERT_EQ(run(plies_bin() + " train --model knn " + slip_h5().string() + " --train-frac 1 -o " + knn).exit_code, 0);
  ASSERT_EQ(run(plies_bin() + " train --model mlp:hidden=4 --epochs 1 " + slip_h5().string() + " --train-frac 1 -o " + mlp)
                .exit_code,
            0);
  auto r = run(plies_bin() + " info " + mlp);
  EXPECT_NE(r.output.find("rate       trained on readings at 100 Hz"), std::string::npos) << r.output;
  r = run(plies_bin() + " evaluate " + mlp + " " + slip_h5().string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_EQ(r.output.find("note"), std::string::npos) << r.output;  // the same rate: nothing said
  plies::Dataset ds = plies::read_dataset(slip_h5().string());
  ds.rate_hz = 50;
  plies::write_dataset(ds, slow);
  const std::string said = mlp + " was trained on readings at 100 Hz, " + slow + " is at 50 Hz";
  r = run(plies_bin() + " evaluate " + mlp + " " + slow);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("plies evaluate: note: " + said), std::string::npos) << r.output;
  r = run(plies_bin() + " predict " + mlp + " " + slow + " -o " + (dir / "p.csv").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("plies predict: note: " + said), std::string::npos) << r.output;
  r = run(plies_bin() + " run --model " + mlp + " --replay " + slow + " --rate 2000 --duration 0.2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("plies run: note: " + said), std::string::npos) << r.output;
  // A kNN reads each reading alone: no note.
  for (const std::string& cmd : {" evaluate " + knn + " " + slow, " run --model " + knn + " --replay " + slow +
                                                                  " --rate 2000 --duration 0.2"}) {
    r = run(plies_bin() + cmd);
    ASSERT_EQ(r.exit_code, 0) << r.output;
    EXPECT_EQ(r.output.find("note: "), std::string::npos) << cmd << ": " << r.output;
  }
}
