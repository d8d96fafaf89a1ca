#include "models/deep_net.hpp"

#include "src/error.hpp"

namespace plies {

namespace F = torch::nn::functional;

TactileNetImpl::TactileNetImpl(const DeepArch& a) : arch_(a) {
  int64_t in = a.channels;
  if (a.kind == DeepKind::Mlp) {
    for (int i = 0; i < a.layers; ++i) {
      mlp_.push_back(register_module("mlp" + std::to_string(i), torch::nn::Linear(in, a.hidden)));
      in = a.hidden;
    }
  }
  if (a.has_conv()) {
    for (int i = 0; i < a.conv; ++i) {
      // No padding here: forward() pads kernel-1 zeros on the left only (causal).
      conv_.push_back(register_module("conv" + std::to_string(i),
                                      torch::nn::Conv1d(torch::nn::Conv1dOptions(in, a.hidden, a.kernel))));
      in = a.hidden;
    }
  }
  if (a.has_rnn()) {
    // No dropout between recurrent layers: LibTorch would draw those masks
    // from its global generator (see init_parameters).
    if (a.is_gru())
      gru_ = register_module("rnn", torch::nn::GRU(torch::nn::GRUOptions(in, a.hidden)
                                                       .num_layers(a.layers).batch_first(true)));
    else
      lstm_ = register_module("rnn", torch::nn::LSTM(torch::nn::LSTMOptions(in, a.hidden)
                                                         .num_layers(a.layers).batch_first(true)
                                                         .bidirectional(a.bidirectional())));
    in = a.head_inputs();
  }
  head_ = register_module("head", torch::nn::Linear(in, a.classes));
}

torch::Tensor TactileNetImpl::dropout(torch::Tensor x) {
  if (!is_training() || arch_.dropout <= 0.0f) return x;
  const double keep = 1.0 - double(arch_.dropout);
  auto mask = torch::empty_like(x).bernoulli_(keep, gen_ ? *gen_ : c10::optional<at::Generator>());
  return x * mask / keep;
}

torch::Tensor TactileNetImpl::forward(torch::Tensor x) {
  for (auto& l : mlp_) x = dropout(torch::relu(l(x)));
  if (!conv_.empty()) {
    auto h = x.transpose(1, 2);  // [B, C, T]
    for (auto& c : conv_) h = torch::relu(c(F::pad(h, F::PadFuncOptions({arch_.kernel - 1, 0}))));
    x = dropout(h.transpose(1, 2));  // [B, T, H]
  }
  if (lstm_) x = std::get<0>(lstm_->forward(x));
  if (gru_) x = std::get<0>(gru_->forward(x));
  return head_(dropout(x));
}

void TactileNetImpl::init_parameters(at::Generator& gen) {
  torch::NoGradGuard no_grad;
  const double rnn_bound = 1.0 / std::sqrt(double(arch_.hidden));
  for (auto& p : named_parameters()) {
    const std::string& name = p.key();
    torch::Tensor& t = p.value();
    double bound;
    if (name.rfind("rnn.", 0) == 0) {
      bound = rnn_bound;
    } else {
      // fan_in of the layer: weight [out, in(, kernel)]; a bias takes its weight's.
      const std::string wname = name.substr(0, name.rfind('.')) + ".weight";
      const auto w = named_parameters()[wname];
      const double fan_in = double(w.numel() / w.size(0));
      bound = 1.0 / std::sqrt(fan_in);
    }
    t.uniform_(-bound, bound, gen);
  }
}

void load_weights(TactileNet& net, const DeepModel& m) {
  torch::NoGradGuard no_grad;
  auto params = net->named_parameters();
  for (const auto& [name, shape] : m.arch.weight_shapes()) {
    auto* p = params.find(name);
    if (!p) throw Error("deep model: the network has no parameter '" + name + "'");
    const auto& w = m.weight(name);
    if (std::size_t(p->numel()) != w.size())
      throw Error("deep model: weight '" + name + "' has " + std::to_string(w.size()) + " values, expected " +
                  std::to_string(p->numel()));
    p->copy_(torch::from_blob(const_cast<float*>(w.data()), p->sizes(), torch::kFloat32));
  }
}

void store_weights(TactileNet& net, DeepModel& m) {
  auto params = net->named_parameters();
  for (const auto& [name, shape] : m.arch.weight_shapes()) {
    auto* p = params.find(name);
    if (!p) throw Error("deep model: the network has no parameter '" + name + "'");
    const auto t = p->detach().contiguous().to(torch::kFloat32);
    m.weights[name].assign(t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
  }
}

}  // namespace plies
