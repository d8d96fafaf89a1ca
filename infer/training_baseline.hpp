// What a model's training data looked like with nothing touching the skin:
// per channel, the range [lo, hi] and the mean (centre) of its training
// episodes' readings at rest (before each grasp's onset). Stored in the model file (config
// "baseline"), so a live loop can tell when the board's field has drifted
// beyond what the model has seen (docs/sensor.md, Baseline and drift).
// Files from before it have none: the drift check then says so.
#pragma once

#include <cstddef>
#include <nlohmann/json.hpp>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace plies {

struct TrainingBaseline {
  std::vector<float> lo, hi, centre;  // [C] each, uT (raw readings)
  std::size_t episodes = 0;           // episodes it was taken from
  bool empty() const { return centre.empty(); }

  nlohmann::json to_json() const {
    return {{"lo", lo}, {"hi", hi}, {"centre", centre}, {"episodes", episodes},
            {"how", "readings before each episode's grasp onset (or its first 20): per-channel min, max and mean"}};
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

}  // namespace plies
