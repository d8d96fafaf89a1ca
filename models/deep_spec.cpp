#include "models/deep_spec.hpp"

#include "src/error.hpp"

namespace plies {

bool is_deep_model(const std::string& name) {
  DeepKind k;
  return parse_deep_kind(name, k);
}

DeepArch deep_arch_from_spec(const ModelSpec& spec, int channels, int classes) {
  DeepArch a;
  if (!parse_deep_kind(spec.name, a.kind))
    throw UsageError("unknown deep model '" + spec.name + "' (known: mlp, cnn, lstm, bilstm, gru, cnn-lstm, cnn-gru)");
  std::set<std::string> known = {"hidden", "dropout"};
  if (a.has_conv()) known.insert({"conv", "kernel"});
  if (a.has_rnn()) known.insert("rnn");
  if (a.kind == DeepKind::Mlp) known.insert("layers");
  if (a.bidirectional()) known.insert("window");
  spec.require_known(known);
  auto in_range = [&](const char* key, long long v, long long lo, long long hi) {
    if (v < lo || v > hi)
      throw UsageError("model '" + spec.name + "': " + key + "=" + std::to_string(v) + " is out of range (" +
                       std::to_string(lo) + ".." + std::to_string(hi) + ")");
    return int(v);
  };
  a.channels = channels;
  a.classes = classes;
  a.hidden = in_range("hidden", spec.get_int("hidden", 256), 1, 8192);
  a.conv = a.has_conv() ? in_range("conv", spec.get_int("conv", 4), 1, 32) : 0;
  a.kernel = a.has_conv() ? in_range("kernel", spec.get_int("kernel", 5), 1, 257) : 1;
  a.layers = a.kind == DeepKind::Mlp ? in_range("layers", spec.get_int("layers", 2), 1, 16)
             : a.has_rnn()           ? in_range("rnn", spec.get_int("rnn", 2), 1, 16)
                                     : 0;
  a.window = a.bidirectional() ? in_range("window", spec.get_int("window", 64), 2, 100000) : 1;
  const double d = spec.get_double("dropout", 0.1);
  if (!(d >= 0.0 && d < 1.0))
    throw UsageError("model '" + spec.name + "': dropout=" + std::to_string(d) + " must be in [0, 1)");
  a.dropout = float(d);
  return a;
}

}  // namespace plies
