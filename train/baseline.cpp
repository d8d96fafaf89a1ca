#include "train/baseline.hpp"

#include <algorithm>
#include <limits>

namespace plies {

TrainingBaseline training_baseline(const Dataset& ds, const std::vector<std::size_t>& episodes) {
  const std::size_t C = ds.num_channels();
  TrainingBaseline b;
  if (episodes.empty() || C == 0) return b;
  b.lo.assign(C, std::numeric_limits<float>::infinity());
  b.hi.assign(C, -std::numeric_limits<float>::infinity());
  std::vector<double> sum(C, 0.0);
  std::size_t n_rest = 0;
  for (std::size_t e : episodes) {
    const std::size_t first = std::size_t(ds.episode_offsets[e]), n = ds.episode_length(e);
    const std::size_t onset = ds.labelled_range(e).first - first;  // 0 when nothing is labelled
    const std::size_t m = onset >= 8 ? onset : std::min<std::size_t>(20, n);
    for (std::size_t i = 0; i < m; ++i)
      for (std::size_t c = 0; c < C; ++c) {
        const float v = ds.reading(first + i)[c];
        b.lo[c] = std::min(b.lo[c], v);
        b.hi[c] = std::max(b.hi[c], v);
        sum[c] += v;
      }
    n_rest += m;
    ++b.episodes;
  }
  b.centre.resize(C);
  for (std::size_t c = 0; c < C; ++c) b.centre[c] = std::clamp(float(sum[c] / double(n_rest)), b.lo[c], b.hi[c]);
  b.rate_hz = ds.rate_hz;
  return b;
}

}  // namespace plies
