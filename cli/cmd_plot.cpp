// plies plot episodes data.h5 -o DIR: the 15 channels of one episode per
// class over time (like the reference work's Figure 3.2), as PNG files.
// plies plot frames a.h5 [b.h5 ...] -o DIR: a contact sheet of camera frames
// (like its Figure 3.3). plies plot confusion: a heatmap.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "datasets/frames.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/plot.hpp"

namespace plies::cli {

namespace {

struct EpisodePlotOptions {
  std::string data, out_dir;
  int nth = 0;       // which episode of each class (0 = first)
  bool raw = false;  // absolute values instead of the change from the episode's start
};

// -o DIR is made (with its parents) once the inputs have been read, so a bad
// input leaves no empty folder behind.
void make_output_directory(const std::string& dir) {
  std::error_code ec;
  std::filesystem::create_directories(dir, ec);
  if (ec || !std::filesystem::is_directory(dir))
    throw Error(dir + ": cannot create the output directory (" + (ec ? ec.message() : "a file of that name exists") + ")");
}

// File-name friendly class name: "2 layers" -> "2_layers".
std::string slug(std::string s) {
  for (auto& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

void plot_episodes(const EpisodePlotOptions& o) {
  const Dataset ds = read_dataset(o.data);
  // The --nth episode of each class (num_episodes: that class has fewer),
  // found first, so that a --nth no class reaches is one error and no files.
  std::vector<std::size_t> chosen(ds.num_classes(), ds.num_episodes()), count(ds.num_classes(), 0);
  for (std::size_t i = 0; i < ds.num_episodes(); ++i) {
    const auto k = std::size_t(ds.labels[i]);
    if (int(count[k]++) == o.nth) chosen[k] = i;
  }
  const std::size_t most = count.empty() ? 0 : *std::max_element(count.begin(), count.end());
  if (most <= std::size_t(o.nth))  // --nth is checked >= 0
    throw Error(o.data + ": no class has an episode " + std::to_string(o.nth) +
                " (--nth counts from 0; the most episodes of one class: " + std::to_string(most) + ")");
  make_output_directory(o.out_dir);
  const std::size_t C = ds.num_channels();
  // A magnetometer is drawn per chip as the change from its approach; other
  // channels as they are (their start is no rest state).
  const plot::ChannelLayout layout = plot::channel_panels(ds.channels);
  const bool relative = layout.magnetometer && !o.raw;
  const std::string tag = ds.is_simulated() ? " [simulated]" : "";
  std::vector<plot::Panel> overview;
  for (std::size_t k = 0; k < ds.num_classes(); ++k) {
    const std::size_t e = chosen[k];
    if (e == ds.num_episodes()) {
      std::fprintf(stderr, "plies plot: no episode %d of class '%s'; skipped\n", o.nth, ds.classes[k].c_str());
      continue;
    }
    const std::size_t b = std::size_t(ds.episode_offsets[e]), n = ds.episode_length(e);
    // Baseline: mean of the first 0.25 s (the approach, no contact).
    const std::size_t nb = std::max<std::size_t>(1, std::min(n, std::size_t(0.25 * ds.rate_hz)));
    std::vector<double> base(C, 0.0);
    if (relative)
      for (std::size_t i = 0; i < nb; ++i)
        for (std::size_t c = 0; c < C; ++c) base[c] += ds.reading(b + i)[c] / double(nb);
    std::vector<double> t(n);
    for (std::size_t i = 0; i < n; ++i) t[i] = ds.timestamps.empty() ? double(i) / ds.rate_hz : ds.timestamps[b + i];
    // Labelled grasp span, for the title.
    double g0 = -1, g1 = -1;
    if (!ds.reading_labels.empty())
      for (std::size_t i = 0; i < n; ++i)
        if (ds.reading_labels[b + i] >= 0) {
          if (g0 < 0) g0 = t[i];
          g1 = t[i];
        }
    char span[96] = "";
    if (g0 >= 0) std::snprintf(span, sizeof span, ", grasp %.2f-%.2f s", g0, g1);
    const std::string ylab = !layout.magnetometer ? "value" : relative ? "B - B(start) (uT)" : "B (uT)";
    plot::Panel all{ds.classes[k] + " (episode " + std::to_string(e) + span + ")" + tag, "time (s)", ylab, {}};
    std::vector<plot::Panel> chips;
    for (const plot::ChannelPanel& cp : layout.panels) {
      plot::Panel p{cp.title + ": " + ds.classes[k] + tag, "time (s)", ylab, {}};
      for (std::size_t c = cp.first; c < cp.first + cp.count; ++c) {
        plot::Series s{ds.channels[c], t, std::vector<double>(n)};
        for (std::size_t i = 0; i < n; ++i) s.y[i] = ds.reading(b + i)[c] - base[c];
        p.series.push_back(s);
        all.series.push_back(s);
      }
      chips.push_back(p);
    }
    const std::string file = (std::filesystem::path(o.out_dir) / ("episode_" + slug(ds.classes[k]) + ".png")).string();
    plot::write_line_plots(file, chips, 1, 900, 230);
    std::printf("wrote %s\n", file.c_str());
    overview.push_back(all);
  }
  if (overview.empty()) throw Error(o.data + ": no episode to plot");
  const std::string file = (std::filesystem::path(o.out_dir) / "episodes_overview.png").string();
  plot::write_line_plots(file, overview, 2, 760, 420);
  std::printf("wrote %s\n", file.c_str());
}

// A confusion matrix from JSON {"classes": [...], "confusion": [[...]], "title"?,
// "simulated"?} (what scripts/check_sim_knn.py --json writes), or the
// normalised matrix of `level` ("reading" or "episode") in what plies cv
// --json and plies evaluate --json write, as a heatmap.
void plot_confusion(const std::string& json_path, const std::string& png, std::string title, const std::string& level) {
  std::ifstream f(json_path);
  if (!f) throw Error(json_path + ": cannot open");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const nlohmann::json::exception& e) {
    throw Error(json_path + ": not valid JSON: " + e.what());
  }
  // plies' own results: cv's mean over folds, or evaluate's matrix.
  std::string what = "normalised confusion";
  if (j.is_object() && !j.contains("confusion") && j.contains(level) && j[level].is_object()) {
    const nlohmann::json& l = j[level];
    const bool cv = l.contains("confusion_normalised_mean");
    if (cv || l.contains("confusion_normalised")) {
      j["confusion"] = l[cv ? "confusion_normalised_mean" : "confusion_normalised"];
      const nlohmann::json& b = l.value("balanced_accuracy", nlohmann::json());
      if (b.is_number()) j["balanced_accuracy"] = b;
      if (b.is_object() && b.contains("mean")) j["balanced_accuracy"] = b["mean"];
      what += std::string(" (") + (level == "reading" ? j.value("sample", std::string("reading")) : level) + "s" +
              (cv ? ", mean over folds)" : ")");
    }
  }
  if (!j.contains("classes") || !j.contains("confusion") || !j["classes"].is_array() || !j["confusion"].is_array())
    throw Error(json_path + ": expected \"classes\" and \"confusion\" arrays, or plies cv or evaluate --json output");
  std::vector<std::string> classes;
  std::vector<std::vector<double>> cm;
  try {
    classes = j["classes"].get<std::vector<std::string>>();
    cm = j["confusion"].get<std::vector<std::vector<double>>>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(json_path + ": \"classes\" must be strings and \"confusion\" rows of numbers");
  }
  if (title.empty()) {
    title = what;
    if (j.contains("balanced_accuracy") && j["balanced_accuracy"].is_number()) {
      char buf[64];
      std::snprintf(buf, sizeof buf, ", balanced accuracy %.3f", j["balanced_accuracy"].get<double>());
      title += buf;
    }
  }
  if (j.value("simulated", false)) title += " [simulated]";
  // The heatmap would name the PNG in its complaint; the fault is in the JSON.
  if (classes.empty()) throw Error(json_path + ": \"classes\" is empty");
  // A readable heatmap has a label per row; past this it would be a picture
  // of gigabytes no one can read.
  constexpr std::size_t kMaxHeatmapClasses = 100;
  if (classes.size() > kMaxHeatmapClasses)
    throw Error(json_path + ": " + std::to_string(classes.size()) + " classes; plot confusion draws up to " +
                std::to_string(kMaxHeatmapClasses));
  if (cm.size() != classes.size())
    throw Error(json_path + ": \"confusion\" has " + std::to_string(cm.size()) + " rows, expected one per class (" +
                std::to_string(classes.size()) + ")");
  for (std::size_t r = 0; r < cm.size(); ++r)
    if (cm[r].size() != classes.size())
      throw Error(json_path + ": \"confusion\" row " + std::to_string(r) + " has " + std::to_string(cm[r].size()) +
                  " cells, expected " + std::to_string(classes.size()));
  for (std::size_t r = 0; r < cm.size(); ++r)
    for (std::size_t c = 0; c < cm[r].size(); ++c)
      if (!(cm[r][c] >= 0 && cm[r][c] < 1e15)) {  // counts or fractions; NaN and overflow fail too
        char v[32];
        std::snprintf(v, sizeof v, "%g", cm[r][c]);
        throw Error(json_path + ": \"confusion\" row " + std::to_string(r) + " cell " + std::to_string(c) + " is " + v +
                    ", expected a count or a fraction (>= 0)");
      }
  plot::write_heatmap(png, cm, classes, classes, title);
  std::printf("wrote %s\n", png.c_str());
}

struct FramePlotOptions {
  std::vector<std::string> data;
  std::string out_dir, name = "contact_sheet.png";
  int per_class = 2;     // episodes per class and file
  double at = 0.5;       // which frame of an episode: fraction of the way through its frames
  int cell = 240;        // pixels per cell
};

// Rows: classes (by name, in the first file's order, then any new ones);
// columns: per_class episodes of each file spread evenly over that class's
// episodes with frames; each cell the crop around the sensor that the image
// classifier sees, captioned class | cloth | episode.
void plot_frames(const FramePlotOptions& o) {
  std::vector<Dataset> sets;
  std::vector<std::string> row_names;
  bool simulated = false;
  for (const auto& path : o.data) {
    sets.push_back(read_dataset(path));
    const Dataset& ds = sets.back();
    if (ds.frames.empty())
      throw Error(path + ": no camera frames (simulate with --camera, or import with --frames)");
    simulated |= ds.is_simulated();
    for (const auto& c : ds.classes)
      if (std::find(row_names.begin(), row_names.end(), c) == row_names.end()) row_names.push_back(c);
  }
  make_output_directory(o.out_dir);
  std::vector<std::vector<SheetCell>> rows(row_names.size());
  for (std::size_t d = 0; d < sets.size(); ++d) {
    const Dataset& ds = sets[d];
    const Frames& fr = ds.frames;
    const MetaColumn* cloth = ds.meta("cloth");
    const std::string source = cloth && !cloth->is_numeric ? "" : std::filesystem::path(o.data[d]).stem().string();
    for (std::size_t r = 0; r < row_names.size(); ++r) {
      std::vector<std::size_t> eps;  // episodes of this class with frames
      for (std::size_t e = 0; e < ds.num_episodes(); ++e)
        if (ds.classes[std::size_t(ds.labels[e])] == row_names[r] && fr.episode_frames(e) > 0) eps.push_back(e);
      for (int k = 0; k < o.per_class; ++k) {
        SheetCell cell;
        if (!eps.empty() && (int(eps.size()) > k || k == 0)) {
          const std::size_t e = eps[std::min(eps.size() - 1, std::size_t((k + 0.5) * double(eps.size()) / o.per_class))];
          const auto n = fr.episode_frames(e);
          const std::size_t f = std::size_t(fr.episode_offsets[e]) +
                                std::min<std::size_t>(n - 1, std::size_t(std::floor(o.at * double(n))));
          const Image im = dataset_frame(ds, f, o.data[d]);
          const int side = fr.crop > 0 ? fr.crop : std::min(fr.width, fr.height);
          cell.image = crop_resize(im, fr.crop > 0 ? fr.sensor_x : 0.5 * fr.width, fr.crop > 0 ? fr.sensor_y : 0.5 * fr.height,
                                   side, o.cell);
          cell.caption = row_names[r] + " | " + (source.empty() ? cloth->texts[e] : source) + " | ep " + std::to_string(e);
        }
        rows[r].push_back(std::move(cell));
      }
    }
  }
  const Frames& f0 = sets.front().frames;
  std::string title = "Camera frames: crop " + std::to_string(f0.crop) + " x " + std::to_string(f0.crop) +
                      " around the sensor of " + std::to_string(f0.width) + " x " + std::to_string(f0.height) + " frames";
  if (simulated) title += " [SIMULATED]";
  const Image sheet = contact_sheet(title, row_names, rows, o.cell);
  const std::string file = (std::filesystem::path(o.out_dir) / o.name).string();
  write_png(sheet, file);
  std::printf("wrote %s (%zu classes x %zu cells)\n", file.c_str(), row_names.size(), rows.empty() ? 0 : rows[0].size());
}

}  // namespace

void add_plot(CLI::App& app) {
  auto* plt = app.add_subcommand("plot", "Draw PNG plots of a dataset or a confusion matrix.\n"
                                         "Examples:\n"
                                         "  plies plot episodes gray.h5 -o docs/img/\n"
                                         "  plies plot frames gray.h5 white.h5 patterned.h5 -o docs/img/\n"
                                         "  plies plot confusion knn.json -o knn_confusion.png");
  plt->require_subcommand(1);
  auto* sub = plt->add_subcommand("episodes",
                                  "The channels of one episode per class over time: episode_<class>.png (one panel "
                                  "per chip of a magnetometer's x/y/z triples, else up to 4 channels a panel) and "
                                  "episodes_overview.png.\nExample: plies plot episodes gray.h5 -o docs/img/");
  auto o = std::make_shared<EpisodePlotOptions>();
  sub->add_option("DATA", o->data, "Dataset file (.h5)")->required();
  sub->add_option("-o,--output", o->out_dir, "Output directory (made if missing)")->check(non_empty_path())->required();
  sub->add_option("--nth", o->nth, "Plot the n-th episode of each class (0 = first)")->capture_default_str()->check(whole_number(0));
  sub->add_flag("--raw", o->raw,
                "A magnetometer's absolute values (default: the change from the episode's first 0.25 s, its "
                "approach); other channels are always drawn as they are");
  sub->callback([o] {
    check_output_folder("-o", o->out_dir);
    plot_episodes(*o);
  });

  auto* fs = plt->add_subcommand(
      "frames",
      "A contact sheet of camera frames (like the reference's Fig. 3.3): rows = classes, columns = a few episodes of\n"
      "each class from each file, each cell the crop around the sensor that the image classifier sees, captioned\n"
      "class | cloth | episode. Writes DIR/contact_sheet.png.\n"
      "Example: plies plot frames gray_cam.h5 white_cam.h5 patterned_cam.h5 -o docs/img/");
  auto fo = std::make_shared<FramePlotOptions>();
  fs->add_option("DATA", fo->data, "Dataset files with frames (plies simulate --camera, plies import --frames)")->required();
  fs->add_option("-o,--output", fo->out_dir, "Output directory (made if missing)")->check(non_empty_path())->required();
  fs->add_option("--name", fo->name, "File name of the sheet inside the directory")->capture_default_str()->check(non_empty_path());
  fs->add_option("--per-class", fo->per_class, "Episodes per class and file")->capture_default_str()->check(whole_number(1, 20));
  fs->add_option("--at", fo->at, "Which frame of an episode: 0 = first, 0.5 = middle, 1 = last")
      ->capture_default_str()
      ->check(finite_number(0));
  fs->add_option("--cell", fo->cell, "Cell size in pixels")->capture_default_str()->check(whole_number(32, 1024));
  fs->callback([fo] {
    if (fo->at > 1) throw UsageError("--at must be in [0, 1], got " + CLI::detail::to_string(fo->at));
    check_output_folder("-o", fo->out_dir);
    if (fo->name.find('/') != std::string::npos) throw UsageError("--name: a file name, not a path ('" + fo->name + "')");
    check_outputs_spare_inputs({{"-o", (std::filesystem::path(fo->out_dir) / fo->name).string()}}, fo->data, false);
    plot_frames(*fo);
  });

  auto* cm = plt->add_subcommand("confusion", "A normalised confusion matrix as an annotated heatmap, from what plies cv "
                                              "--json or plies evaluate --json writes, or from JSON with \"classes\" and "
                                              "\"confusion\" (scripts/check_sim_knn.py --json).\n"
                                              "Example: plies cv --model knn data.h5 --json cv.json && "
                                              "plies plot confusion cv.json --level episode -o cv_episodes.png");
  auto in = std::make_shared<std::string>(), out = std::make_shared<std::string>(), title = std::make_shared<std::string>();
  auto level = std::make_shared<std::string>("reading");
  cm->add_option("JSON", *in, "Confusion JSON file")->required();
  cm->add_option("-o,--output", *out, "PNG file to write")->check(non_empty_path())->required();
  cm->add_option("--title", *title, "Title (default: from the file)");
  cm->add_option("--level", *level, "From cv or evaluate JSON: the readings' matrix (reading) or the episodes' (episode)")
      ->check(CLI::IsMember({"reading", "episode"}))
      ->capture_default_str();
  cm->callback([=] {
    check_outputs_spare_inputs({{"-o", *out}}, {*in});
    plot_confusion(*in, *out, *title, *level);
  });
}

}  // namespace plies::cli
