// Windowing episodes into sequences for the time-series models.
//
// A grasp's labelled segment runs from its first labelled reading (grasp
// onset: where the engine resets its state) to its last. Training windows
// start at onset and every `stride` readings after it, so the first window of
// each episode sees exactly what the streaming engine sees after reset. An
// episode shorter than the window trains whole (and from later starts, see
// cut_windows): nothing is dropped for being short.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "src/dataset.hpp"

namespace plies {

struct Segment {
  std::size_t episode = 0;
  std::size_t begin = 0, end = 0;  // reading rows [begin, end) of ds.readings
  int32_t label = 0;               // the episode's class
  std::size_t length() const { return end - begin; }
};

// The labelled segment of each listed episode, in order. An episode with no
// labelled reading is skipped.
std::vector<Segment> labelled_segments(const Dataset& ds, const std::vector<std::size_t>& episodes);

// "left out 2 of 10 episodes (no labelled reading): 3, 7" (at most 10 listed).
std::string left_out_message(const std::vector<std::size_t>& episodes, std::size_t of, const std::string& why);

struct Window {
  std::size_t segment = 0;  // index into the segments vector
  std::size_t begin = 0;    // first reading row
  std::size_t length = 0;   // readings: the window length, or the whole segment if it is shorter
};

// Windows for training. A segment longer than `length`: windows of
// `length` readings every `stride` readings from its onset, plus one ending
// at its end if the stride skipped the tail. A segment no longer than
// `length`: its suffixes, from onset and then every `stride` readings while
// at least `min_length` readings remain (0 = `length`): every episode
// trains whole, and short ones also from later starts (crops, the
// augmentation that matters on small sets of short episodes;
// docs/deep-models.md, "Windows"). A window is never longer than its segment.
std::vector<Window> cut_windows(const std::vector<Segment>& segments, std::size_t length, std::size_t stride,
                                std::size_t min_length = 0);

// The window, shortest suffix and stride a training run uses: the user's
// window and stride, or when 0, chosen from the episodes' labelled
// segments. Default window: the longest segment, at most kDefaultWindowCap
// readings. Shortest suffix: the shortest segment, at least a quarter of
// the window. Default stride: a quarter of the shortest suffix. On the
// simulated grasps and eFlesh slip data (300+ readings) this is window 128,
// stride 32, as before; on the Japanese vowels (7-26) window 26, suffixes
// down to 7 readings from every reading. `why` says what was chosen and
// from what, for the run's log.
inline constexpr std::size_t kDefaultWindowCap = 128;
struct Windowing {
  std::size_t window = 0, min_length = 0, stride = 0;
  std::size_t shorter = 0;  // segments shorter than the window
  std::string why;
};
Windowing choose_windowing(const std::vector<Segment>& segments, std::size_t window, std::size_t stride);

// Batches of window indices, each batch of windows of one length (so no
// padding is needed and every architecture, the bidirectional one included,
// sees exactly its windows). Windows are taken in `order`; a batch is emitted
// when it holds `batch` windows of its length; the partial batches follow,
// shortest length first. With one length this is `order` cut every `batch`.
std::vector<std::vector<std::size_t>> batches_by_length(const std::vector<Window>& windows,
                                                        const std::vector<std::size_t>& order, std::size_t batch);

}  // namespace plies
