// Windowing episodes into training sequences: every episode trains whatever
// its length, the defaults follow the episodes, and batches hold one length.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "datasets/sequences.hpp"
#include "src/error.hpp"

using namespace plies;

namespace {
// Segments of the given lengths laid end to end.
std::vector<Segment> segments_of(const std::vector<std::size_t>& lengths) {
  std::vector<Segment> segs;
  std::size_t at = 0;
  for (std::size_t e = 0; e < lengths.size(); ++e) {
    segs.push_back({e, at, at + lengths[e], int32_t(e % 3)});
    at += lengths[e];
  }
  return segs;
}
}  // namespace

TEST(Sequences, EveryEpisodeOfThreeTo300ReadingsGetsWindows) {
  const std::vector<std::size_t> lengths = {3, 4, 7, 12, 31, 64, 127, 128, 129, 200, 300};
  const auto segs = segments_of(lengths);
  const auto windows = cut_windows(segs, 128, 32);
  std::set<std::size_t> covered;
  for (const auto& w : windows) {
    const Segment& s = segs[w.segment];
    covered.insert(w.segment);
    EXPECT_LE(w.length, 128u);
    EXPECT_GE(w.begin, s.begin);
    EXPECT_LE(w.begin + w.length, s.end);
    if (s.length() <= 128) {  // a short episode is one window: itself, whole
      EXPECT_EQ(w.begin, s.begin);
      EXPECT_EQ(w.length, s.length());
    } else {
      EXPECT_EQ(w.length, 128u);
    }
  }
  EXPECT_EQ(covered.size(), segs.size());
  // A long segment: from onset every stride, plus one that ends at its end.
  std::vector<std::size_t> starts;
  for (const auto& w : windows)
    if (w.segment == 10) starts.push_back(w.begin - segs[10].begin);
  EXPECT_EQ(starts, (std::vector<std::size_t>{0, 32, 64, 96, 128, 160, 172}));
  EXPECT_THROW(cut_windows(segs, 0, 1), UsageError);
}

TEST(Sequences, ShortSegmentsTrainWholeAndFromLaterStarts) {
  // 15 readings, window 26, suffixes down to 7 from every reading: starts 0..8.
  const auto segs = segments_of({15, 5});
  const auto windows = cut_windows(segs, 26, 1, 7);
  std::vector<std::pair<std::size_t, std::size_t>> got;  // (start within the segment, length)
  for (const auto& w : windows) got.emplace_back(w.begin - segs[w.segment].begin, w.length);
  std::vector<std::pair<std::size_t, std::size_t>> want;
  for (std::size_t b = 0; b <= 8; ++b) want.emplace_back(b, 15 - b);
  want.emplace_back(0, 5);  // shorter than the shortest suffix: whole, once
  EXPECT_EQ(got, want);
}

TEST(Sequences, DefaultWindowFollowsTheEpisodes) {
  // Short episodes (the Japanese vowels: 7 to 26 readings): the longest as
  // the window, suffixes down to the shortest from every reading.
  auto w = choose_windowing(segments_of({7, 12, 26, 15}), 0, 0);
  EXPECT_EQ(w.window, 26u);
  EXPECT_EQ(w.min_length, 7u);
  EXPECT_EQ(w.stride, 1u);
  EXPECT_EQ(w.shorter, 3u);
  EXPECT_EQ(w.why,
            "window 26 (the longest labelled segment), stride 1 (a quarter of the shortest segment); 4 episodes of "
            "7..26 labelled readings (median 15), 3 shorter than the window: each trains whole and from every 1 "
            "readings on to its end, down to 7 readings");
  // Long episodes (the reference work's grasps: ~350 readings): the cap and
  // a quarter of it, as before.
  w = choose_windowing(segments_of({350, 340}), 0, 0);
  EXPECT_EQ(w.window, kDefaultWindowCap);
  EXPECT_EQ(w.min_length, kDefaultWindowCap);
  EXPECT_EQ(w.stride, 32u);
  EXPECT_NE(w.why.find("window 128 (the cap; the longest labelled segment is 350), stride 32 (a quarter of the window)"),
            std::string::npos)
      << w.why;
  // One very short episode among long ones: suffixes no shorter than a
  // quarter of the window.
  w = choose_windowing(segments_of({350, 340, 20}), 0, 0);
  EXPECT_EQ(w.window, 128u);
  EXPECT_EQ(w.min_length, 32u);
  EXPECT_EQ(w.stride, 8u);
  EXPECT_EQ(w.shorter, 1u);
  EXPECT_NE(w.why.find("stride 8 (a quarter of the shortest suffix trained, 32 readings: a quarter of the window)"),
            std::string::npos)
      << w.why;
  // Given values are kept and said to be given.
  w = choose_windowing(segments_of({350}), 64, 8);
  EXPECT_EQ(w.window, 64u);
  EXPECT_EQ(w.stride, 8u);
  EXPECT_NE(w.why.find("window 64 (given), stride 8 (given)"), std::string::npos) << w.why;
  EXPECT_EQ(choose_windowing(segments_of({1}), 0, 0).stride, 1u);
  // A window far past every episode: the shortest suffix (a quarter of it) is
  // longer than them all, so each trains whole and nothing is cut.
  w = choose_windowing(segments_of({20, 79}), 500, 10);
  EXPECT_EQ(w.min_length, 125u);
  EXPECT_NE(w.why.find("2 shorter than the window: each trains whole (no episode is long enough for a suffix of the "
                       "shortest length trained, 125 readings)"),
            std::string::npos)
      << w.why;
}

TEST(Sequences, BatchesHoldOneLengthAndEveryWindowOnce) {
  const auto segs = segments_of({5, 5, 9, 5, 200, 9, 5});
  const auto windows = cut_windows(segs, 64, 16);
  std::vector<std::size_t> order(windows.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = order.size() - 1 - i;
  const auto batches = batches_by_length(windows, order, 3);
  std::vector<std::size_t> seen;
  for (const auto& b : batches) {
    ASSERT_FALSE(b.empty());
    EXPECT_LE(b.size(), 3u);
    for (auto i : b) EXPECT_EQ(windows[i].length, windows[b[0]].length);
    seen.insert(seen.end(), b.begin(), b.end());
  }
  std::sort(seen.begin(), seen.end());
  for (std::size_t i = 0; i < seen.size(); ++i) EXPECT_EQ(seen[i], i);
  // One length: exactly `order` cut every `batch` (so equal-length data
  // trains exactly as before variable lengths were supported).
  const auto one = cut_windows(segments_of({300, 300}), 64, 16);
  std::vector<std::size_t> ord(one.size());
  for (std::size_t i = 0; i < ord.size(); ++i) ord[i] = (i * 7) % ord.size();
  const auto cut = batches_by_length(one, ord, 4);
  std::vector<std::size_t> flat;
  for (const auto& b : cut) flat.insert(flat.end(), b.begin(), b.end());
  EXPECT_EQ(flat, ord);
  for (std::size_t i = 0; i + 1 < cut.size(); ++i) EXPECT_EQ(cut[i].size(), 4u);
}

TEST(Sequences, LeftOutMessageNamesTheEpisodes) {
  EXPECT_EQ(left_out_message({3, 7}, 10, "no labelled reading"),
            "left out 2 of 10 episodes (no labelled reading): 3, 7");
}
