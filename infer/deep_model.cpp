#include "infer/deep_model.hpp"

#include <climits>
#include <cmath>
#include <cstdint>

#include "src/error.hpp"

namespace plies {
namespace {

const std::pair<DeepKind, const char*> kKindNames[] = {
    {DeepKind::Mlp, "mlp"},   {DeepKind::Cnn, "cnn"},         {DeepKind::Lstm, "lstm"},
    {DeepKind::BiLstm, "bilstm"}, {DeepKind::Gru, "gru"},     {DeepKind::CnnLstm, "cnn-lstm"},
    {DeepKind::CnnGru, "cnn-gru"}};

}  // namespace

bool parse_deep_kind(const std::string& name, DeepKind& out) {
  for (const auto& [k, n] : kKindNames)
    if (name == n) {
      out = k;
      return true;
    }
  return false;
}

std::string DeepArch::name() const {
  for (const auto& [k, n] : kKindNames)
    if (k == kind) return n;
  return "?";
}

nlohmann::json DeepArch::to_json() const {
  return {{"arch", name()},   {"channels", channels}, {"classes", classes}, {"conv", conv},
          {"kernel", kernel}, {"hidden", hidden},     {"layers", layers},   {"dropout", dropout},
          {"window", window}};
}

DeepArch DeepArch::from_json(const nlohmann::json& j, const std::string& where) {
  DeepArch a;
  auto get_int = [&](const char* key, int lo, int hi) {
    if (!j.contains(key) || !j[key].is_number_integer())
      throw Error(where + ": architecture field '" + key + "' is missing or not an integer");
    // Read wide: get<int> had cut 2^40 to 0 in the message.
    const int64_t v = j[key].is_number_unsigned() && j[key].get<uint64_t>() > uint64_t(INT64_MAX)
                          ? INT64_MAX
                          : j[key].get<int64_t>();
    if (v < lo || v > hi)
      throw Error(where + ": architecture field '" + key + "' = " + std::to_string(v) + ", expected " +
                  std::to_string(lo) + ".." + std::to_string(hi));
    return int(v);
  };
  if (!j.contains("arch") || !j["arch"].is_string() || !parse_deep_kind(j["arch"].get<std::string>(), a.kind))
    throw Error(where + ": unknown or missing deep architecture name");
  a.channels = get_int("channels", 1, 1 << 16);
  a.classes = get_int("classes", 2, 1 << 16);
  // What each kind has at least one of: a file that says 0 recurrent layers
  // had opened as a cnn without its LSTM and predicted otherwise.
  a.conv = get_int("conv", a.has_conv() ? 1 : 0, 64);
  a.kernel = get_int("kernel", 1, 1024);
  a.hidden = get_int("hidden", 1, 1 << 16);
  a.layers = get_int("layers", a.has_rnn() || a.kind == DeepKind::Mlp ? 1 : 0, 64);
  a.window = get_int("window", 1, 1 << 20);
  if (j.contains("dropout") && !j["dropout"].is_number())
    throw Error(where + ": architecture field 'dropout' is not a number");
  a.dropout = j.value("dropout", 0.0f);
  return a;
}

std::vector<std::pair<std::string, std::vector<int64_t>>> DeepArch::weight_shapes() const {
  std::vector<std::pair<std::string, std::vector<int64_t>>> w;
  const int64_t H = hidden, C = channels, K = classes;
  int64_t in = C;
  if (kind == DeepKind::Mlp) {
    for (int i = 0; i < layers; ++i) {
      const auto p = "mlp" + std::to_string(i);
      w.push_back({p + ".weight", {H, in}});
      w.push_back({p + ".bias", {H}});
      in = H;
    }
  }
  if (has_conv()) {
    for (int i = 0; i < conv; ++i) {
      const auto p = "conv" + std::to_string(i);
      w.push_back({p + ".weight", {H, in, kernel}});
      w.push_back({p + ".bias", {H}});
      in = H;
    }
  }
  if (has_rnn()) {
    const int64_t G = gates();
    for (int l = 0; l < layers; ++l) {
      for (const char* dir : bidirectional() ? std::vector<const char*>{"", "_reverse"} : std::vector<const char*>{""}) {
        const auto s = "_l" + std::to_string(l) + dir;
        w.push_back({"rnn.weight_ih" + s, {G * H, in}});
        w.push_back({"rnn.weight_hh" + s, {G * H, H}});
        w.push_back({"rnn.bias_ih" + s, {G * H}});
        w.push_back({"rnn.bias_hh" + s, {G * H}});
      }
      in = bidirectional() ? 2 * H : H;
    }
  }
  w.push_back({"head.weight", {K, in}});
  w.push_back({"head.bias", {K}});
  return w;
}

const std::vector<float>& DeepModel::weight(const std::string& name) const {
  const auto it = weights.find(name);
  if (it == weights.end()) throw Error("deep model: missing weight '" + name + "'");
  return it->second;
}

nlohmann::json training_record_for_file(nlohmann::json t) {
  static const char* const kTimings[] = {"readings_per_s",       "images_per_s",  "step_images_per_s",
                                         "augment_ms_per_image", "train_seconds", "seconds"};
  if (!t.is_object()) return t;
  for (const char* k : kTimings) t.erase(k);
  if (const auto h = t.find("history"); h != t.end() && h->is_array())
    for (auto& row : *h)
      if (row.is_object())
        for (const char* k : kTimings) row.erase(k);
  return t;
}

ModelFile deep_model_to_file(const DeepModel& m) {
  ModelFile f;
  f.kind = "deep";
  f.config = {{"spec", m.spec},       {"classes", m.classes}, {"channels", m.channels},
              {"arch", m.arch.to_json()}, {"training", training_record_for_file(m.training)}};
  const auto C = int64_t(m.scaler.mean.size());
  f.put_f32("scaler.mean", m.scaler.mean.data(), {C});
  f.put_f32("scaler.scale", m.scaler.scale.data(), {C});
  for (const auto& [name, shape] : m.arch.weight_shapes()) f.put_f32(name, m.weight(name).data(), shape);
  if (!m.baseline.empty()) f.config["baseline"] = m.baseline.to_json();
  return f;
}

DeepModel deep_model_from_file(const ModelFile& f) {
  const std::string& where = f.path.empty() ? std::string("deep model") : f.path;
  if (f.kind != "deep") throw Error(where + ": a " + f.kind + " model, expected a deep model");
  DeepModel m;
  if (!f.config.contains("arch")) throw Error(where + ": no architecture in the model file");
  m.arch = DeepArch::from_json(f.config["arch"], where);
  try {  // a hand-edited header: a number where a name belongs is this file's error, not a json type_error
    m.spec = f.config.value("spec", m.arch.name());
    m.classes = f.config.value("classes", std::vector<std::string>{});
    m.channels = f.config.value("channels", std::vector<std::string>{});
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": the model's spec, classes or channels are not text (" + e.what() + ")");
  }
  if (int(m.classes.size()) != m.arch.classes || int(m.channels.size()) != m.arch.channels)
    throw Error(where + ": class or channel names do not match the architecture's sizes");
  m.training = f.config.value("training", nlohmann::json::object());
  const int64_t C = m.arch.channels;
  try {
    m.baseline = TrainingBaseline::from_config(f.config, std::size_t(C));
  } catch (const std::exception& e) {
    throw Error(where + ": " + e.what());
  }
  m.scaler = read_scaler(f, C);
  for (const auto& [name, shape] : m.arch.weight_shapes()) {
    m.weights[name] = f.get_f32(name, shape);
    for (float w : m.weights[name])
      if (!std::isfinite(w)) throw Error(where + ": weight tensor '" + name + "' holds NaN or inf; the file is damaged");
  }
  // Every tensor is one the architecture reads: one left over means the
  // header and the weights disagree (an edited header), not a smaller model.
  for (const auto& [name, t] : f.tensors)
    if (!m.weights.count(name) && name != "scaler.mean" && name != "scaler.scale" && name != kModelChecksumTensor)
      throw Error(where + ": tensor '" + name + "' is not one a " + m.arch.name() + " of these sizes has (conv " +
                  std::to_string(m.arch.conv) + ", layers " + std::to_string(m.arch.layers) +
                  "): the header and the weights disagree");
  return m;
}

void save_deep_model(const DeepModel& m, const std::string& path) { write_model_file(deep_model_to_file(m), path); }

DeepModel load_deep_model(const std::string& path) { return deep_model_from_file(read_model_file(path, "deep")); }

}  // namespace plies
