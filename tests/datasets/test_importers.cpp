// Importers: the real eFlesh slip recordings, the ReSkin layout, and every
// kind of bad input (each must name file, line and column and write nothing).
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "datasets/frames.hpp"
#include "datasets/importers.hpp"
#include "src/error.hpp"

namespace fs = std::filesystem;
using namespace plies;

namespace {

const std::string kSlip = std::string(PLIES_DATA_DIR) + "/eflesh/slip";

fs::path fresh_dir(const std::string& name) {
  auto d = fs::temp_directory_path() / ("plies_import_" + std::to_string(::getpid())) / name;
  fs::remove_all(d);
  fs::create_directories(d);
  return d;
}

void write(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}

std::string reskin_row(int label, float base = 100.f) {
  std::string s;
  for (int c = 0; c < 15; ++c) s += std::to_string(base + float(c)) + ",";
  return s + std::to_string(label) + ",0.5\n";
}

// A tiny valid ReSkin tree: 2 classes x 2 episodes x 3 readings.
fs::path reskin_tree(const std::string& name) {
  const auto root = fresh_dir(name);
  for (int layers = 0; layers < 2; ++layers)
    for (int ep = 0; ep < 2; ++ep) {
      std::string text;
      for (int r = 0; r < 3; ++r) text += reskin_row(layers + 1, float(layers * 50 + ep));
      write(root / (std::to_string(layers) + "cloth") / ("ep" + std::to_string(ep)) / "reskin_data_cmd.csv", text);
    }
  return root;
}

// A tiny valid CSV-dir tree: 3 episodes, 2 channels + 1 ignored column.
fs::path csv_tree(const std::string& name) {
  const auto root = fresh_dir(name);
  write(root / "a.csv", "x,y,t\n1,2,0\n3,4,1\n");
  write(root / "b.csv", "x,y,t\n5,6,0\n");
  write(root / "c.csv", "x,y,t\n7,8,0\n9,10,1\n");
  write(root / "labels.csv", "file,kind,cloth\na.csv,up,gray\nb.csv,down,white\nc.csv,up,gray\n");
  return root;
}

// Expects `f` to throw plies::Error whose message contains every fragment.
template <class F>
void expect_error(F&& f, std::initializer_list<std::string> fragments) {
  try {
    f();
    ADD_FAILURE() << "expected plies::Error";
  } catch (const Error& e) {
    const std::string msg = e.what();
    EXPECT_EQ(msg.find('\n'), std::string::npos) << "message must be one line: " << msg;
    for (const auto& frag : fragments) EXPECT_NE(msg.find(frag), std::string::npos) << "'" << frag << "' not in: " << msg;
  }
}

CsvDirOptions csv_opts(const fs::path& root) {
  CsvDirOptions o;
  o.labels_file = (root / "labels.csv").string();
  o.label_column = "kind";
  o.channel_patterns = {"x", "y"};
  return o;
}

}  // namespace

TEST(ImportCsv, RealSlipRecordings) {
  CsvDirOptions o;
  o.labels_file = kSlip + "/labels.csv";
  o.label_column = "slip";
  const Dataset ds = import_csv_dir(kSlip, o);
  EXPECT_EQ(ds.num_episodes(), 137u);
  EXPECT_EQ(ds.num_readings(), 41100u);
  EXPECT_EQ(ds.num_channels(), 30u);
  ASSERT_EQ(ds.classes, (std::vector<std::string>{"0", "1"}));
  const auto counts = count_classes(ds);
  EXPECT_EQ(counts.episodes, (std::vector<std::size_t>{34, 103}));
  EXPECT_EQ(ds.channels.front(), "b0_m0_x");
  EXPECT_EQ(ds.channels.back(), "b1_m4_z");
  EXPECT_FLOAT_EQ(ds.readings[0], 1035.6f);  // seq_000.csv, first cell
  ASSERT_NE(ds.meta("file"), nullptr);
  EXPECT_EQ(ds.meta("file")->texts[0], "seq_000.csv");
}

TEST(ImportCsv, ChannelPatternSelectsOneBoard) {
  CsvDirOptions o;
  o.labels_file = kSlip + "/labels.csv";
  o.label_column = "slip";
  o.channel_patterns = {"b1_*"};
  const Dataset ds = import_csv_dir(kSlip, o);
  EXPECT_EQ(ds.num_channels(), 15u);
  EXPECT_EQ(ds.channels.front(), "b1_m0_x");
}

TEST(ImportCsv, StringLabelsAndMetadata) {
  const auto root = csv_tree("ok");
  const Dataset ds = import_csv_dir(root.string(), csv_opts(root));
  EXPECT_EQ(ds.classes, (std::vector<std::string>{"down", "up"}));
  EXPECT_EQ(ds.labels, (std::vector<int32_t>{1, 0, 1}));
  EXPECT_EQ(ds.num_channels(), 2u);
  EXPECT_EQ(ds.readings, (std::vector<float>{1, 2, 3, 4, 5, 6, 7, 8, 9, 10}));
  ASSERT_NE(ds.meta("cloth"), nullptr);
  EXPECT_EQ(ds.meta("cloth")->texts[1], "white");
}

// --labelled-column: a 0/1 column marks each reading inside (1, the
// episode's label) or outside (0, unlabelled) the labelled grasp, and is
// not a channel; a value other than 0 or 1 names its file, line and column.
TEST(ImportCsv, LabelledColumnMarksTheGraspReadings) {
  const auto root = csv_tree("labelled");
  write(root / "a.csv", "x,y,t,g\n1,2,0,0\n3,4,1,1\n");
  write(root / "b.csv", "x,y,t,g\n5,6,0,1\n");
  write(root / "c.csv", "x,y,t,g\n7,8,0,1\n9,10,1,0\n");
  auto o = csv_opts(root);
  o.channel_patterns.clear();
  o.time_column = "t";
  o.labelled_column = "g";
  const Dataset ds = import_csv_dir(root.string(), o);
  EXPECT_EQ(ds.channels, (std::vector<std::string>{"x", "y"}));
  EXPECT_EQ(ds.reading_labels, (std::vector<int32_t>{kUnlabelled, 1, 0, 1, kUnlabelled}));  // a, c up (1), b down (0)
  EXPECT_EQ(ds.labelled_range(0), (std::pair<std::size_t, std::size_t>{1, 2}));

  // Every reading marked 1: the episode labels say it all, as without the column.
  write(root / "a.csv", "x,y,t,g\n1,2,0,1\n3,4,1,1\n");
  write(root / "c.csv", "x,y,t,g\n7,8,0,1\n9,10,1,1\n");
  EXPECT_TRUE(import_csv_dir(root.string(), o).reading_labels.empty());

  write(root / "c.csv", "x,y,t,g\n7,8,0,1\n9,10,1,yes\n");
  expect_error([&] { import_csv_dir(root.string(), o); }, {"c.csv:3", "column 4 (g)", "'yes' is not 0 or 1"});
  o.labelled_column = "grasp";
  expect_error([&] { import_csv_dir(root.string(), o); }, {"a.csv:1", "no column 'grasp' (--labelled-column"});
  o.labelled_column = "t";
  EXPECT_THROW(import_csv_dir(root.string(), o), UsageError);
}

// --time-column: the clock is the timestamps (seconds from each episode's
// first reading, in double: Unix time in a float channel lost its
// milliseconds and read as a constant), not a channel.
TEST(ImportCsv, TimeColumnFillsTheTimestamps) {
  const auto root = csv_tree("time");
  write(root / "a.csv", "x,y,t\n1,2,1700000000.25\n3,4,1700000000.5\n");
  auto o = csv_opts(root);
  o.channel_patterns.clear();  // every column but the time
  o.time_column = "t";
  const Dataset ds = import_csv_dir(root.string(), o);
  EXPECT_EQ(ds.channels, (std::vector<std::string>{"x", "y"}));
  EXPECT_EQ(ds.timestamps, (std::vector<double>{0, 0.25, 0, 0, 1}));
}

TEST(ImportCsv, BadInputsNameTheirPlace) {
  {
    const auto root = csv_tree("missing");
    fs::remove(root / "b.csv");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); }, {"labels.csv:3", "b.csv", "does not exist"});
  }
  {
    const auto root = csv_tree("columns");
    write(root / "c.csv", "x,y,t\n7,8,0\n9,10\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); }, {"c.csv:3", "2 columns, expected 3"});
  }
  {
    const auto root = csv_tree("nonnumeric");
    write(root / "a.csv", "x,y,t\n1,2,0\n3,oops,1\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); }, {"a.csv:3", "column 2 (y)", "'oops'"});
  }
  {
    const auto root = csv_tree("nan");
    write(root / "a.csv", "x,y,t\n1,NaN,0\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); }, {"a.csv:2", "column 2 (y)", "not finite"});
  }
  {
    const auto root = csv_tree("empty");
    write(root / "b.csv", "x,y,t\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); }, {"b.csv", "empty episode"});
  }
  {
    const auto root = csv_tree("unknown_label");
    auto o = csv_opts(root);
    o.classes = {"up"};
    expect_error([&] { import_csv_dir(root.string(), o); }, {"labels.csv:3", "unknown label 'down'"});
  }
  {
    const auto root = csv_tree("unlabelled_file");
    write(root / "d.csv", "x,y,t\n1,1,1\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); }, {"d.csv", "no label", "--exclude 'd.csv'"});
    // A second labels file beside the episodes is named as not an episode;
    // the episodes import as before, and a labelled file cannot be excluded.
    auto o = csv_opts(root);
    o.exclude_patterns = {"?.csv.bak", "d*.csv"};
    const Dataset ds = import_csv_dir(root.string(), o);
    EXPECT_EQ(ds.num_episodes(), 3u);
    o.exclude_patterns = {"a.csv"};
    expect_error([&] { import_csv_dir(root.string(), o); }, {"labels.csv:2", "'a.csv' is labelled here and matches --exclude"});
  }
  {
    const auto root = csv_tree("no_column");
    auto o = csv_opts(root);
    o.label_column = "slip";
    expect_error([&] { import_csv_dir(root.string(), o); }, {"labels.csv:1", "no column 'slip'"});
  }
  {
    const auto root = csv_tree("header");
    write(root / "c.csv", "x,z,t\n7,8,0\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); },
                 {"c.csv:1", "header differs", "a.csv): 3 columns, the first episode's 3; lacks 'y'; has 'z' beside them"});
    write(root / "c.csv", "x,t\n7,0\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); },
                 {"c.csv:1", "2 columns, the first episode's 3; lacks 'y'"});
    write(root / "c.csv", "y,x,t\n7,8,0\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); }, {"the same columns in another order"});
    write(root / "c.csv", "x,y,t,x\n7,8,0,9\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); },
                 {"c.csv:1", "4 columns, the first episode's 3; 'x' 2 times against 1"});
  }
  {
    const auto root = csv_tree("pandas_index");  // to_csv without index=False: an unnamed first column
    write(root / "a.csv", ",x,y,t\n0,1,2,0\n1,3,4,1\n");
    auto o = csv_opts(root);
    o.channel_patterns.clear();
    expect_error([&] { import_csv_dir(root.string(), o); }, {"a.csv:1", "column 1 has an empty name (a pandas index?"});
  }
  {
    const auto root = csv_tree("semicolons");
    write(root / "labels.csv", "file;kind\na.csv;up\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); },
                 {"labels.csv:1", "no column 'file'", "the header is one column: plies reads comma-separated files"});
  }
  {
    const auto root = csv_tree("upper_case");  // E.CSV had been skipped without a word
    write(root / "E.CSV", "x,y,t\n1,1,1\n");
    expect_error([&] { import_csv_dir(root.string(), csv_opts(root)); }, {"E.CSV", "no label"});
  }
  {
    const auto root = csv_tree("time_backwards");
    write(root / "c.csv", "x,y,t\n7,8,2\n9,10,1\n");
    auto o = csv_opts(root);
    o.time_column = "t";
    expect_error([&] { import_csv_dir(root.string(), o); }, {"c.csv:3", "column 3 (t): 1 is before the previous"});
    o.time_column = "clock";
    expect_error([&] { import_csv_dir(root.string(), o); }, {"a.csv:1", "no column 'clock' (--time-column; columns: x, y, t)"});
  }
  expect_error([&] { import_csv_dir("/nonexistent/plies", csv_opts("/nonexistent/plies")); }, {"/nonexistent/plies"});
}

TEST(ImportReskin, ClassFromLabelColumn) {
  const auto root = reskin_tree("ok");
  const Dataset ds = import_reskin_dir(root.string());
  EXPECT_EQ(ds.num_episodes(), 4u);
  EXPECT_EQ(ds.num_readings(), 12u);
  EXPECT_EQ(ds.num_channels(), 15u);
  EXPECT_EQ(ds.classes, (std::vector<std::string>{"0 layers", "1 layer"}));
  EXPECT_EQ(ds.labels, (std::vector<int32_t>{0, 0, 1, 1}));
  EXPECT_EQ(ds.rate_hz, 400.0);
  EXPECT_TRUE(ds.reading_labels.empty());
  EXPECT_EQ(ds.meta("class_folder")->texts[2], "1cloth");
}

TEST(ImportReskin, LabelZeroMarksUnlabelledReadings) {
  const auto root = reskin_tree("unlabelled");
  write(root / "1cloth" / "ep0" / "reskin_data_cmd.csv", reskin_row(0) + reskin_row(2) + reskin_row(2));
  const Dataset ds = import_reskin_dir(root.string());
  ASSERT_EQ(ds.reading_labels.size(), 12u);
  EXPECT_EQ(ds.reading_labels[6], kUnlabelled);
  EXPECT_EQ(ds.reading_labels[7], 1);
}

TEST(ImportReskin, BadInputsNameTheirPlace) {
  {
    const auto root = reskin_tree("missing");
    fs::remove(root / "0cloth" / "ep1" / "reskin_data_cmd.csv");
    expect_error([&] { import_reskin_dir(root.string()); }, {"0cloth/ep1/reskin_data_cmd.csv", "missing"});
  }
  {
    const auto root = reskin_tree("columns");
    write(root / "1cloth" / "ep1" / "reskin_data_cmd.csv", reskin_row(2) + "1,2,3\n");
    expect_error([&] { import_reskin_dir(root.string()); }, {"ep1/reskin_data_cmd.csv:2", "3 columns, expected 17"});
  }
  {
    const auto root = reskin_tree("nan");
    std::string row = reskin_row(2);
    row.replace(0, row.find(','), "nan");
    write(root / "1cloth" / "ep1" / "reskin_data_cmd.csv", reskin_row(2) + row);
    expect_error([&] { import_reskin_dir(root.string()); }, {"reskin_data_cmd.csv:2", "column 1 (m0_x)", "not finite"});
  }
  {
    const auto root = reskin_tree("empty");
    write(root / "1cloth" / "ep1" / "reskin_data_cmd.csv", "");
    expect_error([&] { import_reskin_dir(root.string()); }, {"ep1/reskin_data_cmd.csv", "empty episode"});
  }
  {
    const auto root = reskin_tree("mixed");
    write(root / "1cloth" / "ep1" / "reskin_data_cmd.csv", reskin_row(2) + reskin_row(3));
    expect_error([&] { import_reskin_dir(root.string()); }, {"reskin_data_cmd.csv:2", "differs"});
  }
  {
    const auto root = reskin_tree("badlabel");
    write(root / "1cloth" / "ep1" / "reskin_data_cmd.csv", reskin_row(-3));
    expect_error([&] { import_reskin_dir(root.string()); }, {"reskin_data_cmd.csv:1", "label"});
  }
}

// Frames beside a ReSkin tree mirror its layout: FRAMES/<class>/<episode>/.
TEST(ImportReskin, FramesFolderMirrorsTheEpisodeFolders) {
  const auto root = reskin_tree("reskin_frames");
  const auto frames = fresh_dir("reskin_frames_img");
  plies::Image im;
  im.width = 16;
  im.height = 12;
  im.bgr.assign(16 * 12 * 3, 128);
  for (const char* cls : {"0cloth", "1cloth"})
    for (const char* ep : {"ep0", "ep1"}) {
      fs::create_directories(frames / cls / ep);
      for (const char* name : {"frame_0.png", "frame_1.png"}) write_png(im, (frames / cls / ep / name).string());
    }
  ReskinDirOptions o;
  o.frames.dir = frames.string();
  o.frames.fps = 400;  // frame k at k / 400 s: reading k
  const Dataset ds = import_reskin_dir(root.string(), o);
  ASSERT_EQ(ds.frames.size(), 8u);
  EXPECT_EQ(ds.frames.width, 16);
  EXPECT_EQ(ds.frames.crop, 9);  // 3/4 of the height
  for (std::size_t e = 0; e < 4; ++e) {
    EXPECT_EQ(ds.frames.episode_frames(e), 2u);
    EXPECT_EQ(ds.frames.reading[2 * e], ds.episode_offsets[e]);
    EXPECT_EQ(ds.frames.reading[2 * e + 1], ds.episode_offsets[e] + 1);
  }
  fs::remove_all(frames / "1cloth" / "ep1");
  expect_error([&] { import_reskin_dir(root.string(), o); }, {"1cloth/ep1", "no frames folder for episode 1cloth/ep1"});
}
