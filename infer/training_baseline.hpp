// What a model's training data looked like with nothing touching the skin:
// per channel, the range [lo, hi] and the mean (centre) of its training
// episodes' readings at rest (before each grasp's onset). Stored in the model file (config
// "baseline"), so a live loop can tell when the board's field has drifted
// beyond what the model has seen (docs/sensor.md, Baseline and drift).
// Files from before it have none: the drift check then says so.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdio>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace plies {

struct TrainingBaseline {
  std::vector<float> lo, hi, centre;  // [C] each, uT (raw readings)
  std::size_t episodes = 0;           // episodes it was taken from
  // The training data's sampling rate (Hz; 0 = not recorded, files from
  // before 2026-12-24): data at another rate is noted by evaluate, predict
  // and run for a deep model, whose windows and state span other times there.
  double rate_hz = 0;
  bool empty() const { return centre.empty(); }

  nlohmann::json to_json() const {
    nlohmann::json j = {{"lo", lo}, {"hi", hi}, {"centre", centre}, {"episodes", episodes},
                        {"how", "readings before each episode's grasp onset (or its first 20): per-channel min, max and mean"}};
    if (rate_hz > 0) j["rate_hz"] = rate_hz;
    return j;
  }
  // From a model file's config; empty when absent. Throws std::runtime_error
  // (the caller names the file) when present but not [C] finite values.
  static TrainingBaseline from_config(const nlohmann::json& config, std::size_t C) {
    TrainingBaseline b;
    if (!config.contains("baseline")) return b;
    const auto& j = config["baseline"];
    b.lo = j.at("lo").get<std::vector<float>>();
    b.hi = j.at("hi").get<std::vector<float>>();
    b.centre = j.at("centre").get<std::vector<float>>();
    b.episodes = j.value("episodes", std::size_t(0));
    if (j.contains("rate_hz")) {
      // Any rate a dataset may have (positive, finite): a bound of its own had
      // made a model trained at 2e9 Hz unreadable.
      if (!j["rate_hz"].is_number() || !(j["rate_hz"].get<double>() > 0) || !std::isfinite(j["rate_hz"].get<double>()))
        throw std::runtime_error("baseline.rate_hz is not a sampling rate in Hz");
      b.rate_hz = j["rate_hz"].get<double>();
    }
    for (const auto& [name, v] : {std::pair<const char*, const std::vector<float>*>{"lo", &b.lo},
                                  {"hi", &b.hi}, {"centre", &b.centre}})
      if (v->size() != C)
        throw std::runtime_error(std::string("baseline.") + name + " has " + std::to_string(v->size()) +
                                 " values, expected one per channel (" + std::to_string(C) + ")");
    for (std::size_t c = 0; c < C; ++c)
      if (!(b.lo[c] <= b.centre[c] && b.centre[c] <= b.hi[c]))
        throw std::runtime_error("baseline of channel " + std::to_string(c) + " is not lo <= centre <= hi");
    return b;
  }
};

// A note when `data_hz` (the data's rate) differs from the training data's
// by more than 5 %; "" when it does not, or when either is not known.
inline std::string rate_mismatch_note(const TrainingBaseline& b, double data_hz, const std::string& model_path,
                                      const std::string& data_path) {
  if (!(b.rate_hz > 0) || !(data_hz > 0) || std::abs(data_hz - b.rate_hz) <= 0.05 * b.rate_hz) return "";
  auto hz = [](double v) {
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g Hz", v);
    return std::string(buf);
  };
  return model_path + " was trained on readings at " + hz(b.rate_hz) + ", " + data_path + " is at " + hz(data_hz) +
         ": a window or a recurrent state spans other times there (resample the data, or train at its rate)";
}

}  // namespace plies
