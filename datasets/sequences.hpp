// Windowing episodes into sequences for the time-series models.
//
// A grasp's labelled segment runs from its first labelled reading (grasp
// onset: where the engine resets its state) to its last. Training windows
// start at onset and every `stride` readings after it, so the first window of
// each episode sees exactly what the streaming engine sees after reset.
#pragma once

#include <cstddef>
#include <cstdint>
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

struct Window {
  std::size_t segment = 0;  // index into the segments vector
  std::size_t begin = 0;    // first reading row
};

// Windows of `length` readings every `stride` readings from each segment's
// onset, plus one ending at the segment's end if the stride skipped the tail.
// Segments shorter than `length` give none. Throws UsageError if no segment
// is long enough, naming the longest.
std::vector<Window> cut_windows(const std::vector<Segment>& segments, std::size_t length, std::size_t stride);

}  // namespace plies
