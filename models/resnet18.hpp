// torchvision's ResNet-18 in the LibTorch C++ frontend, with torchvision's
// parameter and buffer names, so a state dict saved by Python loads name for
// name, and reading torchvision weight files (state dict or TorchScript).
// Include only from the translation units that must see LibTorch.
//
// Letters: B batch, H x W image, K classes.
//
// Layers (torchvision.models.resnet18, BasicBlock x [2, 2, 2, 2]):
//   conv1 7x7/2 (3 -> 64, no bias), bn1, relu, maxpool 3x3/2 pad 1
//   layer1..layer4: 2 BasicBlocks each, 64/128/256/512 channels, the first
//     block of layers 2-4 with stride 2 and a downsample (1x1/2 conv, bn)
//     BasicBlock: conv1 3x3 (stride), bn1, relu, conv2 3x3, bn2, + identity, relu
//   adaptive average pool to 1x1, fc 512 -> K
// Names: conv1.weight, bn1.{weight,bias,running_mean,running_var,num_batches_tracked},
//   layer{1-4}.{0,1}.conv{1,2}.weight, layer{1-4}.{0,1}.bn{1,2}.*,
//   layer{2-4}.0.downsample.0.weight, layer{2-4}.0.downsample.1.*, fc.weight [K, 512], fc.bias [K].
// 11,176,512 + 513 K trainable parameters: 11,178,564 with a 4-class head.
#pragma once

#include <torch/torch.h>

#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace plies {

class BasicBlockImpl : public torch::nn::Module {
 public:
  BasicBlockImpl(int64_t in, int64_t out, int64_t stride);
  torch::Tensor forward(torch::Tensor x);

 private:
  torch::nn::Conv2d conv1_{nullptr}, conv2_{nullptr};
  torch::nn::BatchNorm2d bn1_{nullptr}, bn2_{nullptr};
  torch::nn::Sequential downsample_{nullptr};  // null where the shapes already match
};
TORCH_MODULE(BasicBlock);

class ResNet18Impl : public torch::nn::Module {
 public:
  explicit ResNet18Impl(int64_t classes);
  // x: [B, 3, H, W] RGB normalised with ImageNet's mean and std -> logits [B, K].
  // Any H, W >= 16 (the pool is adaptive); 224 is the recipe's.
  torch::Tensor forward(torch::Tensor x);
  int64_t classes() const { return classes_; }

  // torchvision's initialisation, every draw from `gen` (never LibTorch's
  // global generator, so concurrent jobs stay deterministic): convs
  // kaiming-normal (fan_out, relu), batch norms weight 1 bias 0, fc as
  // nn.Linear's default U(-1/sqrt(512), 1/sqrt(512)).
  void init_parameters(at::Generator& gen);
  // Only fc: a pretrained body with a new head.
  void init_head(at::Generator& gen);
  // Stores the conv weights channels-last (NHWC), oneDNN's fast layout for
  // training: with inputs channels-last too, a training step at 224 x 224
  // ran ~1.2-1.3x faster here than in the default NCHW (bench_resnet).
  // Values, names and shapes are unchanged; only the strides differ.
  void to_channels_last();

 private:
  int64_t classes_;
  torch::nn::Conv2d conv1_{nullptr};
  torch::nn::BatchNorm2d bn1_{nullptr};
  torch::nn::Sequential layer1_{nullptr}, layer2_{nullptr}, layer3_{nullptr}, layer4_{nullptr};
  torch::nn::Linear fc_{nullptr};
};
TORCH_MODULE(ResNet18);

// The same network for inference only (eval mode), as ImagePredictor runs
// it: each batch norm folded into the conv before it (w' = w * g / sqrt(v +
// eps), b' = beta - mean * g / sqrt(v + eps)) and, where LibTorch has oneDNN
// (Debian's does), the conv weights reordered once into oneDNN's blocked
// layout, the activations kept in it from the first conv to the pool. At
// batch 1 the stock module reorders 45 MB of weights on every call and
// takes LibTorch's slower native conv for small maps; measured here this
// runs a 56 x 56 frame in ~0.7x and a 224 x 224 frame in ~0.6x the module's
// time (bench/README.md, bench_resnet). Logits equal the module's within
// float rounding (tests/models/test_resnet18.cpp).
class FoldedResNet18 {
 public:
  explicit FoldedResNet18(ResNet18& net);  // copies and folds its weights
  // x: [B, 3, H, W] normalised RGB (dense) -> logits [B, K] (dense).
  torch::Tensor forward(const torch::Tensor& x) const;
  bool uses_onednn() const { return onednn_; }

 private:
  struct Conv {
    torch::Tensor w, b;
    int64_t stride = 1, pad = 0;
  };
  torch::Tensor conv(const torch::Tensor& x, const Conv& c) const;
  std::vector<Conv> convs_;  // conv1, then per block conv1, conv2 [, downsample], in forward order
  torch::Tensor fc_w_, fc_b_;
  bool onednn_ = false;
};

// Every parameter and float buffer of ResNet-18 with K classes, in
// torchvision's state-dict order (num_batches_tracked left out: with BN's
// fixed momentum 0.1 it is never read). Plain C++, no module built.
std::vector<std::pair<std::string, std::vector<int64_t>>> resnet18_tensor_shapes(int64_t classes);
// Trainable parameters (weights and biases, no running statistics).
int64_t resnet18_trainable_parameters(int64_t classes);

// Every tensor of a PyTorch file, by name: a state dict saved by Python
// (`torch.save(model.state_dict(), f)`, the zip format of torch >= 1.6; an
// OrderedDict or dict, optionally nested under "state_dict" or "model" as
// training checkpoints keep it, a DataParallel "module." prefix dropped) or
// a TorchScript file (`torch.jit.save(torch.jit.script(model), f)`: its
// named parameters and buffers). Throws plies::Error("<path>: ...") for a
// file that is neither, damaged or truncated, never crashes.
std::vector<std::pair<std::string, torch::Tensor>> read_torch_tensors(const std::string& path);

// Copies torchvision ResNet-18 weights from `path` into `net`. Every name
// and shape must match, except a head of another size (torchvision's
// 1000-class ImageNet weights): then everything but fc loads and fc is
// re-initialised from `gen` for the net's K classes. Returns what was done,
// for the model's provenance: "torchvision weights from FILE" or "...
// (fc re-initialised for 4 classes: the file's head has 1000)". A file of
// another architecture is a plies::Error naming the file, the first
// mismatching tensor and both shapes.
std::string load_torchvision_weights(ResNet18& net, const std::string& path, at::Generator& gen);

// "[64, 3, 7, 7]"
std::string shape_text(const std::vector<int64_t>& shape);

}  // namespace plies
