// The TorchScript module is built in C++: LibTorch's C++ frontend cannot
// script an nn::Module, but a torch::jit::Module can be assembled from
// parameters, attributes and TorchScript source (define), then saved.
#include "train/torchscript_export.hpp"

#include <torch/script.h>

#include <sstream>

#include "models/resnet18.hpp"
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

// ResNet-18 as TorchScript functions over flat parameters (eval mode).
std::string resnet_source() {
  std::ostringstream s;
  const auto bn = [&s](const std::string& x, const std::string& p) {
    const std::string q = ident(p);
    s << "    " << x << " = torch.batch_norm(" << x << ", self." << q << "_weight, self." << q << "_bias, self." << q
      << "_running_mean, self." << q << "_running_var, False, 0.1, 1e-05, False)\n";
  };
  s << "def forward(self, x: Tensor) -> Tensor:\n";
  s << "    x = torch.conv2d(x, self.conv1_weight, None, [2, 2], [3, 3])\n";
  bn("x", "bn1");
  s << "    x = torch.max_pool2d(torch.relu(x), [3, 3], [2, 2], [1, 1])\n";
  for (int l = 1; l <= 4; ++l)
    for (int b = 0; b < 2; ++b) {
      const std::string p = "layer" + std::to_string(l) + "." + std::to_string(b), q = ident(p);
      const int stride = (l > 1 && b == 0) ? 2 : 1;
      s << "    y = torch.conv2d(x, self." << q << "_conv1_weight, None, [" << stride << ", " << stride << "], [1, 1])\n";
      bn("y", p + ".bn1");
      s << "    y = torch.relu(y)\n";
      s << "    y = torch.conv2d(y, self." << q << "_conv2_weight, None, [1, 1], [1, 1])\n";
      bn("y", p + ".bn2");
      if (l > 1 && b == 0) {
        s << "    z = torch.conv2d(x, self." << q << "_downsample_0_weight, None, [2, 2], [0, 0])\n";
        bn("z", p + ".downsample.1");
        s << "    x = torch.relu(y + z)\n";
      } else {
        s << "    x = torch.relu(y + x)\n";
      }
    }
  s << "    x = torch.flatten(torch.adaptive_avg_pool2d(x, [1, 1]), 1)\n";
  s << "    return torch.addmm(self.fc_bias, x, self.fc_weight.t())\n";
  return s.str();
}

const char* kPreprocessSource = R"TS(
def preprocess(self, crop: Tensor) -> Tensor:
    x = crop.flip([3]).permute([0, 3, 1, 2]).float() / 255.0
    return (x - self.mean.reshape([1, 3, 1, 1])) / self.std.reshape([1, 3, 1, 1])
)TS";

}  // namespace

void export_torchscript(const ImageModel& m, const std::string& path) {
  torch::jit::Module mod("plies_resnet18");
  const auto shapes = resnet18_tensor_shapes(int64_t(m.classes.size()));
  std::ostringstream sd;
  sd << "def torchvision_state_dict(self) -> Dict[str, Tensor]:\n    d: Dict[str, Tensor] = {}\n";
  for (const auto& [name, shape] : shapes) {
    const auto it = m.weights.find(name);
    if (it == m.weights.end()) throw Error("TorchScript export of resnet18: weight '" + name + "' is missing");
    auto t = torch::from_blob(const_cast<float*>(it->second.data()), shape, torch::kFloat32).clone();
    if (name.find("running_") != std::string::npos) mod.register_buffer(ident(name), t);
    else mod.register_parameter(ident(name), t, false);
    sd << "    d[\"" << name << "\"] = self." << ident(name) << "\n";
    // torchvision's state dict also holds each batch norm's counter (unused in eval).
    if (name.size() > 13 && name.compare(name.size() - 13, 13, ".running_mean") == 0)
      sd << "    d[\"" << name.substr(0, name.size() - 13) << ".num_batches_tracked\"] = torch.tensor(0)\n";
  }
  sd << "    return d\n";
  mod.register_buffer("mean", torch::tensor(std::vector<float>(m.mean.begin(), m.mean.end())));
  mod.register_buffer("std", torch::tensor(std::vector<float>(m.std.begin(), m.std.end())));
  c10::List<std::string> classes(m.classes);
  mod.register_attribute("classes", c10::ListType::create(c10::StringType::get()), classes);
  mod.register_attribute("arch", c10::StringType::get(), std::string("resnet18"));
  mod.register_attribute("spec", c10::StringType::get(), m.spec);
  mod.register_attribute("weights_source", c10::StringType::get(), m.weights_source);
  for (const auto& [key, v] : {std::pair{"input", m.input}, std::pair{"resize", m.resize}, std::pair{"crop", m.crop},
                               std::pair{"frame_width", m.frame_width}, std::pair{"frame_height", m.frame_height}})
    mod.register_attribute(key, c10::IntType::get(), int64_t(v));
  mod.register_attribute("sensor_x", c10::FloatType::get(), m.sensor_x);
  mod.register_attribute("sensor_y", c10::FloatType::get(), m.sensor_y);
  try {
    mod.define(resnet_source());
    mod.define(kPreprocessSource);
    mod.define(sd.str());
  } catch (const std::exception& e) {
    std::string what = e.what();
    what = what.substr(what.find_first_not_of('\n'));
    throw Error("TorchScript export of resnet18 failed to compile: " + what.substr(0, what.find('\n')));
  }
  mod.eval();
  AtomicOutput out(path);
  mod.save(out.temp_path());
  out.commit();
}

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
  // As Engine::streaming_window(): the trailing readings each step() runs over,
  // 0 for a causal model (its state carries the past; arch.window is 1 there).
  mod.register_attribute("window", c10::IntType::get(), m.arch.causal() ? int64_t(0) : int64_t(m.arch.window));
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
