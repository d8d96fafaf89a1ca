// train/'s ResNet-18 (ImagePredictor, LibTorch inside) behind policy/'s
// FrameClassifier interface, so that the image policies run it without
// policy/ depending on train/ or LibTorch.
//
//   auto model = std::make_shared<const plies::ImageModel>(plies::load_image_model("resnet18.plies"));
//   plies::policy::CellSensors s;
//   s.image = plies::reproduce::resnet_classifier_factory(model, "resnet18.plies");
//   s.camera = plies::reproduce::camera_for(*model, "resnet18.plies");
#pragma once

#include <memory>
#include <string>

#include "datasets/simulator.hpp"
#include "policy/frame_classifier.hpp"
#include "train/image_trainer.hpp"

namespace plies::reproduce {

// One ImagePredictor per call, on one LibTorch thread (run_cell's workers
// are the parallelism). `name` names the model in errors (its file).
policy::FrameClassifierFactory resnet_classifier_factory(std::shared_ptr<const ImageModel> model,
                                                         const std::string& name);

// The trial world's webcam for a model: the frame width it was trained on
// (frames of another size are refused by the predictor). plies::Error naming
// `name` when the model's frames are not the simulated camera's 4:3.
CameraOptions camera_for(const ImageModel& model, const std::string& name);

}  // namespace plies::reproduce
