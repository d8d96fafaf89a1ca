// The no-contact field of the training episodes, stored in every model file
// `plies train` writes (infer/training_baseline.hpp), so the live loop can
// warn when the board has drifted past what the model has seen.
#pragma once

#include <vector>

#include "infer/training_baseline.hpp"
#include "src/dataset.hpp"

namespace plies {

// Per episode, the baseline is the mean of its readings before the grasp
// onset (its first labelled reading) when it has at least 8 of them, else of
// its first 20 readings (recordings that start in contact make this an upper
// bound of the spread); the result spans those baselines per channel.
TrainingBaseline training_baseline(const Dataset& ds, const std::vector<std::size_t>& episodes);

}  // namespace plies
