#include "train/deep_eval.hpp"

#include <algorithm>

#include "datasets/sequences.hpp"
#include "src/error.hpp"

namespace plies {

void check_deep_model_matches(const DeepModel& m, const Dataset& ds, const std::string& model_path,
                              const std::string& data_path) {
  check_channel_names(m.channels, ds, model_path, data_path);
  check_class_names(m.classes, ds, model_path, data_path);
}

Evaluation evaluate_deep(const DeepModel& m, const Dataset& ds, const std::vector<std::size_t>& episodes,
                         EpisodeRule rule, std::size_t vote_window) {
  check_deep_model_matches(m, ds, "model", "data");
  const std::size_t K = ds.num_classes();
  DeepSequencePredictor pred(m);
  Evaluation ev = start_evaluation(K, rule);
  const auto segments = labelled_segments(ds, episodes);
  std::size_t longest = 1;
  for (const Segment& s : segments) longest = std::max(longest, s.length());
  Vote vote = episode_vote(vote_window, longest, K);
  std::vector<float> proba;
  for (const Segment& s : segments) {
    proba.resize(s.length() * K);
    pred.predict(ds.reading(s.begin), s.length(), proba.data());
    vote.reset();
    for (std::size_t t = 0; t < s.length(); ++t) {
      const int32_t y = ds.reading_label(s.begin + t, s.episode);
      if (y < 0) continue;
      const float* p = proba.data() + t * K;
      const int arg = int(std::max_element(p, p + K) - p);  // first max: ties to the smallest class
      ev.reading.add(y, arg);
      vote.add(arg, p);
    }
    close_episode(ev, s.episode, s.label, vote);
  }
  return ev;
}

}  // namespace plies
