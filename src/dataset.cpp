#include "src/dataset.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "src/error.hpp"
#include "src/number_text.hpp"

namespace plies {

std::string MetaColumn::text(std::size_t e) const {
  if (!is_numeric) return texts.at(e);
  return number_text(numbers.at(e));
}

const MetaColumn* Dataset::meta(const std::string& name) const {
  for (const auto& m : episode_meta)
    if (m.name == name) return &m;
  return nullptr;
}

void Dataset::add_episode(const float* rows, std::size_t n, int32_t label, const double* times,
                          const int32_t* row_labels) {
  if (episode_offsets.empty()) episode_offsets.push_back(0);
  readings.insert(readings.end(), rows, rows + n * num_channels());
  episode_offsets.push_back(episode_offsets.back() + int64_t(n));
  labels.push_back(label);
  if (times) timestamps.insert(timestamps.end(), times, times + n);
  if (row_labels) reading_labels.insert(reading_labels.end(), row_labels, row_labels + n);
}

std::pair<std::size_t, std::size_t> Dataset::labelled_range(std::size_t e) const {
  const auto first = std::size_t(episode_offsets[e]), last = std::size_t(episode_offsets[e + 1]);
  std::size_t begin = last, end = last;
  for (std::size_t i = first; i < last; ++i)
    if (reading_label(i, e) >= 0) {
      if (begin == last) begin = i;
      end = i + 1;
    }
  if (begin == last) return {first, first};
  return {begin, end};
}

namespace {
void validate_frames(const Dataset& ds, const std::string& where);
}

std::string in_file(const Dataset& ds, const std::string& message) {
  return ds.file.empty() ? message : ds.file + ": " + message;
}

void Dataset::validate(const std::string& where) const {
  const std::size_t C = num_channels(), K = num_classes(), E = num_episodes();
  if (C == 0) throw Error(where + ": no channels");
  if (K == 0) throw Error(where + ": no classes");
  // Names are how models, reports and exports refer to classes and channels.
  const auto check_names = [&](const std::vector<std::string>& names, const std::string& what) {
    for (std::size_t i = 0; i < names.size(); ++i) {
      if (names[i].empty()) throw Error(where + ": " + what + " " + std::to_string(i) + " has an empty name");
      for (std::size_t j = 0; j < i; ++j)
        if (names[j] == names[i])
          throw Error(where + ": " + what + " " + std::to_string(j) + " and " + what + " " + std::to_string(i) +
                      " are both named '" + names[i] + "'; names must be unique");
    }
  };
  check_names(classes, "class");
  check_names(channels, "channel");
  if (!(rate_hz > 0.0) || !std::isfinite(rate_hz))
    throw Error(where + ": rate_hz must be a positive number, got " + std::to_string(rate_hz));
  if (episode_offsets.size() != E + 1)
    throw Error(where + ": episode_offsets has " + std::to_string(episode_offsets.size()) +
                " entries, expected episodes + 1 = " + std::to_string(E + 1));
  if (episode_offsets.front() != 0) throw Error(where + ": episode_offsets[0] must be 0");
  for (std::size_t e = 0; e < E; ++e) {
    if (episode_offsets[e + 1] <= episode_offsets[e])
      throw Error(where + ": episode " + std::to_string(e) + " is empty or offsets are not increasing");
    if (labels[e] < 0 || std::size_t(labels[e]) >= K)
      throw Error(where + ": episode " + std::to_string(e) + " has label " + std::to_string(labels[e]) +
                  ", expected 0.." + std::to_string(K - 1));
  }
  const std::size_t N = num_readings();
  if (readings.size() != N * C) {
    if (C > 0 && readings.size() % C == 0)  // whole rows: the offsets are what is wrong
      throw Error(where + ": readings hold " + std::to_string(readings.size() / C) + " rows, but episode_offsets end at " +
                  std::to_string(N) + " (the last offset must be the number of rows)");
    throw Error(where + ": readings hold " + std::to_string(readings.size()) + " values, expected " +
                std::to_string(N) + " x " + std::to_string(C));
  }
  // A branch-free pass first (it vectorises), then find the culprit only if needed.
  bool all_finite = true;
  for (const float v : readings) all_finite &= (v - v == 0.0f);
  if (!all_finite)
    for (std::size_t i = 0; i < readings.size(); ++i)
      if (!std::isfinite(readings[i]))
        throw Error(where + ": reading " + std::to_string(i / C) + " channel " + channels[i % C] +
                    " is not finite");
  if (!timestamps.empty() && timestamps.size() != N)
    throw Error(where + ": timestamps have " + std::to_string(timestamps.size()) + " entries, expected " +
                std::to_string(N));
  for (std::size_t i = 0; i < timestamps.size(); ++i)
    if (!std::isfinite(timestamps[i]))
      throw Error(where + ": timestamp " + std::to_string(i) + " is not finite (expected seconds since the episode's start)");
  // Within an episode time runs forward: frames are aligned and rates measured by it.
  if (!timestamps.empty())
    for (std::size_t e = 0; e < E; ++e)
      for (auto i = std::size_t(episode_offsets[e]) + 1; i < std::size_t(episode_offsets[e + 1]); ++i)
        if (timestamps[i] < timestamps[i - 1])
          throw Error(where + ": timestamp " + std::to_string(i) + " (" + number_text(timestamps[i]) +
                      " s) is before the one before it (" + number_text(timestamps[i - 1]) + " s) in episode " +
                      std::to_string(e) + "; time must not run backwards within an episode");
  if (!reading_labels.empty()) {
    if (reading_labels.size() != N)
      throw Error(where + ": reading_labels have " + std::to_string(reading_labels.size()) +
                  " entries, expected " + std::to_string(N));
    for (std::size_t i = 0; i < N; ++i)
      if (reading_labels[i] != kUnlabelled && (reading_labels[i] < 0 || std::size_t(reading_labels[i]) >= K))
        throw Error(where + ": reading " + std::to_string(i) + " has label " + std::to_string(reading_labels[i]));
  }
  if (!groups.empty() && groups.size() != E)
    throw Error(where + ": groups have " + std::to_string(groups.size()) + " entries, expected " + std::to_string(E));
  for (std::size_t c = 0; c < episode_meta.size(); ++c) {
    const auto& m = episode_meta[c];
    // Each column is stored as /episodes/<name> and found by name.
    if (m.name.empty() || m.name == "." || m.name.find('/') != std::string::npos)
      throw Error(where + ": metadata column " + std::to_string(c) + " is named '" + m.name +
                  "' (a name must be non-empty, not '.', and hold no '/')");
    for (std::size_t d = 0; d < c; ++d)
      if (episode_meta[d].name == m.name) throw Error(where + ": two metadata columns are named '" + m.name + "'");
    const std::size_t n = m.is_numeric ? m.numbers.size() : m.texts.size();
    if (n != E)
      throw Error(where + ": metadata column '" + m.name + "' has " + std::to_string(n) + " entries, expected " +
                  std::to_string(E));
  }
  validate_frames(*this, where);
}

namespace {

// The frames' part of validate(): sizes agree, offsets start at 0 and grow,
// every frame tied to a reading of its own episode, in time order. Whether
// the bytes decode is datasets/'s to check (frames.hpp): src/ has no codec.
void validate_frames(const Dataset& ds, const std::string& where) {
  const Frames& fr = ds.frames;
  const bool any = !fr.reading.empty() || !fr.encoded.empty() || !fr.byte_offsets.empty() ||
                   !fr.episode_offsets.empty() || !fr.timestamps.empty();
  if (!any) return;
  const std::string at = where + ": frames: ";
  const std::size_t F = fr.reading.size(), E = ds.num_episodes();
  const auto& episode_offsets = ds.episode_offsets;
  if (fr.width <= 0 || fr.height <= 0 || fr.width > 16384 || fr.height > 16384)
    throw Error(at + "size " + std::to_string(fr.width) + " x " + std::to_string(fr.height) +
                ", expected 1..16384 pixels each way");
  if (!(fr.fps >= 0) || !std::isfinite(fr.fps)) throw Error(at + "fps must be a finite number >= 0 (0: unknown)");
  if (!std::isfinite(fr.sensor_x) || !std::isfinite(fr.sensor_y))
    throw Error(at + "sensor_x and sensor_y must be finite pixel coordinates");
  // The crop is cut around the sensor (its parts outside the frame repeat the
  // border): a centre outside the frame, or a crop past the 4 x the frame's
  // longer side that import allows, is a damaged attribute, and would ask for
  // gigabytes of border.
  if (fr.sensor_x < 0 || fr.sensor_x > fr.width || fr.sensor_y < 0 || fr.sensor_y > fr.height) {
    char xy[64];
    std::snprintf(xy, sizeof xy, "(%g, %g)", fr.sensor_x, fr.sensor_y);
    throw Error(at + "sensor_x, sensor_y " + xy + " lie outside the " + std::to_string(fr.width) + " x " +
                std::to_string(fr.height) + " frame");
  }
  if (fr.crop < 0 || fr.crop > 4 * std::max(fr.width, fr.height))
    throw Error(at + "crop " + std::to_string(fr.crop) + " pixels, expected 0 (the whole frame) to " +
                std::to_string(4 * std::max(fr.width, fr.height)) + " (4 x the frame's longer side)");
  if (fr.timestamps.size() != F)
    throw Error(at + "timestamps have " + std::to_string(fr.timestamps.size()) + " entries, expected one per frame (" +
                std::to_string(F) + ")");
  if (fr.byte_offsets.size() != F + 1)
    throw Error(at + "byte_offsets have " + std::to_string(fr.byte_offsets.size()) + " entries, expected frames + 1 = " +
                std::to_string(F + 1));
  if (fr.byte_offsets.front() != 0) throw Error(at + "byte_offsets[0] must be 0");
  for (std::size_t f = 0; f < F; ++f)
    if (fr.byte_offsets[f + 1] <= fr.byte_offsets[f])
      throw Error(at + "frame " + std::to_string(f) + " has no bytes or byte_offsets are not increasing");
  if (fr.byte_offsets.back() != int64_t(fr.encoded.size()))
    throw Error(at + "byte_offsets end at " + std::to_string(fr.byte_offsets.back()) + " but encoded holds " +
                std::to_string(fr.encoded.size()) + " bytes");
  if (fr.episode_offsets.size() != E + 1)
    throw Error(at + "episode_offsets have " + std::to_string(fr.episode_offsets.size()) +
                " entries, expected episodes + 1 = " + std::to_string(E + 1));
  if (fr.episode_offsets.front() != 0) throw Error(at + "episode_offsets[0] must be 0");
  if (fr.episode_offsets.back() != int64_t(F))
    throw Error(at + "episode_offsets end at " + std::to_string(fr.episode_offsets.back()) + ", expected the " +
                std::to_string(F) + " frames");
  for (std::size_t e = 0; e < E; ++e)
    if (fr.episode_offsets[e + 1] < fr.episode_offsets[e])
      throw Error(at + "episode_offsets decrease at episode " + std::to_string(e));
  for (std::size_t e = 0; e < E; ++e) {
    const int64_t a = fr.episode_offsets[e], b = fr.episode_offsets[e + 1];
    for (int64_t f = a; f < b; ++f) {
      const int64_t r = fr.reading[std::size_t(f)];
      if (r < episode_offsets[e] || r >= episode_offsets[e + 1])
        throw Error(at + "frame " + std::to_string(f) + " of episode " + std::to_string(e) + " is tied to reading " +
                    std::to_string(r) + ", outside the episode's readings " + std::to_string(episode_offsets[e]) + ".." +
                    std::to_string(episode_offsets[e + 1] - 1));
      const double t = fr.timestamps[std::size_t(f)];
      if (!std::isfinite(t)) throw Error(at + "frame " + std::to_string(f) + " has a time stamp that is not finite");
      if (f > a && (t < fr.timestamps[std::size_t(f - 1)] || r < fr.reading[std::size_t(f - 1)]))
        throw Error(at + "frame " + std::to_string(f) + " of episode " + std::to_string(e) +
                    " goes back in time or to an earlier reading than the frame before it");
    }
  }
}

}  // namespace

ClassCounts count_classes(const Dataset& ds) {
  ClassCounts c;
  c.episodes.assign(ds.num_classes(), 0);
  c.readings.assign(ds.num_classes(), 0);
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
    ++c.episodes[std::size_t(ds.labels[e])];
    for (auto i = std::size_t(ds.episode_offsets[e]); i < std::size_t(ds.episode_offsets[e + 1]); ++i) {
      const int32_t y = ds.reading_label(i, e);
      if (y >= 0) ++c.readings[std::size_t(y)];
    }
  }
  return c;
}

ChannelStats channel_stats(const Dataset& ds) {
  const std::size_t C = ds.num_channels(), N = ds.num_readings();
  ChannelStats s;
  s.mean.assign(C, 0.0);
  s.std.assign(C, 0.0);
  if (N == 0) return s;
  // Two passes in double: readings sit at up to ~1e4 uT with changes of a few
  // uT, so a one-pass sum of squares would cancel catastrophically.
  for (std::size_t i = 0; i < N; ++i)
    for (std::size_t c = 0; c < C; ++c) s.mean[c] += ds.readings[i * C + c];
  for (auto& m : s.mean) m /= double(N);
  for (std::size_t i = 0; i < N; ++i)
    for (std::size_t c = 0; c < C; ++c) {
      const double d = ds.readings[i * C + c] - s.mean[c];
      s.std[c] += d * d;
    }
  for (auto& v : s.std) v = std::sqrt(v / double(N));
  return s;
}

void check_channel_names(const std::vector<std::string>& model_channels, const Dataset& ds,
                         const std::string& model_path, const std::string& data_path) {
  if (model_channels == ds.channels) return;
  const auto list = [](const std::vector<std::string>& v) {
    std::string s;
    for (const auto& c : v) s += (s.empty() ? "" : ",") + c;
    return s;
  };
  throw Error(model_path + ": trained on " + std::to_string(model_channels.size()) + " channels (" +
              list(model_channels) + "), " + data_path + " has " + std::to_string(ds.channels.size()) + " (" +
              list(ds.channels) + ")");
}

void check_class_names(const std::vector<std::string>& model_classes, const Dataset& ds, const std::string& model_path,
                       const std::string& data_path) {
  if (model_classes == ds.classes) return;
  const auto list = [](const std::vector<std::string>& v) {
    std::string s;
    for (const auto& c : v) s += (s.empty() ? "" : ", ") + c;
    return s;
  };
  // Imported data can be put in the model's order; a recording numbers its
  // classes in the order they were first recorded, and a simulation by layers.
  const bool imported = ds.source.rfind("imported", 0) == 0;
  throw Error(model_path + ": trained on " + std::to_string(model_classes.size()) + " classes (" + list(model_classes) +
              "), " + data_path + " has " + std::to_string(ds.classes.size()) + " (" + list(ds.classes) + ")" +
              (imported ? "; import the data with --classes in the model's order" : ""));
}

}  // namespace plies
