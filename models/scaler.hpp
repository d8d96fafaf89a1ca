// StandardScaler, train side: z = (x - mean) / scale with population std,
// accumulated in double; a channel whose std is near zero gets scale 1
// (scikit-learn's _handle_zeros_in_scale). Fit on the training split only.
#pragma once

#include <cstddef>

#include "infer/classical.hpp"

namespace plies {

// X: [n, C] row-major. Throws Error if n == 0.
Scaler fit_scaler(const float* X, std::size_t n, std::size_t C);

// Z = scaler(X) for n rows of C channels (Z may alias X).
void apply_scaler(const Scaler& s, const float* X, std::size_t n, float* Z);

}  // namespace plies
