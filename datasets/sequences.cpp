#include "datasets/sequences.hpp"

#include <algorithm>

#include "src/error.hpp"

namespace plies {

std::vector<Segment> labelled_segments(const Dataset& ds, const std::vector<std::size_t>& episodes) {
  std::vector<Segment> out;
  for (const std::size_t e : episodes) {
    Segment s{e, 0, 0, ds.labels[e]};
    bool any = false;
    for (auto i = std::size_t(ds.episode_offsets[e]); i < std::size_t(ds.episode_offsets[e + 1]); ++i) {
      if (ds.reading_label(i, e) < 0) continue;
      if (!any) s.begin = i;
      s.end = i + 1;
      any = true;
    }
    if (any) out.push_back(s);
  }
  return out;
}

std::vector<Window> cut_windows(const std::vector<Segment>& segments, std::size_t length, std::size_t stride) {
  if (length == 0 || stride == 0) throw UsageError("window length and stride must be at least 1");
  std::vector<Window> out;
  std::size_t longest = 0;
  for (std::size_t s = 0; s < segments.size(); ++s) {
    const Segment& seg = segments[s];
    longest = std::max(longest, seg.length());
    if (seg.length() < length) continue;
    std::size_t b = seg.begin;
    for (; b + length <= seg.end; b += stride) out.push_back({s, b});
    if (b - stride + length < seg.end) out.push_back({s, seg.end - length});
  }
  if (out.empty())
    throw UsageError("window of " + std::to_string(length) + " readings is longer than every episode's labelled " +
                     "segment (longest: " + std::to_string(longest) + "); choose --window <= " + std::to_string(longest));
  return out;
}

}  // namespace plies
