// The LibTorch module behind every deep architecture (infer/deep_model.hpp
// gives the layer list and weight names). Include only from the few
// translation units that must see LibTorch: it costs ~20 s to compile.
//
// Letters: B batch, T time, C channels, H hidden, K classes.
#pragma once

#include <torch/torch.h>

#include <optional>

#include "infer/deep_model.hpp"

namespace plies {

class TactileNetImpl : public torch::nn::Module {
 public:
  explicit TactileNetImpl(const DeepArch& arch);
  // x: [B, T, C] standardised readings -> logits [B, T, K]. Causal for every
  // architecture but bilstm.
  torch::Tensor forward(torch::Tensor x);
  const DeepArch& arch() const { return arch_; }

  // All randomness of a training run comes from one generator the trainer
  // owns (weight init here, dropout masks in forward), never from LibTorch's
  // global one: concurrent jobs in one process (sweeps) then stay
  // deterministic. Initialises like PyTorch's defaults: U(-1/sqrt(fan_in),
  // 1/sqrt(fan_in)) for Linear and Conv1d, U(-1/sqrt(H), 1/sqrt(H)) for the
  // recurrent layers.
  void init_parameters(at::Generator& gen);
  void set_generator(at::Generator gen) { gen_ = std::move(gen); }

 private:
  torch::Tensor dropout(torch::Tensor x);
  DeepArch arch_;
  std::optional<at::Generator> gen_;
  std::vector<torch::nn::Linear> mlp_;
  std::vector<torch::nn::Conv1d> conv_;
  torch::nn::LSTM lstm_{nullptr};
  torch::nn::GRU gru_{nullptr};
  torch::nn::Linear head_{nullptr};
};
TORCH_MODULE(TactileNet);

// Copies weights between the module and the plain-data model; names and
// shapes must match the architecture (named_parameters() keys are exactly
// DeepArch::weight_shapes() names).
void load_weights(TactileNet& net, const DeepModel& m);
void store_weights(TactileNet& net, DeepModel& m);

}  // namespace plies
