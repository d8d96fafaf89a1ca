// plies import reskin-dir|csv: recordings on disk -> a plies dataset file.
#include <strings.h>

#include <algorithm>
#include <cstdio>
#include <cmath>
#include <numeric>
#include <string>
#include <vector>

#include "cli/commands.hpp"
#include "datasets/importers.hpp"
#include "src/atomic_file.hpp"
#include "src/hdf5_store.hpp"

namespace plies::cli {

namespace {
// "a,b,c" -> {a, b, c}; an empty name (",", "a,", "a,,b") is a usage error.
// Names separated by commas; spaces around each are dropped ("a, b" is a and
// b: the label ' b' had been unknown).
std::vector<std::string> comma_list(const std::string& flag, const std::string& text) {
  std::vector<std::string> out;
  for (std::size_t b = 0;;) {
    const std::size_t e = std::min(text.find(',', b), text.size());
    std::size_t lo = b, hi = e;
    while (lo < hi && text[lo] == ' ') ++lo;
    while (hi > lo && text[hi - 1] == ' ') --hi;
    out.push_back(text.substr(lo, hi - lo));
    if (out.back().empty())
      throw UsageError(flag + " '" + text + "': expected names separated by commas, with none empty");
    if (e == text.size()) return out;
    b = e + 1;
  }
}
}  // namespace

static void report(const Dataset& ds, const std::string& out) {
  // The labelled share, when some readings are outside the grasp (reskin's 0, --labelled-column).
  const std::vector<std::size_t> sizes = labelled_sizes(ds);
  const std::string labelled =
      ds.reading_labels.empty()
          ? ""
          : " (" + std::to_string(std::accumulate(sizes.begin(), sizes.end(), std::size_t(0))) + " labelled)";
  std::printf("wrote %s: %s, %s%s, %s, %s, %g Hz\n", out.c_str(), count_of((long long)ds.num_episodes(), "episode").c_str(),
              count_of((long long)ds.num_readings(), "reading").c_str(), labelled.c_str(),
              count_of((long long)ds.num_channels(), "channel").c_str(),
              count_of((long long)ds.num_classes(), "class", "classes").c_str(), ds.rate_hz);
  // What is legal but is most often a slip in the labels or the files: said, not refused.
  const ClassCounts counts = count_classes(ds);
  for (std::size_t k = 0; k < ds.num_classes(); ++k)
    if (counts.episodes[k] < 2)
      std::fprintf(stderr,
                   "plies import: note: class '%s' has %s (a typo in a label? cross-validation needs at least 2 "
                   "per class)\n",
                   ds.classes[k].c_str(), count_of((long long)counts.episodes[k], "episode").c_str());
  std::size_t single = 0, first_single = 0;
  for (std::size_t e = ds.num_episodes(); e-- > 0;)
    if (ds.episode_length(e) == 1) ++single, first_single = e;
  if (single)
    std::fprintf(stderr, "plies import: note: %s of one reading (the first: episode %zu)\n",
                 count_of((long long)single, "episode").c_str(), first_single);
  // Episodes with no labelled reading (--labelled-column all 0, reskin's label 0 throughout).
  const std::vector<std::size_t> none = unlabelled_episodes(sizes);
  if (!none.empty())
    std::fprintf(stderr, "plies import: note: %s of %zu with no labelled reading (train, cv and evaluate leave them "
                         "out; the first: episode %zu)\n",
                 count_of((long long)none.size(), "episode").c_str(), ds.num_episodes(), none.front());
  if (!ds.frames.empty())
    std::printf("frames: %zu of %d x %d (%.1f KiB each), %g fps, crop %d around (%g, %g)\n", ds.frames.size(),
                ds.frames.width, ds.frames.height, double(ds.frames.encoded.size()) / 1024.0 / double(ds.frames.size()),
                ds.frames.fps, ds.frames.crop, ds.frames.sensor_x, ds.frames.sensor_y);
}

// --frames and its companions (datasets/importers.hpp, FrameImportOptions).
static void add_frame_options(CLI::App* sub, FrameImportOptions& f, const char* layout) {
  auto* o = sub->add_option("--frames", f.dir, std::string("Folder of camera frames (PNG or JPEG), one folder per episode: ") +
                                                   layout + ". Names carry the frame's time in s (0.125.png) or an index "
                                                   "(frame_0012.png, with --frames-fps)");
  o->check(non_empty_path());
  sub->add_option("--frames-fps", f.fps, "Frames in name order at this rate (frame k at --frames-start + k / fps); "
                                         "0 = each name is the frame's time in seconds")
      ->capture_default_str()
      ->check(finite_number(0))
      ->needs(o);
  sub->add_option("--frames-start", f.start_s, "With --frames-fps: time of each episode's first frame (s)")
      ->capture_default_str()
      ->check(finite_number(0))
      ->needs(o);
  sub->add_option("--sensor-x", f.sensor_x, "Sensor pixel column in the frames (the crop's centre); default the centre")
      ->check(finite_number(0))
      ->needs(o);
  sub->add_option("--sensor-y", f.sensor_y, "Sensor pixel row in the frames; default the centre")->check(finite_number(0))->needs(o);
  sub->add_option("--crop", f.crop, "Side of the square crop around the sensor (pixels); default 3/4 of the frame height")
      ->check(whole_number(1, 65536))
      ->needs(o);
}

void add_import(CLI::App& app) {
  auto* imp = app.add_subcommand("import", "Import recordings into a plies dataset (HDF5).\n"
                                           "Examples:\n"
                                           "  plies import reskin-dir recordings/ -o gray.h5\n"
                                           "  plies import csv build/data/eflesh/slip --labels build/data/eflesh/slip/labels.csv "
                                           "--label-column slip -o slip.h5");
  imp->require_subcommand(1);

  {
    auto* sub = imp->add_subcommand("reskin-dir",
                                    "The reference work's layout: DIR/<class>/<episode>/reskin_data_cmd.csv\n"
                                    "(no header; 15 magnetometer columns, label = layers + 1, one more column).\n"
                                    "Examples:\n"
                                    "  plies import reskin-dir recordings/ -o gray.h5\n"
                                    "  plies import reskin-dir recordings/ --frames webcam/ --frames-fps 30 -o gray_cam.h5");
    auto dir = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    auto opt = std::make_shared<ReskinDirOptions>();
    sub->add_option("DIR", *dir, "Folder with one folder per class")->required();
    sub->add_option("-o,--output", *out, "Dataset file to write (.h5)")->check(dataset_path())->required();
    sub->add_option("--rate", opt->rate_hz, "Sampling rate in Hz")->capture_default_str()->check(finite_number(0, true));
    sub->add_option("--file", opt->file_name, "Episode file name inside each episode folder")->capture_default_str();
    add_frame_options(sub, opt->frames, "FRAMES/<class folder>/<episode folder>/");
    sub->callback([=] {
      std::vector<std::string> read;  // checked before anything is written
      ReskinDirOptions o = *opt;
      o.files_read = &read;
      const Dataset ds = import_reskin_dir(*dir, o);
      check_outputs_spare_inputs({{"-o", *out}}, read);
      write_dataset(ds, *out);
      report(ds, *out);
    });
  }
  {
    auto* sub = imp->add_subcommand("csv",
                                    "One CSV per episode (header row) plus a labels file mapping file name to label.\n"
                                    "Example: plies import csv build/data/eflesh/slip --labels "
                                    "build/data/eflesh/slip/labels.csv --label-column slip -o slip.h5\n"
                                    "(build/data/ holds the real recordings of data/*.tar.xz, unpacked by cmake)");
    auto dir = std::make_shared<std::string>();
    auto out = std::make_shared<std::string>();
    auto opt = std::make_shared<CsvDirOptions>();
    sub->add_option("DIR", *dir, "Folder of episode CSV files")->required();
    sub->add_option("--labels", opt->labels_file, "CSV with a header: file name column and label column")
        ->required();
    sub->add_option("--label-column", opt->label_column, "Column of the labels file holding the label")->required();
    sub->add_option("--file-column", opt->file_column, "Column of the labels file naming the episode file")
        ->capture_default_str();
    // One argument each, split here: CLI11's list options go on taking the
    // arguments after them (DIR as a pattern) and drop empty names silently.
    auto channels = std::make_shared<std::string>(), classes = std::make_shared<std::string>();
    sub->add_option("--channels", *channels,
                    "Glob patterns over header names to keep as channels, comma-separated (e.g. 'b1_*'); default: all");
    sub->add_option("--classes", *classes, "Class names in order (comma-separated); other labels are errors");
    auto exclude = std::make_shared<std::string>();
    sub->add_option("--exclude", *exclude,
                    "Glob patterns over DIR's file names that are not episodes, comma-separated (e.g. "
                    "'labels_*.csv,notes.csv'); every other CSV there needs a label");
    sub->add_option("--time-column", opt->time_column,
                    "Header column of each reading's time in seconds (e.g. Unix time): stored as the timestamps, "
                    "from each episode's first reading, not as a channel");
    sub->add_option("--labelled-column", opt->labelled_column,
                    "Header column of 0/1 in each episode CSV: 1 marks a reading of the labelled grasp (it carries the "
                    "episode's label), 0 one outside it (the approach, the release: unlabelled, as plies simulate "
                    "marks them); not a channel. Default: every reading has its episode's label");
    sub->add_option("--rate", opt->rate_hz, "Sampling rate in Hz")->capture_default_str()->check(finite_number(0, true));
    sub->add_option("-o,--output", *out, "Dataset file to write (.h5)")->check(dataset_path())->required();
    add_frame_options(sub, opt->frames, "FRAMES/<episode file stem>/ (e.g. FRAMES/seq_002/ for seq_002.csv)");
    sub->callback([=] {
      std::vector<std::string> read;  // checked before anything is written
      CsvDirOptions o = *opt;
      if (sub->count("--channels")) o.channel_patterns = comma_list("--channels", *channels);
      if (sub->count("--classes")) o.classes = comma_list("--classes", *classes);
      if (sub->count("--exclude")) o.exclude_patterns = comma_list("--exclude", *exclude);
      o.files_read = &read;
      const Dataset ds = import_csv_dir(*dir, o);
      check_outputs_spare_inputs({{"-o", *out}}, read);
      write_dataset(ds, *out);
      report(ds, *out);
      // The rate replay, the drift tracker and the dataset's readers use is
      // --rate's: said when the time column disagrees (a 250 Hz recording
      // kept 100 Hz without a word).
      if (!ds.timestamps.empty()) {
        std::vector<double> steps;
        for (std::size_t e = 0; e < ds.num_episodes(); ++e)
          for (auto i = std::size_t(ds.episode_offsets[e]) + 1; i < std::size_t(ds.episode_offsets[e + 1]); ++i)
            if (ds.timestamps[i] > ds.timestamps[i - 1]) steps.push_back(ds.timestamps[i] - ds.timestamps[i - 1]);
        if (!steps.empty()) {
          std::nth_element(steps.begin(), steps.begin() + long(steps.size() / 2), steps.end());
          const double hz = 1.0 / steps[steps.size() / 2];
          if (std::fabs(hz - ds.rate_hz) > 0.1 * ds.rate_hz)
            std::fprintf(stderr,
                         "plies import: note: the time column's median step is %.4g s (%.4g Hz), --rate says %g Hz "
                         "(what plies run --replay and the drift tracker use): give --rate %.4g if that is the "
                         "recording's rate\n",
                         1.0 / hz, hz, ds.rate_hz, hz);
        }
      }
      // A clock read as a sensor value is a feature that tells episodes apart by when they were recorded.
      if (o.time_column.empty())
        for (const auto& c : ds.channels)
          for (const char* clock : {"t", "time", "timestamp", "time_s", "ts", "stamp"})
            if (::strcasecmp(c.c_str(), clock) == 0)
              std::fprintf(stderr,
                           "plies import: note: column '%s' is imported as a channel; if it is the time, "
                           "--time-column %s stores it as the timestamps instead\n",
                           c.c_str(), c.c_str());
    });
  }
}

}  // namespace plies::cli
