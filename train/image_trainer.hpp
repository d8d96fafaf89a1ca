// The image baseline: torchvision's ResNet-18 (models/resnet18.hpp) trained
// on camera frames with the reference recipe, evaluated on the same
// episode-grouped splits as the tactile models, saved in the native model
// file (kind "resnet18"), and run on frames by ImagePredictor. This header
// is LibTorch-free; image_trainer.cpp holds the LibTorch and OpenCV work.
//
//   plies::ImageTrainOptions o;                 // the recipe: Adam 1e-3, batch 64, 30 epochs
//   o.weights = "resnet18_imagenet.pt";         // torchvision weights, or "" = from scratch
//   plies::ImageModel m = plies::train_image_model(ds, split.train, o);
//   plies::save_image_model(m, "resnet18.plies");
//   plies::ImagePredictor pred(m);              // one per thread
//   pred.predict_proba(&frame, 1, ds.frames.sensor_x, ds.frames.sensor_y, proba);
//
// The recipe (the reference's appendix A.2, at any frame size): a square
// crop of side `crop` (Frames::crop; 360 px at 640 x 480) around the sensor
// is resized to `resize` = round(input * 256 / 224) pixels; training takes
// a random input x input crop of that and flips it horizontally with
// probability 1/2, evaluation its centre input x input crop (torchvision's
// Resize(256) + RandomCrop(224) / CenterCrop(224), with the sensor crop
// first). input = round(crop * 224 / 360) unless given, so 640 x 480 frames
// train at 224 x 224 and 160 x 120 frames (crop 90) at 56 x 56. Pixels
// enter the network as RGB on [0, 1], normalised with ImageNet's mean and
// std (frames are BGR: converted).
//
// Samples are frames: each frame takes its reading's label, frames of
// unlabelled readings are skipped, and the split is by episode, so the
// image and tactile models are scored on the same episodes.
// Letters: B batch, F frames, K classes.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "datasets/frames.hpp"
#include "infer/model_file.hpp"
#include "infer/vote.hpp"
#include "models/spec.hpp"
#include "src/dataset.hpp"
#include "train/cv.hpp"

namespace plies {

inline constexpr const char* kImageModelKind = "resnet18";
inline constexpr std::array<float, 3> kImageNetMean = {0.485f, 0.456f, 0.406f};  // RGB
inline constexpr std::array<float, 3> kImageNetStd = {0.229f, 0.224f, 0.225f};

struct ImageTrainOptions {
  int epochs = 30, batch = 64;
  double lr = 1e-3;             // Adam, constant (the reference's recipe)
  int input = 0;                // network input side; 0 = round(crop * 224 / 360)
  std::string weights;          // torchvision weights file ("" = train from scratch)
  double val_frac = 0.15;       // of each class's training episodes: picks the best epoch's weights
  int patience = 0;             // epochs without a better validation score before stopping; 0 = no early stopping
  uint64_t seed = 0;
  int threads = 0;              // LibTorch intra-op threads; 0 = all cores
  std::string checkpoint;       // file to checkpoint to after every epoch ("" = none)
  bool resume = false;          // continue from `checkpoint` if it exists
  int stop_after = 0;           // at most this many epochs in this call (0 = no limit)
  std::string metrics_log;      // JSON lines, one per epoch ("" = none)
  bool progress = true;         // terminal progress bar
  std::string label;            // progress bar label
};

// UsageError naming the first out-of-range option as its CLI flag (`--batch`).
void check_image_train_options(const ImageTrainOptions& o);

// True for "resnet18", the name of the image model's SPEC:
//   resnet18                         the recipe (input from the crop, from scratch)
//   resnet18:input=56,epochs=6       smaller input, fewer epochs (sweeps, --quick)
//   resnet18:weights=FILE            start from torchvision weights
bool is_image_model(const std::string& name);
// Applies a resnet18 SPEC's parameters (input, weights, epochs, batch, lr)
// to `base`; UsageError for an unknown parameter or a bad value.
ImageTrainOptions image_options_from_spec(const ModelSpec& spec, ImageTrainOptions base = {});

// Throws Error("<where>: no camera frames (plies simulate --camera, or import --frames)").
void require_frames(const Dataset& ds, const std::string& where);

// Reads torchvision weights FILE as training would (models/resnet18.hpp), so
// that a command with a long way to go before its image model (plies
// reproduce) fails at once on a file that is no weights. Throws Error.
void check_image_weights(const std::string& path);

// The crop, resize and input sides the recipe gives for these frames (and
// an input side, 0 = from the crop).
struct ImageGeometry {
  int crop = 0, resize = 0, input = 0;
  double sensor_x = 0, sensor_y = 0;  // the crop's centre
};
ImageGeometry image_geometry(const Frames& frames, int input);

struct ImageModel {  // plain data, LibTorch-free
  std::string spec = kImageModelKind;
  std::vector<std::string> classes;    // [K]
  int input = 0;                       // network input side (pixels)
  int resize = 0;                      // the sensor crop is resized to resize x resize before the input crop
  int crop = 0;                        // side of the square crop around the sensor, in frame pixels
  int frame_width = 0, frame_height = 0;  // the frames it was trained on (others are refused)
  double sensor_x = 0, sensor_y = 0;   // the sensor in those frames (the crop's default centre)
  std::array<float, 3> mean = kImageNetMean, std = kImageNetStd;  // RGB on [0, 1]
  // torchvision names -> row-major values: every parameter and BN running
  // statistic (models/resnet18.hpp, resnet18_tensor_shapes).
  std::map<std::string, std::vector<float>> weights;
  std::string weights_source;          // "torchvision weights from FILE" (+ head note) or "from scratch"
  nlohmann::json training;             // epochs, seed, history, throughput, split sizes
  std::size_t num_classes() const { return classes.size(); }
};

// Trains on the labelled frames of `train_episodes`, keeping the weights of
// the epoch with the best frame-level balanced accuracy on a stratified,
// episode-grouped validation split of them (none if val_frac = 0 or too few
// episodes: the last epoch). Same seed and threads: same weights. Throws
// Error (no frames, no labelled frame) or UsageError (bad option).
ImageModel train_image_model(const Dataset& ds, const std::vector<std::size_t>& train_episodes,
                             const ImageTrainOptions& o);

// Native model file, kind "resnet18": config (classes, sizes, sensor,
// normalisation, provenance, training record) + one F32 tensor per weight.
void save_image_model(const ImageModel& m, const std::string& path);
ImageModel load_image_model(const std::string& path);
ModelFile image_model_to_file(const ImageModel& m);
// Checks every weight's name, shape and value; names the file.
ImageModel image_model_from_file(const ModelFile& f);
// Whether `path` is a plies model file of kind "resnet18" (reads the header only).
bool is_image_model_file(const std::string& path);

// Runs the network as models/resnet18.hpp's FoldedResNet18 (batch norms
// folded into the convs, weights prepacked for oneDNN once here): the same
// logits as the trained module within float rounding, 1.3-1.9x faster than
// torchvision in Python at batch 1 and 21 (docs/image-baseline.md).
class ImagePredictor {  // LibTorch inside (pimpl); one per thread
 public:
  // threads > 0 sets LibTorch's intra-op threads (a process-wide setting);
  // 0 leaves them as they are.
  explicit ImagePredictor(const ImageModel& m, int threads = 1);
  ~ImagePredictor();
  ImagePredictor(const ImagePredictor&) = delete;
  ImagePredictor& operator=(const ImagePredictor&) = delete;
  std::size_t num_classes() const;
  const ImageModel& model() const;
  // frames: full webcam frames of the size the model was trained on (the
  // crop is taken around (sensor_x, sensor_y) with side `crop`, centre crop
  // at test); proba: [n, K] softmax, row-major. Throws Error for a frame of
  // another size or byte count ("frame 0 is 32 x 24, the model takes 64 x 48 frames").
  void predict_proba(const Image* frames, std::size_t n, double sensor_x, double sensor_y, float* proba) const;
  // The same, logits [n, K] (tests, parity).
  void logits(const Image* frames, std::size_t n, double sensor_x, double sensor_y, float* out) const;
  // The network alone on prepared input: x [n, 3, input, input] normalised
  // RGB -> logits [n, K].
  void forward(const float* x, std::size_t n, float* out) const;
  // The network input of one frame: [3, input, input] normalised RGB, as
  // evaluation prepares it (sensor crop, resize, centre crop).
  std::vector<float> prepare(const Image& frame, double sensor_x, double sensor_y) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Frame level: every labelled frame of `episodes` is one prediction (in
// Evaluation::reading). Episode level: the decision over the episode's
// labelled frames under every EpisodeRule, `rule` reported first (the
// tactile models' rules over readings, here over frames). Episodes without
// a labelled frame are not scored. `where` names the data in errors.
Evaluation evaluate_image(const ImageModel& m, const Dataset& ds, const std::vector<std::size_t>& episodes,
                          EpisodeRule rule = kDefaultEpisodeRule, const std::string& where = "data",
                          int threads = 0);

// Labelled frames per episode [E] (the image twin of labelled_sizes).
std::vector<std::size_t> labelled_frame_counts(const Dataset& ds);

// Throws Error naming both files when the model's classes or frame size
// differ from the data's.
void check_image_model_matches(const ImageModel& m, const Dataset& ds, const std::string& model_path,
                               const std::string& data_path);

}  // namespace plies
