#include "train/deep_eval.hpp"

#include <algorithm>

#include "datasets/sequences.hpp"
#include "src/error.hpp"

namespace plies {

void check_deep_model_matches(const DeepModel& m, const Dataset& ds, const std::string& model_path,
                              const std::string& data_path) {
  if (m.channels != ds.channels)
    throw Error(model_path + ": trained on " + std::to_string(m.channels.size()) + " channels, " + data_path +
                " has " + std::to_string(ds.channels.size()) + " (or other names)");
  if (m.classes.size() != ds.classes.size())
    throw Error(model_path + ": trained on " + std::to_string(m.classes.size()) + " classes, " + data_path +
                " has " + std::to_string(ds.classes.size()));
}

Evaluation evaluate_deep(const DeepModel& m, const Dataset& ds, const std::vector<std::size_t>& episodes) {
  check_deep_model_matches(m, ds, "model", "data");
  const std::size_t K = ds.num_classes();
  DeepSequencePredictor pred(m);
  Evaluation ev{ConfusionMatrix(K), ConfusionMatrix(K), {}};
  std::vector<float> proba;
  for (const Segment& s : labelled_segments(ds, episodes)) {
    proba.resize(s.length() * K);
    pred.predict(ds.reading(s.begin), s.length(), proba.data());
    std::vector<int64_t> votes(K, 0);
    for (std::size_t t = 0; t < s.length(); ++t) {
      const int32_t y = ds.reading_label(s.begin + t, s.episode);
      if (y < 0) continue;
      const float* p = proba.data() + t * K;
      const int arg = int(std::max_element(p, p + K) - p);  // first max: ties to the smallest class
      ev.reading.add(y, arg);
      ++votes[std::size_t(arg)];
    }
    add_episode_votes(ev, s.episode, s.label, votes);
  }
  return ev;
}

}  // namespace plies
