// plies info data.h5 [--json]: what a dataset holds.
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "src/hdf5_store.hpp"

namespace plies::cli {

static std::size_t episodes_with_frames(const Dataset& ds) {
  std::size_t n = 0;
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) n += ds.frames.episode_frames(e) > 0;
  return n;
}

static nlohmann::json info_json(const Dataset& ds, const std::string& path) {
  const auto counts = count_classes(ds);
  const auto stats = channel_stats(ds);
  nlohmann::json j;
  j["file"] = path;
  j["source"] = ds.source;
  j["simulated"] = ds.is_simulated();
  j["episodes"] = ds.num_episodes();
  j["readings"] = ds.num_readings();
  std::size_t labelled = 0;
  for (auto n : counts.readings) labelled += n;
  j["labelled_readings"] = labelled;
  j["channels"] = ds.num_channels();
  j["rate_hz"] = ds.rate_hz;
  for (std::size_t k = 0; k < ds.num_classes(); ++k)
    j["classes"].push_back({{"index", k}, {"name", ds.classes[k]}, {"episodes", counts.episodes[k]},
                            {"readings", counts.readings[k]}});
  for (std::size_t c = 0; c < ds.num_channels(); ++c)
    j["channel_stats"].push_back({{"name", ds.channels[c]}, {"mean", stats.mean[c]}, {"std", stats.std[c]}});
  j["metadata"] = nlohmann::json::array();
  for (const auto& m : ds.episode_meta) j["metadata"].push_back({{"name", m.name}, {"numeric", m.is_numeric}});
  j["has_timestamps"] = !ds.timestamps.empty();
  j["has_reading_labels"] = !ds.reading_labels.empty();
  j["has_groups"] = !ds.groups.empty();
  j["frames"] = nullptr;
  if (const Frames& f = ds.frames; !f.empty())
    j["frames"] = {{"count", f.size()},         {"episodes", episodes_with_frames(ds)},
                   {"width", f.width},          {"height", f.height},
                   {"fps", f.fps},              {"crop", f.crop},
                   {"sensor_x", f.sensor_x},    {"sensor_y", f.sensor_y},
                   {"encoded_bytes", f.encoded.size()}};
  return j;
}

static void print_text(const Dataset& ds, const std::string& path) {
  const auto counts = count_classes(ds);
  const auto stats = channel_stats(ds);
  std::printf("%s\n", path.c_str());
  std::printf("  source     %s%s\n", ds.source.c_str(), ds.is_simulated() ? "  [SIMULATED DATA]" : "");
  std::size_t labelled = 0;
  for (auto n : counts.readings) labelled += n;
  std::printf("  episodes   %zu\n  readings   %zu (%zu labelled)\n  channels   %zu\n  rate       %g Hz\n",
              ds.num_episodes(), ds.num_readings(), labelled, ds.num_channels(), ds.rate_hz);
  std::printf("\n  %-5s %-20s %9s %10s\n", "class", "name", "episodes", "readings");
  for (std::size_t k = 0; k < ds.num_classes(); ++k)
    std::printf("  %-5zu %-20s %9zu %10zu\n", k, ds.classes[k].c_str(), counts.episodes[k], counts.readings[k]);
  std::printf("\n  %-12s %14s %12s\n", "channel", "mean", "std");
  for (std::size_t c = 0; c < ds.num_channels(); ++c)
    std::printf("  %-12s %14.3f %12.3f\n", ds.channels[c].c_str(), stats.mean[c], stats.std[c]);
  std::printf("\n  metadata   ");
  if (ds.episode_meta.empty()) std::printf("(none)");
  for (const auto& m : ds.episode_meta) std::printf("%s (%s)  ", m.name.c_str(), m.is_numeric ? "number" : "text");
  std::printf("\n  per-reading: timestamps %s, labels %s; CV groups %s\n", ds.timestamps.empty() ? "no" : "yes",
              ds.reading_labels.empty() ? "no" : "yes", ds.groups.empty() ? "episodes" : "stored");
  const Frames& f = ds.frames;
  if (f.empty()) {
    std::printf("  camera     (no frames)\n");
    return;
  }
  std::printf("  camera     %zu frames in %zu episodes, %d x %d at %g fps, crop %d around (%g, %g), %.1f MB encoded\n",
              f.size(), episodes_with_frames(ds), f.width, f.height, f.fps, f.crop, f.sensor_x, f.sensor_y,
              double(f.encoded.size()) / 1e6);
}

void add_info(CLI::App& app) {
  auto* sub = app.add_subcommand("info", "Print what a dataset holds: episodes and labelled readings per class, all "
                                         "readings, channels, rate, per-channel mean and std, metadata columns, camera frames.\n"
                                         "Examples:\n"
                                         "  plies info gray.h5\n"
                                         "  plies info gray.h5 --json > gray.json");
  auto path = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  sub->add_option("DATA", *path, "Dataset file (.h5)")->required();
  sub->add_flag("--json", *json, "Print JSON instead of text");
  sub->callback([=] {
    const Dataset ds = read_dataset(*path);
    if (*json) std::cout << info_json(ds, *path).dump(2) << "\n";
    else print_text(ds, *path);
  });
}

}  // namespace plies::cli
