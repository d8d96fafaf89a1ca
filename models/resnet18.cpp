#include "models/resnet18.hpp"

#include <caffe2/serialize/inline_container.h>
#include <torch/script.h>

#include <cmath>
#include <cstring>
#include <fstream>
#include <map>
#include <memory>
#include <set>

#include "src/error.hpp"

namespace plies {

namespace nn = torch::nn;

// ------------------------------------------------------------------ the net

BasicBlockImpl::BasicBlockImpl(int64_t in, int64_t out, int64_t stride) {
  conv1_ = register_module("conv1", nn::Conv2d(nn::Conv2dOptions(in, out, 3).stride(stride).padding(1).bias(false)));
  bn1_ = register_module("bn1", nn::BatchNorm2d(out));
  conv2_ = register_module("conv2", nn::Conv2d(nn::Conv2dOptions(out, out, 3).stride(1).padding(1).bias(false)));
  bn2_ = register_module("bn2", nn::BatchNorm2d(out));
  if (stride != 1 || in != out)
    downsample_ = register_module(
        "downsample", nn::Sequential(nn::Conv2d(nn::Conv2dOptions(in, out, 1).stride(stride).bias(false)),
                                     nn::BatchNorm2d(out)));
}

torch::Tensor BasicBlockImpl::forward(torch::Tensor x) {
  auto y = torch::relu(bn1_->forward(conv1_->forward(x)));
  y = bn2_->forward(conv2_->forward(y));
  y += downsample_ ? downsample_->forward(x) : x;
  return torch::relu(y);
}

namespace {
nn::Sequential make_layer(int64_t in, int64_t out, int64_t stride) {
  return nn::Sequential(BasicBlock(in, out, stride), BasicBlock(out, out, 1));
}
}  // namespace

ResNet18Impl::ResNet18Impl(int64_t classes) : classes_(classes) {
  conv1_ = register_module("conv1", nn::Conv2d(nn::Conv2dOptions(3, 64, 7).stride(2).padding(3).bias(false)));
  bn1_ = register_module("bn1", nn::BatchNorm2d(64));
  layer1_ = register_module("layer1", make_layer(64, 64, 1));
  layer2_ = register_module("layer2", make_layer(64, 128, 2));
  layer3_ = register_module("layer3", make_layer(128, 256, 2));
  layer4_ = register_module("layer4", make_layer(256, 512, 2));
  fc_ = register_module("fc", nn::Linear(512, classes));
}

torch::Tensor ResNet18Impl::forward(torch::Tensor x) {
  x = torch::relu(bn1_->forward(conv1_->forward(x)));
  x = torch::max_pool2d(x, /*kernel_size=*/3, /*stride=*/2, /*padding=*/1);
  x = layer4_->forward(layer3_->forward(layer2_->forward(layer1_->forward(x))));
  x = torch::adaptive_avg_pool2d(x, {1, 1}).flatten(1);
  return fc_->forward(x);
}

void ResNet18Impl::init_head(at::Generator& gen) {
  torch::NoGradGuard g;
  const double bound = 1.0 / std::sqrt(512.0);  // kaiming_uniform(a=sqrt(5)) = U(-1/sqrt(fan_in), ..)
  fc_->weight.uniform_(-bound, bound, gen);
  fc_->bias.uniform_(-bound, bound, gen);
}

void ResNet18Impl::to_channels_last() {
  torch::NoGradGuard g;
  for (auto& p : parameters())
    if (p.dim() == 4) p.set_data(p.contiguous(at::MemoryFormat::ChannelsLast));
}

void ResNet18Impl::init_parameters(at::Generator& gen) {
  torch::NoGradGuard g;
  for (auto& m : modules(/*include_self=*/false)) {
    if (auto* c = m->as<nn::Conv2d>()) {
      const auto& w = c->weight;  // [out, in, kh, kw]; fan_out = out * kh * kw
      const double fan_out = double(w.size(0) * w.size(2) * w.size(3));
      w.normal_(0.0, std::sqrt(2.0 / fan_out), gen);
    } else if (auto* b = m->as<nn::BatchNorm2d>()) {
      b->weight.fill_(1.0);
      b->bias.zero_();
      b->running_mean.zero_();
      b->running_var.fill_(1.0);
      b->num_batches_tracked.zero_();
    }
  }
  init_head(gen);
}

// ------------------------------------------------------------------ inference

FoldedResNet18::FoldedResNet18(ResNet18& net) : onednn_(at::hasMKLDNN()) {
  torch::NoGradGuard g;
  std::map<std::string, torch::Tensor> t;
  for (const auto& p : net->named_parameters()) t[p.key()] = p.value().detach();
  for (const auto& b : net->named_buffers()) t[b.key()] = b.value().detach();
  const auto fold = [&](const std::string& conv, const std::string& bn, int64_t stride, int64_t pad) {
    // In double: the fold itself adds no rounding beyond the final cast.
    const auto gamma = t.at(bn + ".weight").to(torch::kFloat64), beta = t.at(bn + ".bias").to(torch::kFloat64);
    const auto mean = t.at(bn + ".running_mean").to(torch::kFloat64), var = t.at(bn + ".running_var").to(torch::kFloat64);
    const auto scale = gamma / torch::sqrt(var + 1e-5);  // BatchNorm2d's default eps
    Conv c;
    c.w = (t.at(conv).to(torch::kFloat64) * scale.reshape({-1, 1, 1, 1})).to(torch::kFloat32).contiguous();
    c.b = (beta - mean * scale).to(torch::kFloat32).contiguous();
    c.stride = stride;
    c.pad = pad;
    if (onednn_) c.w = torch::mkldnn_reorder_conv2d_weight(c.w.to_mkldnn(), {pad, pad}, {stride, stride}, {1, 1}, 1);
    convs_.push_back(std::move(c));
  };
  fold("conv1.weight", "bn1", 2, 3);
  for (int l = 1; l <= 4; ++l)
    for (int b = 0; b < 2; ++b) {
      const std::string p = "layer" + std::to_string(l) + "." + std::to_string(b);
      const int64_t stride = (l > 1 && b == 0) ? 2 : 1;
      fold(p + ".conv1.weight", p + ".bn1", stride, 1);
      fold(p + ".conv2.weight", p + ".bn2", 1, 1);
      if (l > 1 && b == 0) fold(p + ".downsample.0.weight", p + ".downsample.1", 2, 0);
    }
  fc_w_ = t.at("fc.weight").clone();
  fc_b_ = t.at("fc.bias").clone();
}

torch::Tensor FoldedResNet18::conv(const torch::Tensor& x, const Conv& c) const {
  if (onednn_) return torch::mkldnn_convolution(x, c.w, c.b, {c.pad, c.pad}, {c.stride, c.stride}, {1, 1}, 1);
  return torch::conv2d(x, c.w, c.b, c.stride, c.pad);
}

torch::Tensor FoldedResNet18::forward(const torch::Tensor& input) const {
  std::size_t i = 0;
  auto x = onednn_ ? input.contiguous().to_mkldnn() : input;
  x = torch::relu(conv(x, convs_[i++]));
  x = torch::max_pool2d(x, /*kernel_size=*/3, /*stride=*/2, /*padding=*/1);
  for (int l = 1; l <= 4; ++l)
    for (int b = 0; b < 2; ++b) {
      auto y = torch::relu(conv(x, convs_[i++]));
      y = conv(y, convs_[i++]);
      y = (l > 1 && b == 0) ? y + conv(x, convs_[i++]) : y + x;
      x = torch::relu(y);
    }
  x = onednn_ ? torch::mkldnn_adaptive_avg_pool2d(x, {1, 1}).to_dense() : torch::adaptive_avg_pool2d(x, {1, 1});
  return torch::addmm(fc_b_, x.flatten(1), fc_w_.t());
}

std::string shape_text(const std::vector<int64_t>& s) {
  std::string r = "[";
  for (std::size_t i = 0; i < s.size(); ++i) r += (i ? ", " : "") + std::to_string(s[i]);
  return r + "]";
}

std::vector<std::pair<std::string, std::vector<int64_t>>> resnet18_tensor_shapes(int64_t K) {
  std::vector<std::pair<std::string, std::vector<int64_t>>> v;
  const auto bn = [&v](const std::string& p, int64_t c) {
    for (const char* n : {".weight", ".bias", ".running_mean", ".running_var"}) v.push_back({p + n, {c}});
  };
  v.push_back({"conv1.weight", {64, 3, 7, 7}});
  bn("bn1", 64);
  int64_t in = 64;
  const int64_t widths[] = {64, 128, 256, 512};
  for (int l = 0; l < 4; ++l) {
    const int64_t out = widths[l];
    for (int b = 0; b < 2; ++b) {
      const std::string p = "layer" + std::to_string(l + 1) + "." + std::to_string(b);
      const int64_t bin = b == 0 ? in : out;
      v.push_back({p + ".conv1.weight", {out, bin, 3, 3}});
      bn(p + ".bn1", out);
      v.push_back({p + ".conv2.weight", {out, out, 3, 3}});
      bn(p + ".bn2", out);
      if (b == 0 && l > 0) {
        v.push_back({p + ".downsample.0.weight", {out, bin, 1, 1}});
        bn(p + ".downsample.1", out);
      }
    }
    in = out;
  }
  v.push_back({"fc.weight", {K, 512}});
  v.push_back({"fc.bias", {K}});
  return v;
}

int64_t resnet18_trainable_parameters(int64_t K) {
  int64_t n = 0;
  for (const auto& [name, shape] : resnet18_tensor_shapes(K)) {
    if (name.find("running_") != std::string::npos) continue;
    int64_t e = 1;
    for (auto d : shape) e *= d;
    n += e;
  }
  return n;
}

// ------------------------------------------------------------------ reading PyTorch files

namespace {

std::string first_line(const std::exception& e) {
  const std::string w = e.what();
  return w.substr(0, w.find('\n'));
}

// A minimal pickle machine for what torch.save writes in a state dict's
// data.pkl: dicts (OrderedDict included), tuples, lists, ints, floats,
// strings, and tensors rebuilt from the zip's storages. LibTorch's own
// torch::pickle_load cannot serve here: its unpickler turns every
// collections.OrderedDict into None (it expects them only as a tensor's
// empty backward hooks), and a state dict *is* an OrderedDict, so
// pickle_load(torch.save(model.state_dict())) gives None (checked with
// Debian's libtorch 1.13).
struct PyVal;
using PyPtr = std::shared_ptr<PyVal>;
struct PyVal {
  enum Kind { None, Bool, Int, Float, Str, Tuple, List, Dict, Global, Storage, Tensor, Object } kind = None;
  int64_t i = 0;
  double f = 0;
  std::string s;                                // Str; Global "module.name"; Storage key
  std::vector<PyPtr> items;                     // Tuple, List; Object: its reduce args
  std::vector<std::pair<PyPtr, PyPtr>> dict;    // Dict, in insertion order
  c10::ScalarType dtype = c10::ScalarType::Float;  // Storage
  int64_t numel = 0;                            // Storage
  torch::Tensor tensor;                         // Tensor
  std::string global;                           // Object: the callable
};

class Unpickler {
 public:
  Unpickler(const std::string& path, const uint8_t* data, std::size_t n, caffe2::serialize::PyTorchStreamReader& zip)
      : path_(path), p_(data), n_(n), zip_(zip) {}
  // A pickle can put a container inside itself (BINGET of a memoised dict,
  // then SETITEM): shared_ptr cycles that would never be freed. Every value
  // this machine made is cut loose from the others when it goes, so the
  // values run() returned live exactly as long as the Unpickler.
  ~Unpickler() {
    for (const auto& v : made_) {
      v->items.clear();
      v->dict.clear();
    }
  }
  Unpickler(const Unpickler&) = delete;
  Unpickler& operator=(const Unpickler&) = delete;

  PyPtr run() {
    for (;;) {
      const uint8_t op = byte();
      switch (op) {
        case 0x80: byte(); break;            // PROTO
        case 0x95: bytes(8); break;          // FRAME
        case '.': return pop();              // STOP
        case '(': marks_.push_back(stack_.size()); break;
        case 'N': push(make(PyVal::None)); break;
        case 0x88: case 0x89: {              // NEWTRUE, NEWFALSE
          auto v = make(PyVal::Bool);
          v->i = op == 0x88;
          push(v);
          break;
        }
        case 'J': push(integer(int32_t(le(4)))); break;                  // BININT
        case 'K': push(integer(int64_t(le(1)))); break;                  // BININT1
        case 'M': push(integer(int64_t(le(2)))); break;                  // BININT2
        case 0x8a: {                                                     // LONG1
          const std::size_t len = byte();
          if (len > 8) fail("an integer of " + std::to_string(len) + " bytes");
          uint64_t u = len ? le(len) : 0;
          if (len && len < 8 && (u >> (8 * len - 1)) & 1) u |= ~uint64_t(0) << (8 * len);  // sign-extend
          push(integer(int64_t(u)));
          break;
        }
        case 'G': {                                                      // BINFLOAT, big-endian
          uint64_t u = 0;
          for (int k = 0; k < 8; ++k) u = (u << 8) | byte();
          auto v = make(PyVal::Float);
          std::memcpy(&v->f, &u, 8);
          push(v);
          break;
        }
        case 'X': push(str(le(4))); break;                               // BINUNICODE
        case 0x8c: push(str(le(1))); break;                              // SHORT_BINUNICODE
        case 0x8d: push(str(le(8))); break;                              // BINUNICODE8
        case 'T': push(str(le(4))); break;                               // BINSTRING
        case 'U': push(str(le(1))); break;                               // SHORT_BINSTRING
        case 'B': push(str(le(4))); break;                               // BINBYTES
        case 'C': push(str(le(1))); break;                               // SHORT_BINBYTES
        case 'c': {                                                      // GLOBAL "module\nname\n"
          const std::string module = line(), name = line();
          auto v = make(PyVal::Global);
          v->s = module + "." + name;
          push(v);
          break;
        }
        case 0x93: {                                                     // STACK_GLOBAL
          auto name = pop(), module = pop();
          if (name->kind != PyVal::Str || module->kind != PyVal::Str) fail("STACK_GLOBAL of non-strings");
          auto v = make(PyVal::Global);
          v->s = module->s + "." + name->s;
          push(v);
          break;
        }
        case 'q': memo_[uint32_t(le(1))] = top(); break;                 // BINPUT
        case 'r': memo_[uint32_t(le(4))] = top(); break;                 // LONG_BINPUT
        case 0x94: memo_[uint32_t(memo_.size())] = top(); break;         // MEMOIZE
        case 'h': push(memo(uint32_t(le(1)))); break;                    // BINGET
        case 'j': push(memo(uint32_t(le(4)))); break;                    // LONG_BINGET
        case ')': push(make(PyVal::Tuple)); break;                       // EMPTY_TUPLE
        case ']': push(make(PyVal::List)); break;                        // EMPTY_LIST
        case '}': push(make(PyVal::Dict)); break;                        // EMPTY_DICT
        case 't': {                                                      // TUPLE
          auto v = make(PyVal::Tuple);
          v->items = pop_mark();
          push(v);
          break;
        }
        case 0x85: case 0x86: case 0x87: {                               // TUPLE1..3
          auto v = make(PyVal::Tuple);
          v->items.resize(std::size_t(op - 0x84));
          for (auto it = v->items.rbegin(); it != v->items.rend(); ++it) *it = pop();
          push(v);
          break;
        }
        case 'a': {                                                      // APPEND
          auto x = pop();
          list_of(top()).push_back(x);
          break;
        }
        case 'e': {                                                      // APPENDS
          auto xs = pop_mark();
          auto& l = list_of(top());
          l.insert(l.end(), xs.begin(), xs.end());
          break;
        }
        case 's': {                                                      // SETITEM
          auto v = pop(), k = pop();
          dict_of(top()).push_back({k, v});
          break;
        }
        case 'u': {                                                      // SETITEMS
          auto kv = pop_mark();
          if (kv.size() % 2) fail("SETITEMS with an odd number of values");
          auto& d = dict_of(top());
          for (std::size_t k = 0; k < kv.size(); k += 2) d.push_back({kv[k], kv[k + 1]});
          break;
        }
        case '0': pop(); break;                                          // POP
        case '1': pop_mark(); break;                                     // POP_MARK
        case '2': push(top()); break;                                    // DUP
        case 'Q': push(persistent(pop())); break;                        // BINPERSID
        case 'R': {                                                      // REDUCE
          auto args = pop(), fn = pop();
          push(reduce(fn, args));
          break;
        }
        case 0x81: {                                                     // NEWOBJ
          auto args = pop(), cls = pop();
          push(reduce(cls, args));
          break;
        }
        case 'b': pop(); break;  // BUILD: an object's state (OrderedDict's _metadata): not needed
        default: {
          char buf[64];
          std::snprintf(buf, sizeof buf, "unsupported pickle opcode 0x%02x", op);
          fail(buf);
        }
      }
    }
  }

 private:
  PyPtr make(PyVal::Kind k) {
    auto p = std::make_shared<PyVal>();
    p->kind = k;
    made_.push_back(p);
    return p;
  }
  [[noreturn]] void fail(const std::string& what) const {
    throw Error(path_ + ": damaged or unsupported state dict (data.pkl, byte " + std::to_string(pos_) + ": " + what +
                "); expected torch.save(model.state_dict(), FILE)");
  }
  uint8_t byte() {
    if (pos_ >= n_) fail("ends early");
    return p_[pos_++];
  }
  const uint8_t* bytes(std::size_t k) {
    if (k > n_ - pos_) fail("ends early");
    const uint8_t* b = p_ + pos_;
    pos_ += k;
    return b;
  }
  uint64_t le(std::size_t k) {
    const uint8_t* b = bytes(k);
    uint64_t u = 0;
    for (std::size_t j = 0; j < k; ++j) u |= uint64_t(b[j]) << (8 * j);
    return u;
  }
  std::string line() {
    std::string s;
    for (char c; (c = char(byte())) != '\n';) s += c;
    return s;
  }
  PyPtr integer(int64_t v) {
    auto p = make(PyVal::Int);
    p->i = v;
    return p;
  }
  PyPtr str(uint64_t len) {
    if (len > n_) fail("a string longer than the file");
    const uint8_t* b = bytes(std::size_t(len));
    auto p = make(PyVal::Str);
    p->s.assign(reinterpret_cast<const char*>(b), std::size_t(len));
    return p;
  }
  void push(PyPtr v) { stack_.push_back(std::move(v)); }
  PyPtr pop() {
    if (stack_.empty() || (!marks_.empty() && stack_.size() <= marks_.back())) fail("stack underflow");
    auto v = std::move(stack_.back());
    stack_.pop_back();
    return v;
  }
  PyPtr top() {
    if (stack_.empty()) fail("stack underflow");
    return stack_.back();
  }
  std::vector<PyPtr> pop_mark() {
    if (marks_.empty()) fail("no MARK");
    const std::size_t m = marks_.back();
    marks_.pop_back();
    std::vector<PyPtr> v(stack_.begin() + long(m), stack_.end());
    stack_.resize(m);
    return v;
  }
  PyPtr memo(uint32_t k) {
    const auto it = memo_.find(k);
    if (it == memo_.end()) fail("memo " + std::to_string(k) + " unset");
    return it->second;
  }
  std::vector<PyPtr>& list_of(const PyPtr& v) {
    if (v->kind != PyVal::List) fail("APPEND to a non-list");
    return v->items;
  }
  std::vector<std::pair<PyPtr, PyPtr>>& dict_of(const PyPtr& v) {
    if (v->kind != PyVal::Dict) fail("SETITEM on a non-dict");
    return v->dict;
  }

  // ('storage', torch.FloatStorage, key, location, numel): the zip's data/<key>.
  PyPtr persistent(const PyPtr& pid) {
    if (pid->kind != PyVal::Tuple || pid->items.size() < 5 || pid->items[0]->s != "storage" ||
        pid->items[1]->kind != PyVal::Global || pid->items[2]->kind != PyVal::Str || pid->items[4]->kind != PyVal::Int)
      fail("a persistent id that is not a tensor storage");
    static const std::map<std::string, c10::ScalarType> kTypes = {
        {"torch.FloatStorage", c10::ScalarType::Float},   {"torch.DoubleStorage", c10::ScalarType::Double},
        {"torch.HalfStorage", c10::ScalarType::Half},     {"torch.BFloat16Storage", c10::ScalarType::BFloat16},
        {"torch.LongStorage", c10::ScalarType::Long},     {"torch.IntStorage", c10::ScalarType::Int},
        {"torch.ShortStorage", c10::ScalarType::Short},   {"torch.CharStorage", c10::ScalarType::Char},
        {"torch.ByteStorage", c10::ScalarType::Byte},     {"torch.BoolStorage", c10::ScalarType::Bool}};
    const auto t = kTypes.find(pid->items[1]->s);
    if (t == kTypes.end()) fail("storage type " + pid->items[1]->s);
    auto v = make(PyVal::Storage);
    v->dtype = t->second;
    v->s = pid->items[2]->s;
    v->numel = pid->items[4]->i;
    if (v->numel < 0) fail("a storage of negative size");
    return v;
  }

  torch::Tensor storage_tensor(const PyVal& st) {
    const auto hit = storages_.find(st.s);
    if (hit != storages_.end()) return hit->second;
    const std::string rec = "data/" + st.s;
    if (!zip_.hasRecord(rec)) fail("tensor data " + rec + " missing from the zip");
    at::DataPtr ptr;
    std::size_t size = 0;
    try {
      std::tie(ptr, size) = zip_.getRecord(rec);
    } catch (const std::exception& e) {
      throw Error(path_ + ": damaged file: cannot read " + rec + " (" + first_line(e) + ")");
    }
    const std::size_t need = std::size_t(st.numel) * c10::elementSize(st.dtype);
    if (size < need)
      fail(rec + " holds " + std::to_string(size) + " bytes, its storage needs " + std::to_string(need));
    auto t = torch::empty({st.numel}, torch::TensorOptions().dtype(st.dtype));
    if (need) std::memcpy(t.data_ptr(), ptr.get(), need);
    storages_[st.s] = t;
    return t;
  }

  std::vector<int64_t> ints(const PyPtr& v, const char* what) {
    if (v->kind != PyVal::Tuple && v->kind != PyVal::List) fail(std::string(what) + " is not a tuple");
    std::vector<int64_t> r;
    for (const auto& x : v->items) {
      if (x->kind != PyVal::Int) fail(std::string(what) + " holds a non-integer");
      r.push_back(x->i);
    }
    return r;
  }

  PyPtr reduce(const PyPtr& fn, const PyPtr& args) {
    if (fn->kind != PyVal::Global || args->kind != PyVal::Tuple) {
      auto o = make(PyVal::Object);
      return o;
    }
    const std::string& g = fn->s;
    if (g == "collections.OrderedDict" || g == "builtins.dict") return make(PyVal::Dict);
    if (g == "torch._utils._rebuild_tensor_v2" || g == "torch._utils._rebuild_tensor") {
      // (storage, storage_offset, size, stride, requires_grad, backward_hooks[, metadata])
      if (args->items.size() < 4 || args->items[0]->kind != PyVal::Storage || args->items[1]->kind != PyVal::Int)
        fail("a tensor rebuilt from unexpected arguments");
      const auto base = storage_tensor(*args->items[0]);
      const int64_t offset = args->items[1]->i;
      const auto size = ints(args->items[2], "a tensor's size"), stride = ints(args->items[3], "a tensor's stride");
      if (size.size() != stride.size()) fail("a tensor whose size and stride differ in length");
      // The view must lie inside its storage.
      int64_t last = offset, numel = 1;
      for (std::size_t d = 0; d < size.size(); ++d) {
        if (size[d] < 0 || stride[d] < 0) fail("a negative size or stride");
        numel *= size[d];
        if (size[d] > 0) last += (size[d] - 1) * stride[d];
      }
      if (offset < 0 || (numel > 0 && last >= base.numel()))
        fail("a tensor reaching past its storage (" + std::to_string(last + 1) + " of " +
             std::to_string(base.numel()) + " elements)");
      auto v = make(PyVal::Tensor);
      v->tensor = numel == 0 ? torch::empty(size, base.options()) : base.as_strided(size, stride, offset).clone();
      return v;
    }
    if (g == "torch._utils._rebuild_parameter" || g == "torch._utils._rebuild_parameter_with_state") {
      if (args->items.empty() || args->items[0]->kind != PyVal::Tensor) fail("a parameter without a tensor");
      return args->items[0];
    }
    auto o = make(PyVal::Object);  // anything else (torch.Size, an optimizer's state, ...): kept opaque
    o->global = g;
    return o;
  }

  std::string path_;
  const uint8_t* p_;
  std::size_t n_, pos_ = 0;
  caffe2::serialize::PyTorchStreamReader& zip_;
  std::vector<PyPtr> stack_;
  std::vector<std::size_t> marks_;
  std::map<uint32_t, PyPtr> memo_;
  std::map<std::string, torch::Tensor> storages_;
  std::vector<PyPtr> made_;  // every value made, for the destructor
};

// The dict of tensors in a torch.save'd object: the object itself or, for a
// training checkpoint, its "state_dict" / "model" entry.
const PyVal* tensor_dict(const PyVal& v, int depth = 0) {
  if (v.kind != PyVal::Dict) return nullptr;
  bool all_tensors = !v.dict.empty();
  for (const auto& [k, x] : v.dict) all_tensors = all_tensors && k->kind == PyVal::Str && x->kind == PyVal::Tensor;
  if (all_tensors) return &v;
  if (depth > 0) return nullptr;
  for (const char* key : {"state_dict", "model_state_dict", "model"})
    for (const auto& [k, x] : v.dict)
      if (k->kind == PyVal::Str && k->s == key)
        if (const PyVal* d = tensor_dict(*x, depth + 1)) return d;
  return nullptr;
}

}  // namespace

std::vector<std::pair<std::string, torch::Tensor>> read_torch_tensors(const std::string& path) {
  {
    std::ifstream f(path, std::ios::binary);
    if (!f) throw Error(path + ": cannot open the weights file (" + std::strerror(errno) + ")");
    char head[8] = {};
    f.read(head, 8);
    const std::streamsize got = f.gcount();
    if (got >= 2 && uint8_t(head[0]) == 0x80 && uint8_t(head[1]) <= 5)
      throw Error(path + ": a PyTorch file in the legacy (pre-1.6) format; re-save it with torch.save(state_dict, FILE) "
                         "from torch >= 1.6 (its zip format)");
    if (got < 4 || std::memcmp(head, "PK\x03\x04", 4) != 0)
      throw Error(path + ": not a PyTorch weights file (expected the zip of torch.save(model.state_dict(), FILE) or of "
                         "torch.jit.save)");
  }
  std::unique_ptr<caffe2::serialize::PyTorchStreamReader> zip;
  try {
    zip = std::make_unique<caffe2::serialize::PyTorchStreamReader>(path);
  } catch (const std::exception& e) {
    throw Error(path + ": damaged or truncated PyTorch file (" + first_line(e) + ")");
  }
  std::vector<std::pair<std::string, torch::Tensor>> out;
  const bool torchscript = zip->hasRecord("constants.pkl") || zip->hasRecord("code/__torch__.py");
  if (torchscript) {
    zip.reset();
    torch::jit::Module m;
    try {
      m = torch::jit::load(path, torch::kCPU);
    } catch (const std::exception& e) {
      throw Error(path + ": damaged or unreadable TorchScript file (" + first_line(e) + ")");
    }
    for (const auto& p : m.named_parameters(/*recurse=*/true)) out.push_back({p.name, p.value.detach()});
    for (const auto& b : m.named_buffers(/*recurse=*/true)) out.push_back({b.name, b.value.detach()});
  } else {
    if (!zip->hasRecord("data.pkl"))
      throw Error(path + ": a zip without data.pkl: not a file of torch.save(model.state_dict(), FILE)");
    at::DataPtr pkl;
    std::size_t n = 0;
    try {
      std::tie(pkl, n) = zip->getRecord("data.pkl");
    } catch (const std::exception& e) {
      throw Error(path + ": damaged file: cannot read data.pkl (" + first_line(e) + ")");
    }
    Unpickler u(path, static_cast<const uint8_t*>(pkl.get()), n, *zip);
    const PyPtr root = u.run();
    const PyVal* d = tensor_dict(*root);
    if (!d)
      throw Error(path + ": holds no state dict (a dict of name -> tensor, or one under \"state_dict\" or \"model\"); "
                         "save it with torch.save(model.state_dict(), FILE)");
    for (const auto& [k, x] : d->dict) out.push_back({k->s, x->tensor});
  }
  // nn.DataParallel saves every name under "module.".
  bool prefixed = !out.empty();
  for (const auto& [name, t] : out) prefixed = prefixed && name.rfind("module.", 0) == 0;
  if (prefixed)
    for (auto& [name, t] : out) name = name.substr(7);
  return out;
}

std::string load_torchvision_weights(ResNet18& net, const std::string& path, at::Generator& gen) {
  const auto file = read_torch_tensors(path);
  std::map<std::string, torch::Tensor> by_name;
  for (const auto& [name, t] : file) by_name[name] = t;
  const int64_t K = net->classes();
  std::map<std::string, torch::Tensor> dst;
  for (auto& p : net->named_parameters()) dst[p.key()] = p.value();
  for (auto& b : net->named_buffers()) dst[b.key()] = b.value();
  // Another architecture: names this net lacks (resnet34's layer1.2.*) or has alone.
  const auto expected = resnet18_tensor_shapes(K);
  std::set<std::string> known;
  for (const auto& [name, s] : expected) known.insert(name);
  for (const auto& [name, t] : dst) known.insert(name);  // + num_batches_tracked
  std::string kind_hint = " (is it torchvision's resnet18?)";
  for (const auto& [name, t] : file)
    if (!known.count(name))
      throw Error(path + ": expected torchvision resnet18 weights; tensor '" + name + "' " + shape_text(t.sizes().vec()) +
                  " is not part of resnet18 (the file has " + std::to_string(file.size()) +
                  " tensors: another architecture, e.g. resnet34?)");
  int64_t file_classes = -1;
  bool other_head = false;
  for (const auto& [name, shape] : expected) {
    const auto it = by_name.find(name);
    if (it == by_name.end())
      throw Error(path + ": expected torchvision resnet18 weights; tensor '" + name + "' " + shape_text(shape) +
                  " is missing" + kind_hint);
    const auto got = it->second.sizes().vec();
    if (got == shape) continue;
    // fc of another size, with a consistent bias: another head, same body.
    if (name == "fc.weight" && got.size() == 2 && got[1] == 512 && by_name.count("fc.bias") &&
        by_name["fc.bias"].sizes().vec() == std::vector<int64_t>{got[0]}) {
      other_head = true;
      file_classes = got[0];
      continue;
    }
    if (name == "fc.bias" && other_head) continue;
    throw Error(path + ": expected torchvision resnet18 weights; tensor '" + name + "' has shape " + shape_text(got) +
                ", resnet18 has " + shape_text(shape) + kind_hint);
  }
  torch::NoGradGuard g;
  for (const auto& [name, shape] : expected) {
    if (other_head && name.rfind("fc.", 0) == 0) continue;
    const torch::Tensor& src = by_name[name];
    if (!src.is_floating_point())
      throw Error(path + ": tensor '" + name + "' is of type " + std::string(c10::toString(src.scalar_type())) +
                  ", expected floating point");
    const auto f = src.to(torch::kFloat32).contiguous();
    if (!torch::isfinite(f).all().item<bool>())
      throw Error(path + ": tensor '" + name + "' holds NaN or inf; the file is damaged");
    dst[name].copy_(f);
  }
  if (other_head) net->init_head(gen);
  std::string what = "torchvision weights from " + path;
  if (other_head)
    what += " (fc re-initialised for " + std::to_string(K) + " classes: the file's head has " +
            std::to_string(file_classes) + ")";
  return what;
}

}  // namespace plies
