#include "reproduce/image_classifier.hpp"

#include "src/error.hpp"

namespace plies::reproduce {

namespace {

class ResnetClassifier final : public policy::FrameClassifier {
 public:
  ResnetClassifier(std::shared_ptr<const ImageModel> m, std::string name)
      : model_(std::move(m)), name_(std::move(name)), pred_(*model_, /*threads=*/1) {}
  std::vector<std::string> classes() const override { return model_->classes; }
  std::string name() const override { return name_; }
  void predict_proba(const Image* frames, std::size_t n, double sensor_x, double sensor_y, float* proba) override {
    try {
      pred_.predict_proba(frames, n, sensor_x, sensor_y, proba);
    } catch (const Error& e) {
      throw Error(name_ + ": " + e.what());
    }
  }

 private:
  std::shared_ptr<const ImageModel> model_;  // outlives the predictor
  std::string name_;
  ImagePredictor pred_;
};

}  // namespace

policy::FrameClassifierFactory resnet_classifier_factory(std::shared_ptr<const ImageModel> model,
                                                         const std::string& name) {
  if (!model) throw Error(name + ": no image model");
  return [model, name]() -> std::unique_ptr<policy::FrameClassifier> {
    return std::make_unique<ResnetClassifier>(model, name);
  };
}

CameraOptions camera_for(const ImageModel& model, const std::string& name) {
  CameraOptions cam;
  cam.width = model.frame_width;
  if (model.frame_width <= 0 || cam.height() != model.frame_height)
    throw Error(name + ": the model was trained on " + std::to_string(model.frame_width) + " x " +
                std::to_string(model.frame_height) +
                " frames; the simulated webcam gives 4:3 frames (plies simulate --camera)");
  return cam;
}

}  // namespace plies::reproduce
