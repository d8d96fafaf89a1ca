#include "train/baseline.hpp"

#include <algorithm>

namespace plies {

TrainingBaseline training_baseline(const Dataset& ds, const std::vector<std::size_t>& episodes) {
  const std::size_t C = ds.num_channels();
  TrainingBaseline b;
  if (episodes.empty() || C == 0) return b;
  b.lo.assign(C, 0.0f);
  b.hi.assign(C, 0.0f);
  std::vector<double> sum(C, 0.0), mean(C);
  for (std::size_t e : episodes) {
    const std::size_t first = std::size_t(ds.episode_offsets[e]), n = ds.episode_length(e);
    std::size_t onset = 0;
    while (onset < n && ds.reading_label(first + onset, e) < 0) ++onset;
    const std::size_t m = onset >= 8 && onset < n ? onset : std::min<std::size_t>(20, n);
    std::fill(mean.begin(), mean.end(), 0.0);
    for (std::size_t i = 0; i < m; ++i)
      for (std::size_t c = 0; c < C; ++c) mean[c] += ds.reading(first + i)[c];
    for (std::size_t c = 0; c < C; ++c) {
      const auto v = float(mean[c] / double(m));
      b.lo[c] = b.episodes ? std::min(b.lo[c], v) : v;
      b.hi[c] = b.episodes ? std::max(b.hi[c], v) : v;
      sum[c] += v;
    }
    ++b.episodes;
  }
  b.centre.resize(C);
  for (std::size_t c = 0; c < C; ++c)
    b.centre[c] = std::clamp(float(sum[c] / double(b.episodes)), b.lo[c], b.hi[c]);
  return b;
}

}  // namespace plies
