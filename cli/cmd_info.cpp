// plies info data.h5 | model.plies [--json]: what a dataset or a model holds.
#include <cstdio>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "infer/model_file.hpp"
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

// A model file is safetensors: an 8-byte header length, then its JSON. Only
// such a file is read as a model; anything else goes to the dataset reader
// and its messages (not HDF5, truncated, ...).
static bool looks_like_model_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  char head[9] = {};
  return f.read(head, 9) && head[8] == '{';
}

static std::string joined(const nlohmann::json& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "" : ", ") + n.get<std::string>();
  return s;
}

// What a robot engineer checks before deploying: the class order (the
// engine's labels are indices into it), the channels in the order the engine
// reads them, how it was trained, whether it has the drift check's baseline.
static nlohmann::json model_info_json(const ModelFile& m, const std::string& path) {
  const nlohmann::json& c = m.config;
  nlohmann::json j;
  j["file"] = path;
  j["kind"] = m.kind == "deep" ? c.value("arch", nlohmann::json::object()).value("arch", "deep") : m.kind;
  j["family"] = m.kind == "deep" ? "deep" : m.kind == "resnet18" ? "image" : "classical";
  j["spec"] = c.value("spec", "");
  j["written_by"] = m.written_by.empty() ? nlohmann::json() : nlohmann::json(m.written_by);  // null: before 2026-12-25
  j["classes"] = c.value("classes", nlohmann::json::array());
  j["channels"] = c.value("channels", nlohmann::json::array());
  std::size_t values = 0, tensors = 0;
  for (const auto& [name, t] : m.tensors)
    if (name != kModelChecksumTensor) values += t.numel(), ++tensors;
  j["tensors"] = tensors;
  j["values"] = values;
  j["drift_baseline"] = c.contains("baseline") && !c["baseline"].is_null();
  // The training data's rate (models trained since 2026-12-24); null when not recorded.
  j["trained_rate_hz"] = j["drift_baseline"].get<bool>() && c["baseline"].is_object() && c["baseline"].contains("rate_hz")
                             ? c["baseline"]["rate_hz"]
                             : nlohmann::json();
  if (c.contains("arch")) j["arch"] = c["arch"];
  if (c.contains("training") && c["training"].is_object()) {  // null in a model saved without a training record
    nlohmann::json t = c["training"];
    t.erase("history");  // per-epoch curves: in the file, too long for a summary
    j["training"] = t;
  }
  return j;
}

static void print_model_text(const nlohmann::json& j) {
  std::printf("%s\n", j["file"].get<std::string>().c_str());
  std::printf("  model      %s (%s), spec %s\n", j["kind"].get<std::string>().c_str(),
              j["family"].get<std::string>().c_str(), j["spec"].get<std::string>().c_str());
  std::printf("  classes    %zu, in the engine's label order:\n", j["classes"].size());
  for (std::size_t k = 0; k < j["classes"].size(); ++k)
    std::printf("    %-4zu %s\n", k, j["classes"][k].get<std::string>().c_str());
  const bool image = j["family"] == "image";
  if (image)
    std::printf("  input      camera frames (the image baseline: plies evaluate, predict and the image policies)\n");
  else
    std::printf("  channels   %zu, in the order it reads them: %s\n", j["channels"].size(), joined(j["channels"]).c_str());
  std::printf("  weights    %zu tensors, %zu values\n", j["tensors"].get<std::size_t>(), j["values"].get<std::size_t>());
  std::printf("  written by %s\n", j["written_by"].is_string() ? j["written_by"].get<std::string>().c_str()
                                                               : "(not recorded: a file from before plies recorded it)");
  if (!image)
    std::printf("  drift      %s\n", j["drift_baseline"].get<bool>() ? "training baseline stored (plies run's drift check)"
                                                                     : "no training baseline (no drift check)");
  if (j["trained_rate_hz"].is_number())
    std::printf("  rate       trained on readings at %g Hz (for a deep model, evaluate, predict and run note data at another rate)\n",
                j["trained_rate_hz"].get<double>());
  if (!j.contains("training")) return;
  const nlohmann::json& t = j["training"];
  const std::string source = t.value("source", "");
  const bool simulated = is_simulated_source(source);
  // -1: no validation episodes (--val-frac 0, or too few), the last epoch kept (as train says).
  const double best = t.contains("best_val_bacc") && t["best_val_bacc"].is_number() ? t["best_val_bacc"].get<double>() : -1;
  char val[96] = "no validation: the last epoch kept";
  if (best >= 0)
    std::snprintf(val, sizeof val, "best epoch %s, validation balanced accuracy %.3f%s",
                  t.value("best_epoch", nlohmann::json()).dump().c_str(), best, simulated ? " (simulated data)" : "");
  std::printf("  trained    %s; %s; seed %s\n", count_of(t.value("epochs_run", 0), "epoch").c_str(), val,
              t.value("seed", nlohmann::json()).dump().c_str());
  if (t.contains("window"))
    std::printf("  windows    %s readings, stride %s\n", t["window"].dump().c_str(), t.value("stride", nlohmann::json()).dump().c_str());
  if (!source.empty()) std::printf("  data       %s%s\n", source.c_str(), simulated ? "  [SIMULATED DATA]" : "");
}

void add_info(CLI::App& app) {
  auto* sub = app.add_subcommand("info", "Print what a dataset holds: episodes and labelled readings per class, all "
                                         "readings, channels, rate, per-channel mean and std, metadata columns, camera frames. "
                                         "Given a model file: its kind and SPEC, classes in the engine's label order, "
                                         "channels, weights, training record, drift baseline.\n"
                                         "Examples:\n"
                                         "  plies info gray.h5\n"
                                         "  plies info gray.h5 --json > gray.json\n"
                                         "  plies info knn.plies");
  auto path = std::make_shared<std::string>();
  auto json = std::make_shared<bool>(false);
  sub->add_option("FILE", *path, "Dataset file (.h5) or model file (.plies)")->required();
  sub->add_flag("--json", *json, "Print JSON instead of text");
  sub->callback([=] {
    if (looks_like_model_file(*path)) {
      const nlohmann::json j = model_info_json(read_model_file(*path), *path);
      if (*json) std::cout << j.dump(2) << "\n";
      else print_model_text(j);
      return;
    }
    const Dataset ds = read_dataset(*path);
    if (*json) std::cout << info_json(ds, *path).dump(2) << "\n";
    else print_text(ds, *path);
  });
}

}  // namespace plies::cli
