// Export a deep model as self-contained TorchScript, loadable with
// torch.jit.load (Python) and torch::jit::load (C++), without plies:
//
//   m = torch.jit.load("model.pt")
//   logits = m.forward(window)        # window [B, T, C] or [T, C] raw readings -> [B, T, K] / [T, K]
//   state = m.init_state()            # streaming, one reading at a time:
//   for r in readings:                # r: [C] raw reading
//       logits_t, state = m.step(r, state)    # [K]
//   m.classes, m.channels, m.mean, m.scale, m.arch, m.spec, m.window
//
// m.window is bilstm's trailing window, 0 for the causal models (as
// Engine::streaming_window and the C API's plies_window).
//
// The scaler is inside (raw readings in). step() from init_state() gives
// exactly forward()'s per-step logits for causal models; for bilstm it runs
// forward() over the trailing `window` readings (the engine's semantics).
#pragma once

#include <string>

#include "infer/deep_model.hpp"
#include "train/image_trainer.hpp"

namespace plies {

// Writes `path` atomically. Throws plies::Error.
void export_torchscript(const DeepModel& m, const std::string& path);

// The image model (ResNet-18), self-contained the same way:
//
//   m = torch.jit.load("resnet18.pt")
//   logits = m.forward(x)          # x: float32 [B, 3, m.input, m.input], RGB on [0, 1] normalised
//                                  #    with m.mean / m.std (torchvision's ToTensor + Normalize) -> [B, K]
//   x = m.preprocess(crop)         # crop: uint8 [B, m.input, m.input, 3] BGR (OpenCV's order) -> x
//   sd = m.torchvision_state_dict()   # torchvision names, for
//                                     # torchvision.models.resnet18(num_classes=K).load_state_dict(sd)
//   m.classes, m.input, m.resize, m.crop, m.sensor_x, m.sensor_y, m.frame_width, m.frame_height,
//   m.weights_source
//
// forward() is the network alone (eval mode: batch norm's running
// statistics); the crop around the sensor and its resize are the caller's
// (docs/image-baseline.md gives them in OpenCV).
void export_torchscript(const ImageModel& m, const std::string& path);

}  // namespace plies
