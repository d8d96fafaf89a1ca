// plies plot episodes data.h5 -o DIR: the 15 channels of one episode per
// class over time (like the reference work's Figure 3.2), as PNG files.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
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

// File-name friendly class name: "2 layers" -> "2_layers".
std::string slug(std::string s) {
  for (auto& c : s)
    if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
  return s;
}

void plot_episodes(const EpisodePlotOptions& o) {
  const Dataset ds = read_dataset(o.data);
  if (!std::filesystem::is_directory(o.out_dir)) throw Error(o.out_dir + ": output directory does not exist");
  const std::size_t C = ds.num_channels();
  const std::string tag = ds.is_simulated() ? " [simulated]" : "";
  std::vector<plot::Panel> overview;
  for (std::size_t k = 0; k < ds.num_classes(); ++k) {
    std::size_t e = ds.num_episodes();
    for (std::size_t i = 0, seen = 0; i < ds.num_episodes(); ++i)
      if (std::size_t(ds.labels[i]) == k && int(seen++) == o.nth) {
        e = i;
        break;
      }
    if (e == ds.num_episodes()) {
      std::fprintf(stderr, "plies plot: no episode %d of class '%s'; skipped\n", o.nth, ds.classes[k].c_str());
      continue;
    }
    const std::size_t b = std::size_t(ds.episode_offsets[e]), n = ds.episode_length(e);
    // Baseline: mean of the first 0.25 s (the approach, no contact).
    const std::size_t nb = std::max<std::size_t>(1, std::min(n, std::size_t(0.25 * ds.rate_hz)));
    std::vector<double> base(C, 0.0);
    if (!o.raw)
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
    const std::string ylab = o.raw ? "B (uT)" : "B - B(start) (uT)";
    plot::Panel all{ds.classes[k] + " (episode " + std::to_string(e) + span + ")" + tag, "time (s)", ylab, {}};
    // Per-chip panels: chips are channel triples when C is a multiple of 3.
    const std::size_t per = C % 3 == 0 ? 3 : C;
    std::vector<plot::Panel> chips;
    for (std::size_t c0 = 0; c0 < C; c0 += per) {
      plot::Panel p{"chip " + std::to_string(c0 / per) + ": " + ds.classes[k] + tag, "time (s)", ylab, {}};
      for (std::size_t c = c0; c < c0 + per; ++c) {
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
// "simulated"?} (what scripts/check_sim_knn.py --json writes) as a heatmap.
void plot_confusion(const std::string& json_path, const std::string& png, std::string title) {
  std::ifstream f(json_path);
  if (!f) throw Error(json_path + ": cannot open");
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(f);
  } catch (const nlohmann::json::exception& e) {
    throw Error(json_path + ": not valid JSON: " + e.what());
  }
  if (!j.contains("classes") || !j.contains("confusion") || !j["classes"].is_array() || !j["confusion"].is_array())
    throw Error(json_path + ": expected \"classes\" and \"confusion\" arrays");
  std::vector<std::string> classes;
  std::vector<std::vector<double>> cm;
  try {
    classes = j["classes"].get<std::vector<std::string>>();
    cm = j["confusion"].get<std::vector<std::vector<double>>>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(json_path + ": \"classes\" must be strings and \"confusion\" rows of numbers");
  }
  if (title.empty()) {
    title = "normalised confusion";
    if (j.contains("balanced_accuracy") && j["balanced_accuracy"].is_number()) {
      char buf[64];
      std::snprintf(buf, sizeof buf, ", balanced accuracy %.3f", j["balanced_accuracy"].get<double>());
      title += buf;
    }
  }
  if (j.value("simulated", false)) title += " [simulated]";
  // The heatmap would name the PNG in its complaint; the fault is in the JSON.
  if (classes.empty()) throw Error(json_path + ": \"classes\" is empty");
  if (cm.size() != classes.size())
    throw Error(json_path + ": \"confusion\" has " + std::to_string(cm.size()) + " rows, expected one per class (" +
                std::to_string(classes.size()) + ")");
  for (std::size_t r = 0; r < cm.size(); ++r)
    if (cm[r].size() != classes.size())
      throw Error(json_path + ": \"confusion\" row " + std::to_string(r) + " has " + std::to_string(cm[r].size()) +
                  " cells, expected " + std::to_string(classes.size()));
  plot::write_heatmap(png, cm, classes, classes, title);
  std::printf("wrote %s\n", png.c_str());
}

}  // namespace

void add_plot(CLI::App& app) {
  auto* plt = app.add_subcommand("plot", "Draw PNG plots of a dataset or a confusion matrix.\n"
                                         "Examples:\n"
                                         "  plies plot episodes gray.h5 -o docs/img/\n"
                                         "  plies plot confusion knn.json -o knn_confusion.png");
  plt->require_subcommand(1);
  auto* sub = plt->add_subcommand("episodes",
                                  "The channels of one episode per class over time: episode_<class>.png (one panel "
                                  "per chip) and episodes_overview.png.\nExample: plies plot episodes gray.h5 -o docs/img/");
  auto o = std::make_shared<EpisodePlotOptions>();
  sub->add_option("DATA", o->data, "Dataset file (.h5)")->required();
  sub->add_option("-o,--output", o->out_dir, "Output directory")->check(non_empty_path())->required();
  sub->add_option("--nth", o->nth, "Plot the n-th episode of each class (0 = first)")->capture_default_str()->check(whole_number(0));
  sub->add_flag("--raw", o->raw, "Absolute values (default: change from the episode's first 0.25 s)");
  sub->callback([o] {
    check_output_folder("-o", o->out_dir);
    plot_episodes(*o);
  });

  auto* cm = plt->add_subcommand("confusion", "A confusion matrix (JSON with \"classes\" and \"confusion\", as "
                                              "scripts/check_sim_knn.py --json writes) as an annotated heatmap.\n"
                                              "Example: plies plot confusion knn.json -o docs/img/knn_confusion_gray.png");
  auto in = std::make_shared<std::string>(), out = std::make_shared<std::string>(), title = std::make_shared<std::string>();
  cm->add_option("JSON", *in, "Confusion JSON file")->required();
  cm->add_option("-o,--output", *out, "PNG file to write")->check(non_empty_path())->required();
  cm->add_option("--title", *title, "Title (default: from the file)");
  cm->callback([=] {
    check_outputs_spare_inputs({{"-o", *out}}, {*in});
    plot_confusion(*in, *out, *title);
  });
}

}  // namespace plies::cli
