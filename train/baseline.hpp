// The no-contact field of the training episodes, stored in every model file
// `plies train` writes (infer/training_baseline.hpp), so the live loop can
// warn when the board has drifted past what the model has seen.
#pragma once

#include <vector>

#include "infer/training_baseline.hpp"
#include "src/dataset.hpp"

namespace plies {

// The readings at rest are each episode's readings before the grasp onset
// (its first labelled reading) when it has at least 8, else its first 20
// (recordings that start in contact make that an overestimate of the
// spread). lo and hi are their per-channel minimum and maximum, centre their
// mean: a live baseline that averages readings like them (an exponential
// average is a convex combination) stays inside [lo, hi], so the drift check
// does not fire on the data the model was trained on.
TrainingBaseline training_baseline(const Dataset& ds, const std::vector<std::size_t>& episodes);

}  // namespace plies
