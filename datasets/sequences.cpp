#include "datasets/sequences.hpp"

#include <algorithm>
#include <cstdint>
#include <map>

#include "src/error.hpp"
#include "src/splits.hpp"

namespace plies {

std::vector<Segment> labelled_segments(const Dataset& ds, const std::vector<std::size_t>& episodes) {
  std::vector<Segment> out;
  for (const std::size_t e : episodes) {
    const auto [begin, end] = ds.labelled_range(e);
    if (begin < end) out.push_back(Segment{e, begin, end, ds.labels[e]});
  }
  return out;
}

std::string left_out_message(const std::vector<std::size_t>& episodes, std::size_t of, const std::string& why) {
  return "left out " + std::to_string(episodes.size()) + " of " + std::to_string(of) + " episodes (" + why +
         "): " + episode_list(episodes);
}

std::vector<Window> cut_windows(const std::vector<Segment>& segments, std::size_t length, std::size_t stride,
                                std::size_t min_length) {
  if (length == 0 || stride == 0) throw UsageError("window length and stride must be at least 1");
  if (min_length == 0 || min_length > length) min_length = length;
  std::vector<Window> out;
  for (std::size_t s = 0; s < segments.size(); ++s) {
    const Segment& seg = segments[s];
    if (seg.length() == 0) continue;
    if (seg.length() <= length) {  // its suffixes: from onset, then every stride while min_length remain
      for (std::size_t b = seg.begin; b == seg.begin || b + min_length <= seg.end; b += stride)
        out.push_back({s, b, seg.end - b});
      continue;
    }
    std::size_t b = seg.begin;
    for (; b + length <= seg.end; b += stride) out.push_back({s, b, length});
    if (b - stride + length < seg.end) out.push_back({s, seg.end - length, length});
  }
  return out;
}

Windowing choose_windowing(const std::vector<Segment>& segments, std::size_t window, std::size_t stride) {
  Windowing w;
  std::size_t longest = 0, shortest = SIZE_MAX;
  std::vector<std::size_t> lengths;
  for (const auto& s : segments) {
    longest = std::max(longest, s.length());
    shortest = std::min(shortest, s.length());
    lengths.push_back(s.length());
  }
  if (segments.empty()) shortest = 0;
  std::string why;
  if (window > 0) {
    w.window = window;
    why = "window " + std::to_string(window) + " (given)";
  } else {
    w.window = std::max<std::size_t>(1, std::min(longest, kDefaultWindowCap));
    why = "window " + std::to_string(w.window) +
          (longest <= kDefaultWindowCap ? " (the longest labelled segment)"
                                        : " (the cap; the longest labelled segment is " + std::to_string(longest) + ")");
  }
  // The shortest suffix of a short segment that trains: the shortest
  // segment, at least a quarter of the window (so a few very short
  // episodes do not fill the batches with crumbs), at most the window.
  w.min_length = std::min(w.window, std::max(shortest, (w.window + 3) / 4));
  if (stride > 0) {
    w.stride = stride;
    why += ", stride " + std::to_string(stride) + " (given)";
  } else {
    w.stride = std::max<std::size_t>(1, w.min_length / 4);
    const std::string basis = w.min_length == w.window ? "the window"
                              : w.min_length == shortest
                                  ? "the shortest segment"
                                  : "the shortest suffix trained, " + std::to_string(w.min_length) +
                                        " readings: a quarter of the window";
    why += ", stride " + std::to_string(w.stride) + " (a quarter of " + basis + ")";
  }
  // Shorter than the window and long enough for a suffix after the whole
  // (cut_windows: a start every stride while min_length readings remain).
  std::size_t cut = 0;
  for (std::size_t n : lengths) w.shorter += n < w.window, cut += n < w.window && n >= w.min_length + w.stride;
  std::sort(lengths.begin(), lengths.end());
  why += "; " + std::to_string(segments.size()) + " episodes of " + std::to_string(shortest) + ".." +
         std::to_string(longest) + " labelled readings (median " +
         std::to_string(lengths.empty() ? 0 : lengths[lengths.size() / 2]) + ")";
  if (w.shorter && cut == 0)  // e.g. --window 500 on episodes of 20..79: no suffix is that long
    why += ", " + std::to_string(w.shorter) + " shorter than the window: each trains whole (no episode is long "
           "enough for a suffix of the shortest length trained, " + std::to_string(w.min_length) + " readings)";
  else if (w.shorter)
    why += ", " + std::to_string(w.shorter) + " shorter than the window: each trains whole and from every " +
           std::to_string(w.stride) + " readings on to its end, down to " + std::to_string(w.min_length) + " readings";
  w.why = why;
  return w;
}

std::vector<std::vector<std::size_t>> batches_by_length(const std::vector<Window>& windows,
                                                        const std::vector<std::size_t>& order, std::size_t batch) {
  std::vector<std::vector<std::size_t>> out;
  std::map<std::size_t, std::vector<std::size_t>> pending;  // length -> windows waiting
  for (const std::size_t i : order) {
    auto& p = pending[windows[i].length];
    p.push_back(i);
    if (p.size() == batch) {
      out.push_back(std::move(p));
      p.clear();
    }
  }
  for (auto& [length, p] : pending)
    if (!p.empty()) out.push_back(std::move(p));
  return out;
}

}  // namespace plies
