// The TorchScript module is built in C++: LibTorch's C++ frontend cannot
// script an nn::Module, but a torch::jit::Module can be assembled from
// parameters, attributes and TorchScript source (define), then saved.
#include "train/torchscript_export.hpp"

#include <torch/script.h>

#include <sstream>

#include "src/atomic_file.hpp"
#include "src/error.hpp"

namespace plies {
namespace {

std::string ident(std::string name) {  // "rnn.weight_ih_l0" -> "rnn_weight_ih_l0"
  for (char& c : name)
    if (c == '.') c = '_';
  return name;
}

// TorchScript source of net(z): standardised [B, T, C] -> logits [B, T, K].
std::string net_source(const DeepArch& a) {
  std::ostringstream s;
  s << "def net(self, z: Tensor) -> Tensor:\n    x = z\n";
  for (int i = 0; i < (a.kind == DeepKind::Mlp ? a.layers : 0); ++i)
    s << "    x = torch.relu(torch.matmul(x, self.mlp" << i << "_weight.t()) + self.mlp" << i << "_bias)\n";
  if (a.has_conv()) {
    s << "    h = x.transpose(1, 2)\n";
    for (int i = 0; i < a.conv; ++i)
      s << "    h = torch.relu(torch.conv1d(torch.constant_pad_nd(h, [" << a.kernel - 1 << ", 0], 0.0), self.conv" << i
        << "_weight, self.conv" << i << "_bias))\n";
    s << "    x = h.transpose(1, 2)\n";
  }
  if (a.has_rnn()) {
    const int D = a.bidirectional() ? 2 : 1;
    s << "    h0 = torch.zeros([" << a.layers * D << ", x.size(0), " << a.hidden << "], dtype=x.dtype)\n";
    s << "    params = [";
    bool first = true;
    for (int l = 0; l < a.layers; ++l)
      for (const char* dir : D == 2 ? std::vector<const char*>{"", "_reverse"} : std::vector<const char*>{""})
        for (const char* w : {"weight_ih", "weight_hh", "bias_ih", "bias_hh"}) {
          s << (first ? "" : ", ") << "self.rnn_" << w << "_l" << l << dir;
          first = false;
        }
    s << "]\n";
    if (a.is_gru())
      s << "    out = torch.gru(x, h0, params, True, " << a.layers << ", 0.0, False, False, True)\n";
    else
      s << "    out = torch.lstm(x, [h0, h0], params, True, " << a.layers << ", 0.0, False, "
        << (a.bidirectional() ? "True" : "False") << ", True)\n";
    s << "    x = out[0]\n";
  }
  s << "    return torch.matmul(x, self.head_weight.t()) + self.head_bias\n";
  return s.str();
}

// init_state() and step(reading, state) for streaming one reading at a time.
std::string step_source(const DeepArch& a) {
  std::ostringstream s;
  const int C = a.channels;
  s << "def init_state(self) -> List[Tensor]:\n    state: List[Tensor] = []\n";
  if (a.bidirectional()) {
    s << "    state.append(torch.zeros([1, " << a.window << ", " << C << "]))\n";
    s << "    state.append(torch.zeros([1]))\n";
  } else {
    for (int i = 0; i < (a.has_conv() ? a.conv : 0); ++i)
      s << "    state.append(torch.zeros([1, " << (i == 0 ? C : a.hidden) << ", " << a.kernel - 1 << "]))\n";
    if (a.has_rnn()) {
      s << "    state.append(torch.zeros([" << a.layers << ", 1, " << a.hidden << "]))\n";
      if (!a.is_gru()) s << "    state.append(torch.zeros([" << a.layers << ", 1, " << a.hidden << "]))\n";
    }
  }
  s << "    return state\n\n";

  s << "def step(self, reading: Tensor, state: List[Tensor]) -> Tuple[Tensor, List[Tensor]]:\n";
  s << "    x = ((reading - self.mean) / self.scale).reshape([1, 1, " << C << "])\n";
  s << "    new_state: List[Tensor] = []\n";
  if (a.bidirectional()) {
    // Trailing window: slide in the new reading, run the network over the filled part.
    s << "    buf = torch.cat([state[0].slice(1, 1), x], 1)\n";
    s << "    n = int(state[1].item()) + 1\n";
    s << "    if n > " << a.window << ":\n        n = " << a.window << "\n";
    s << "    y = self.net(buf.slice(1, " << a.window << " - n))\n";
    s << "    new_state.append(buf)\n    new_state.append(torch.full([1], float(n)))\n";
    s << "    return y[0, n - 1], new_state\n";
    return s.str();
  }
  for (int i = 0; i < (a.kind == DeepKind::Mlp ? a.layers : 0); ++i)
    s << "    x = torch.relu(torch.matmul(x, self.mlp" << i << "_weight.t()) + self.mlp" << i << "_bias)\n";
  int slot = 0;
  if (a.has_conv()) {
    s << "    h = x.transpose(1, 2)\n";
    for (int i = 0; i < a.conv; ++i, ++slot) {
      // Ring buffer of the last kernel-1 inputs: the causal padding, carried.
      s << "    buf = torch.cat([state[" << slot << "], h], 2)\n";
      s << "    new_state.append(buf.slice(2, 1))\n";
      s << "    h = torch.relu(torch.conv1d(buf, self.conv" << i << "_weight, self.conv" << i << "_bias))\n";
    }
    s << "    x = h.transpose(1, 2)\n";
  }
  if (a.has_rnn()) {
    s << "    params = [";
    bool first = true;
    for (int l = 0; l < a.layers; ++l)
      for (const char* w : {"weight_ih", "weight_hh", "bias_ih", "bias_hh"}) {
        s << (first ? "" : ", ") << "self.rnn_" << w << "_l" << l;
        first = false;
      }
    s << "]\n";
    if (a.is_gru()) {
      s << "    out = torch.gru(x, state[" << slot << "], params, True, " << a.layers << ", 0.0, False, False, True)\n";
      s << "    new_state.append(out[1])\n";
    } else {
      s << "    out = torch.lstm(x, [state[" << slot << "], state[" << slot + 1 << "]], params, True, " << a.layers
        << ", 0.0, False, False, True)\n";
      s << "    new_state.append(out[1])\n    new_state.append(out[2])\n";
    }
    s << "    x = out[0]\n";
  }
  s << "    y = torch.matmul(x, self.head_weight.t()) + self.head_bias\n";
  s << "    return y.reshape([" << a.classes << "]), new_state\n";
  return s.str();
}

const char* kForwardSource = R"TS(
def forward(self, window: Tensor) -> Tensor:
    single = window.dim() == 2
    if single:
        window = window.unsqueeze(0)
    y = self.net((window - self.mean) / self.scale)
    if single:
        y = y.squeeze(0)
    return y
)TS";

}  // namespace

void export_torchscript(const DeepModel& m, const std::string& path) {
  std::string cls = "plies_" + m.arch.name();  // a Python class name: no "-"
  for (char& c : cls)
    if (c == '-') c = '_';
  torch::jit::Module mod(cls);
  for (const auto& [name, shape] : m.arch.weight_shapes()) {
    const auto& w = m.weight(name);
    mod.register_parameter(ident(name), torch::from_blob(const_cast<float*>(w.data()), shape, torch::kFloat32).clone(),
                           false);
  }
  const auto C = int64_t(m.scaler.mean.size());
  mod.register_buffer("mean", torch::from_blob(const_cast<float*>(m.scaler.mean.data()), {C}).clone());
  mod.register_buffer("scale", torch::from_blob(const_cast<float*>(m.scaler.scale.data()), {C}).clone());
  c10::List<std::string> classes(m.classes), channels(m.channels);
  mod.register_attribute("classes", c10::ListType::create(c10::StringType::get()), classes);
  mod.register_attribute("channels", c10::ListType::create(c10::StringType::get()), channels);
  mod.register_attribute("arch", c10::StringType::get(), m.arch.name());
  mod.register_attribute("spec", c10::StringType::get(), m.spec);
  mod.register_attribute("window", c10::IntType::get(), int64_t(m.arch.window));
  try {
    mod.define(net_source(m.arch));
    mod.define(kForwardSource);
    mod.define(step_source(m.arch));
  } catch (const std::exception& e) {
    std::string what = e.what();
    throw Error("TorchScript export of " + m.arch.name() + " failed to compile: " + what.substr(0, what.find('\n')));
  }
  AtomicOutput out(path);
  mod.save(out.temp_path());
  out.commit();
}

}  // namespace plies
