// Export a deep model as self-contained TorchScript, loadable with
// torch.jit.load (Python) and torch::jit::load (C++), without plies:
//
//   m = torch.jit.load("model.pt")
//   logits = m.forward(window)        # window [B, T, C] or [T, C] raw readings -> [B, T, K] / [T, K]
//   state = m.init_state()            # streaming, one reading at a time:
//   for r in readings:                # r: [C] raw reading
//       logits_t, state = m.step(r, state)    # [K]
//   m.classes, m.channels, m.mean, m.scale, m.arch, m.window
//
// The scaler is inside (raw readings in). step() from init_state() gives
// exactly forward()'s per-step logits for causal models; for bilstm it runs
// forward() over the trailing `window` readings (the engine's semantics).
#pragma once

#include <string>

#include "infer/deep_model.hpp"

namespace plies {

// Writes `path` atomically. Throws plies::Error.
void export_torchscript(const DeepModel& m, const std::string& path);

}  // namespace plies
