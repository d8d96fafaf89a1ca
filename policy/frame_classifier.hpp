// What the image policies read: a classifier of webcam frames, behind an
// interface so that policy/ depends on no trainer and no LibTorch (DESIGN.md:
// policy depends on infer and datasets). The reproduce library adapts
// train/'s ResNet-18 (ImagePredictor) to it (reproduce/image_classifier.hpp);
// a robot would adapt whatever runs its camera's model.
//
//   policy::FrameClassifierFactory make = ...;      // one classifier per worker thread
//   auto clf = make();
//   clf->predict_proba(frames.data(), frames.size(), cam.sensor_x(), cam.sensor_y(), proba.data());
//
// Letters: F frames, K classes.
#pragma once

#include <cstddef>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "datasets/frames.hpp"

namespace plies::policy {

class FrameClassifier {
 public:
  virtual ~FrameClassifier() = default;
  // Class names, index = class id; a grasp policy needs names that start
  // with the layer count ("0 layers" .. "3 layers", controller.hpp's class_layers).
  virtual std::vector<std::string> classes() const = 0;
  // What to call it in errors and reports (e.g. its model file).
  virtual std::string name() const = 0;
  // frames [F]: whole webcam frames; (sensor_x, sensor_y): where the sensor
  // sits in them, pixels (the crop's centre); proba [F, K] row-major, each
  // row a distribution. Throws plies::Error for a frame it cannot take (its
  // size), naming itself. Not const: an implementation may keep scratch
  // buffers; one object per thread.
  virtual void predict_proba(const Image* frames, std::size_t n, double sensor_x, double sensor_y, float* proba) = 0;
  std::size_t num_classes() const { return classes().size(); }
};

// Makes one classifier for one worker thread (run_cell calls it once per worker).
using FrameClassifierFactory = std::function<std::unique_ptr<FrameClassifier>()>;

}  // namespace plies::policy
