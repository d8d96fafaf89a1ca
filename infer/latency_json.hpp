// A LatencyHistogram as JSON, in microseconds: the one layout that
// `plies run --json` and the policy's realtime cells both write.
#pragma once

#include <nlohmann/json.hpp>

#include "infer/realtime_loop.hpp"

namespace plies {

inline nlohmann::json latency_json(const LatencyHistogram& h) {
  return {{"p50_us", double(h.percentile(0.5)) / 1e3},    {"p99_us", double(h.percentile(0.99)) / 1e3},
          {"p999_us", double(h.percentile(0.999)) / 1e3}, {"max_us", double(h.max()) / 1e3},
          {"mean_us", h.mean() / 1e3},                    {"count", h.count()}};
}

}  // namespace plies
