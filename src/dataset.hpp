// The dataset: every reading of every episode, in memory, as stored on disk
// (docs/dataset-format.md). Channel count, class count and rate are data,
// never constants: the same code serves 15-channel ReSkin at 400 Hz, a
// 30-channel two-board recording at 100 Hz and 3- to 9-channel sensor sets.
//
// Dimension letters used across plies:
//   N readings (all episodes concatenated), C channels, E episodes, K classes.
#pragma once

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace plies {

// One per-episode metadata column (cloth, layers, file name, split, ...).
// Numeric columns hold `numbers`, text columns hold `texts`; exactly one is
// filled, with E entries.
struct MetaColumn {
  std::string name;
  bool is_numeric = false;
  std::vector<double> numbers;
  std::vector<std::string> texts;

  // The value of episode e as text (numbers printed with %g).
  std::string text(std::size_t e) const;
};

// Per-reading label meaning "not part of the labelled segment" (approach,
// release). Classifiers train and test on readings with a label >= 0.
inline constexpr int32_t kUnlabelled = -1;

// Camera frames beside the readings (optional; docs/dataset-format.md,
// "/frames"). Frames are kept as the image files a webcam or a folder gives
// (JPEG or PNG bytes), so an import stores them untouched and a simulated
// camera's compression is part of what it shows; datasets/ decodes them
// (OpenCV), src/ never does. Each frame belongs to one reading: the last
// reading at or before the frame's time, and it takes that reading's label.
// Letters: F frames.
struct Frames {
  int width = 0, height = 0;           // pixels of every decoded frame (3 channels)
  double fps = 0.0;                    // nominal frame rate
  // Where the sensor sits in the frame (pixels): the centre of the
  // reference recipe's crop (360 x 360 at 640 x 480).
  double sensor_x = 0.0, sensor_y = 0.0;
  int crop = 0;                        // side of that crop in pixels (0: the whole frame)
  std::vector<uint8_t> encoded;        // every frame's file bytes, concatenated
  std::vector<int64_t> byte_offsets;   // [F+1] frame f is encoded[byte_offsets[f] .. byte_offsets[f+1])
  std::vector<int64_t> episode_offsets;// [E+1] episode e owns frames episode_offsets[e] .. [e+1]-1 (may be empty)
  std::vector<int64_t> reading;        // [F] global row (into Dataset::readings) of the frame's reading
  std::vector<double> timestamps;      // [F] seconds since the episode's start

  bool empty() const { return reading.empty(); }
  std::size_t size() const { return reading.size(); }
  std::size_t episode_frames(std::size_t e) const {
    return std::size_t(episode_offsets[e + 1] - episode_offsets[e]);
  }
};

// A provenance string (a dataset's `source`, a model's training record)
// that says the data was simulated: every report made from it says so.
inline bool is_simulated_source(const std::string& source) { return source.rfind("simulated", 0) == 0; }

struct Dataset;
// MESSAGE, prefixed with the file DS was read from (if any): an error about
// the data's contents (one class, too few episodes for the folds) names the
// file as every other bad input does.
std::string in_file(const Dataset& ds, const std::string& message);

struct Dataset {
  std::vector<std::string> classes;   // [K] class names, index = class id
  std::vector<std::string> channels;  // [C] channel names
  double rate_hz = 0.0;               // nominal sampling rate
  std::string source;                 // provenance, e.g. "simulated: plies simulate --seed 1"
  std::string file;                   // the file it was read from ("" if made in memory); not stored

  std::vector<float> readings;           // [N, C] row-major, float32
  std::vector<int64_t> episode_offsets;  // [E+1]; episode e is rows offsets[e] .. offsets[e+1]-1
  std::vector<int32_t> labels;           // [E] class id of each episode

  // Optional arrays: empty when absent.
  std::vector<double> timestamps;        // [N] seconds since the episode's start
  std::vector<int32_t> reading_labels;   // [N] class id or kUnlabelled
  std::vector<int64_t> groups;           // [E] CV group id; absent = one group per episode
  std::vector<MetaColumn> episode_meta;  // per-episode columns
  Frames frames;                         // camera frames; empty when the data has no camera

  std::size_t num_channels() const { return channels.size(); }
  std::size_t num_classes() const { return classes.size(); }
  std::size_t num_episodes() const { return labels.size(); }
  std::size_t num_readings() const { return episode_offsets.empty() ? 0 : std::size_t(episode_offsets.back()); }
  std::size_t episode_length(std::size_t e) const {
    return std::size_t(episode_offsets[e + 1] - episode_offsets[e]);
  }
  const float* reading(std::size_t i) const { return readings.data() + i * num_channels(); }
  // The label of reading i: its per-reading label if stored, else its episode's.
  int32_t reading_label(std::size_t i, std::size_t episode) const {
    return reading_labels.empty() ? labels[episode] : reading_labels[i];
  }
  // Episode e's labelled span, rows [first, second): from its first labelled
  // reading to its last, unlabelled ones between them included; empty (first ==
  // second) when none is labelled. What training cuts windows from and what
  // evaluation streams a model over, after a reset at its start.
  std::pair<std::size_t, std::size_t> labelled_range(std::size_t e) const;
  // The CV group of episode e.
  int64_t group(std::size_t e) const { return groups.empty() ? int64_t(e) : groups[e]; }
  // The metadata column of that name, or nullptr.
  const MetaColumn* meta(const std::string& name) const;
  bool is_simulated() const { return is_simulated_source(source); }

  // Appends one episode; `rows` is [n, C] row-major. Optional per-reading
  // arrays, when given, must have n entries (and be given for every episode).
  void add_episode(const float* rows, std::size_t n, int32_t label,
                   const double* times = nullptr, const int32_t* row_labels = nullptr);

  // Checks every invariant (shapes, offsets monotone, labels in range,
  // finite readings). Throws plies::Error("<where>: <what>").
  void validate(const std::string& where) const;
};

// Per-class counts: episodes and labelled readings.
struct ClassCounts {
  std::vector<std::size_t> episodes;  // [K]
  std::vector<std::size_t> readings;  // [K] readings with that label
};
ClassCounts count_classes(const Dataset& ds);

// Per-channel mean and standard deviation (population) over all readings,
// accumulated in double.
struct ChannelStats {
  std::vector<double> mean, std;  // [C]
};
ChannelStats channel_stats(const Dataset& ds);

// A model scores data by class index, so the data's class names must be the
// model's, in its order: throws Error "<model_path>: trained on classes a, b;
// <data_path> has b, a" otherwise.
void check_class_names(const std::vector<std::string>& model_classes, const Dataset& ds, const std::string& model_path,
                       const std::string& data_path);
// The same for channels, which a model reads by position: "<model_path>:
// trained on 15 channels (m0_x,...), <data_path> has 3 (a,b,c)".
void check_channel_names(const std::vector<std::string>& model_channels, const Dataset& ds,
                         const std::string& model_path, const std::string& data_path);

}  // namespace plies
