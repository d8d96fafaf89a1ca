#include "infer/engine.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include "src/error.hpp"

namespace plies {

using stream::Aligned;
using stream::kLanes;
using stream::PackedMatrix;
using stream::round_up;

namespace {

// A vector the GEMV may read up to round_up(n) + kLanes past its start (the
// packed stride), all finite (zeros).
Aligned<float> buffer(std::size_t n) { return Aligned<float>(round_up(n, kLanes) + kLanes); }

constexpr float kMaxAbsZ = 1e6f;

}  // namespace

// ---- loading and packing ------------------------------------------------------

namespace {
std::shared_ptr<EngineModel> pack_deep(const DeepModel& dm, EngineOptions opt);
}  // namespace

void require_cpu_features() {
#if defined(__x86_64__) && defined(__GNUC__)
  // The instruction sets this file was compiled for (PLIES_NATIVE=ON: the
  // build machine's, -march=native), each checked on this CPU: a library
  // built on an AVX-512 workstation and copied to a robot's PC without it
  // must say so at open, not die of SIGILL at the first push.
  const char* missing = nullptr;
#define PLIES_NEEDS(feature) \
  if (!missing && !__builtin_cpu_supports(feature)) missing = feature;
#ifdef __AVX2__
  PLIES_NEEDS("avx2")
#endif
#ifdef __FMA__
  PLIES_NEEDS("fma")
#endif
#ifdef __AVX512F__
  PLIES_NEEDS("avx512f")
#endif
#ifdef __AVX512BW__
  PLIES_NEEDS("avx512bw")
#endif
#ifdef __AVX512VL__
  PLIES_NEEDS("avx512vl")
#endif
#ifdef __AVX512VNNI__
  PLIES_NEEDS("avx512vnni")
#endif
#undef PLIES_NEEDS
  if (missing)
    throw Error(std::string("this plies was built for CPUs with ") + missing +
                " (-DPLIES_NATIVE=ON compiles for the build machine), and this CPU lacks it: build plies on this "
                "machine, or with -DPLIES_NATIVE=OFF");
#endif
}

std::shared_ptr<const EngineModel> EngineModel::from_deep(const DeepModel& dm, EngineOptions opt) {
  require_cpu_features();
  return pack_deep(dm, opt);
}

namespace {
std::shared_ptr<EngineModel> pack_deep(const DeepModel& dm, EngineOptions opt) {
  using Rnn = EngineModel::Rnn;
  auto m = std::make_shared<EngineModel>();
  const DeepArch& a = dm.arch;
  const std::string where = "engine: " + a.name() + " model";
  if (std::size_t(a.classes) > kMaxClasses)
    throw Error(where + ": " + std::to_string(a.classes) + " classes, the engine holds at most " +
                std::to_string(kMaxClasses));
  if (dm.scaler.mean.size() != std::size_t(a.channels) || dm.scaler.scale.size() != std::size_t(a.channels))
    throw Error(where + ": the scaler has " + std::to_string(dm.scaler.mean.size()) + " channels, the network " +
                std::to_string(a.channels));
  m->kind = a.name();
  m->baseline = dm.baseline;
  m->deep = true;
  m->arch = a;
  m->precision = opt.precision;
  m->classes = dm.classes;
  m->channels = dm.channels;
  m->scaler = dm.scaler;
  const auto P = opt.precision;
  const std::size_t H = std::size_t(a.hidden), C = std::size_t(a.channels), Kc = std::size_t(a.classes);
  std::size_t in = C;
  if (a.kind == DeepKind::Mlp)
    for (int i = 0; i < a.layers; ++i) {
      const auto p = "mlp" + std::to_string(i);
      m->mlp.push_back(PackedMatrix::pack(dm.weight(p + ".weight").data(), H, in, in, dm.weight(p + ".bias").data(), P));
      in = H;
    }
  if (a.has_conv())
    for (int i = 0; i < a.conv; ++i) {
      const auto p = "conv" + std::to_string(i);
      const auto& W = dm.weight(p + ".weight");  // [H, Cin, kernel]
      const std::size_t k = std::size_t(a.kernel);
      std::vector<float> R(H * k * in);  // [H, kernel * Cin], (tap, channel)
      for (std::size_t h = 0; h < H; ++h)
        for (std::size_t c = 0; c < in; ++c)
          for (std::size_t j = 0; j < k; ++j) R[h * k * in + j * in + c] = W[(h * in + c) * k + j];
      m->conv.push_back(PackedMatrix::pack(R.data(), H, k * in, k * in, dm.weight(p + ".bias").data(), P));
      in = H;
    }
  if (a.has_rnn()) {
    const std::size_t G = std::size_t(a.gates());
    for (int l = 0; l < a.layers; ++l) {
      Rnn r;
      auto combined = [&](const std::string& s) {
        const auto &Wi = dm.weight("rnn.weight_ih" + s), &Wh = dm.weight("rnn.weight_hh" + s);
        const auto &bi = dm.weight("rnn.bias_ih" + s), &bh = dm.weight("rnn.bias_hh" + s);
        std::vector<float> W(G * H * (in + H)), b(G * H);
        for (std::size_t g = 0; g < G * H; ++g) {
          std::copy_n(Wi.data() + g * in, in, W.data() + g * (in + H));
          std::copy_n(Wh.data() + g * H, H, W.data() + g * (in + H) + in);
          b[g] = bi[g] + bh[g];
        }
        return PackedMatrix::pack(W.data(), G * H, in + H, in + H, b.data(), P);
      };
      const auto s = "_l" + std::to_string(l);
      if (a.is_gru()) {
        r.ih = PackedMatrix::pack(dm.weight("rnn.weight_ih" + s).data(), G * H, in, in,
                                  dm.weight("rnn.bias_ih" + s).data(), P);
        r.hh = PackedMatrix::pack(dm.weight("rnn.weight_hh" + s).data(), G * H, H, H,
                                  dm.weight("rnn.bias_hh" + s).data(), P);
      } else if (a.bidirectional()) {
        // Apart, so that a push projects its whole window's inputs in one
        // pass over W_ih (gemm_cols) and only W_hh is read once a step.
        auto split = [&](const std::string& d, stream::PanelMatrix& ih, stream::PackedMatrix& hh) {
          const auto &bi = dm.weight("rnn.bias_ih" + d), &bh = dm.weight("rnn.bias_hh" + d);
          std::vector<float> b(G * H);
          for (std::size_t g = 0; g < G * H; ++g) b[g] = bi[g] + bh[g];
          // Rounded at the engine's precision, as every other weight.
          ih = stream::PanelMatrix::from(PackedMatrix::pack(dm.weight("rnn.weight_ih" + d).data(), G * H, in, in,
                                                            b.data(), P));
          hh = PackedMatrix::pack(dm.weight("rnn.weight_hh" + d).data(), G * H, H, H, nullptr, P);
        };
        split(s, r.ih_window, r.hh);
        split(s + "_reverse", r.rev_ih_window, r.rev_hh);
      } else {
        r.fwd = combined(s);
      }
      m->rnn.push_back(std::move(r));
      in = std::size_t(a.head_inputs());
    }
  }
  m->head = PackedMatrix::pack(dm.weight("head.weight").data(), Kc, in, in, dm.weight("head.bias").data(), P);
  return m;
}
}  // namespace

std::shared_ptr<const EngineModel> EngineModel::from_file(const ModelFile& f, EngineOptions opt) {
  require_cpu_features();
  const std::string where = f.path.empty() ? std::string("model") : f.path;
  if (f.kind == "deep") {
    auto m = pack_deep(deep_model_from_file(f), opt);
    m->path = f.path;
    return m;
  }
  if (f.kind == "resnet18")  // the image baseline: frames, not readings
    throw Error(where + ": a resnet18 (image) model: the tactile engine streams readings; use plies evaluate or "
                        "plies predict on a dataset with camera frames, or an image policy (plies trials --method "
                        "feedback-image --image-model FILE), which run it on frames");
  if (!is_classical_kind(f.kind))
    throw Error(where + ": a " + f.kind + " model, expected a deep or classical (knn, svm, logreg, forest) model");
  // Refused, not ignored, for every caller (plies run, plies.Engine, the C API).
  if (opt.precision != stream::Precision::F32)
    throw UsageError(std::string("precision ") + stream::precision_name(opt.precision) + ": " + where + " is a " +
                     f.kind + " model, which runs exactly; bf16 and int8 are for deep weights");
  require_classical_file(f);
  auto m = std::make_shared<EngineModel>();
  m->path = f.path;
  m->kind = f.kind;
  try {
    m->classes = f.config.at("classes").get<std::vector<std::string>>();
    m->channels = f.config.at("channels").get<std::vector<std::string>>();
  } catch (const nlohmann::json::exception& e) {
    throw Error(where + ": model config lacks classes or channels (" + e.what() + ")");
  }
  if (m->classes.size() > kMaxClasses)
    throw Error(where + ": " + std::to_string(m->classes.size()) + " classes, the engine holds at most " +
                std::to_string(kMaxClasses));
  const auto C = int64_t(m->channels.size());
  m->scaler = read_scaler(f, C);
  try {
    m->baseline = TrainingBaseline::from_config(f.config, std::size_t(C));
  } catch (const std::exception& e) {
    throw Error(where + ": " + e.what());
  }
  const auto probe = load_classical_predictor(f);  // validates the predictor's tensors now, not at first push
  if (probe->num_features() != m->channels.size() || probe->num_classes() != m->classes.size())
    throw Error(where + ": the " + f.kind + " predictor has " + std::to_string(probe->num_features()) +
                " channels and " + std::to_string(probe->num_classes()) + " classes, the file names " +
                std::to_string(m->channels.size()) + " and " + std::to_string(m->classes.size()));
  m->classical_file = f;
  m->classical_proba = opt.classical_proba;
  return m;
}

std::shared_ptr<const EngineModel> EngineModel::load(const std::string& path, EngineOptions opt) {
  try {
    return from_file(read_model_file(path), opt);
  } catch (const nlohmann::json::exception& e) {
    // A header field of the wrong type that no check above names: still this
    // file's plies::Error, never a json exception past the caller's catch.
    throw Error(path + ": the model's header does not read (" + e.what() + ")");
  }
}

std::size_t EngineModel::weight_bytes() const {
  std::size_t b = head.weight_bytes();
  for (const auto& x : mlp) b += x.weight_bytes();
  for (const auto& x : conv) b += x.weight_bytes();
  for (const auto& r : rnn)
    b += r.fwd.weight_bytes() + r.ih.weight_bytes() + r.hh.weight_bytes() + r.ih_window.weight_bytes() +
         r.rev_ih_window.weight_bytes() + r.rev_hh.weight_bytes();
  return b;
}

// ---- state ------------------------------------------------------------------

struct Engine::State {
  std::size_t C = 0, K = 0, H = 0;
  uint64_t step = 0;
  Aligned<float> z;       // [C] standardised reading
  Aligned<float> logits;  // [K]
  Aligned<float> proba;   // [K]
  // mlp
  std::vector<Aligned<float>> act;  // [H] per layer
  // conv: mirrored rings [2 kernel, Cin] (each input written at slot j and j + kernel,
  // so the last `kernel` inputs, oldest first, are contiguous at `head`).
  struct Ring {
    Aligned<float> buf;
    std::size_t cin = 0, head = 0;
  };
  std::vector<Ring> ring;
  Aligned<float> conv_out;  // [H]
  // lstm / gru (causal)
  std::vector<Aligned<float>> xh;  // LSTM [In + H]: input then h; GRU [In]: input
  std::vector<Aligned<float>> h;   // GRU [H]
  std::vector<Aligned<float>> c;   // LSTM [H]
  std::vector<std::size_t> in;     // In per layer
  Aligned<float> gates, gates2;    // [4H] / GRU [3H] each
  // bilstm
  Aligned<float> win;              // [2 window, C] mirrored ring of standardised readings
  std::size_t win_head = 0, win_count = 0;
  std::size_t seq_ld = 0;          // round_up(2H): rows of seq_a / seq_b (the head reads a row's padding: zeros)
  Aligned<float> seq_a, seq_b;     // [window, seq_ld]: a layer's outputs, both directions
  Aligned<float> proj;             // [window, 4H]: a direction's input projections
  Aligned<float> hstate;           // [round_up(H)]: h of the direction being run (padding stays zero)
  // classical
  std::unique_ptr<ClassicalPredictor> pred;
};

Engine::Engine(std::shared_ptr<const EngineModel> model) : model_(std::move(model)), s_(std::make_unique<State>()) {
  if (!model_) throw Error("engine: no model");
  const EngineModel& m = *model_;
  State& s = *s_;
  s.C = m.channels.size();
  s.K = m.classes.size();
  s.z = buffer(s.C);
  s.logits = buffer(s.K);
  s.proba = buffer(s.K);
  if (!m.deep) {
    s.pred = load_classical_predictor(m.classical_file);
    return;
  }
  const DeepArch& a = m.arch;
  const std::size_t H = std::size_t(a.hidden), k = std::size_t(a.kernel);
  s.H = H;
  for (std::size_t i = 0; i < m.mlp.size(); ++i) s.act.push_back(buffer(H));
  std::size_t in = s.C;
  for (std::size_t i = 0; i < m.conv.size(); ++i) {
    State::Ring r;
    r.cin = in;
    r.buf = buffer(2 * k * in);
    s.ring.push_back(std::move(r));
    in = H;
  }
  s.conv_out = buffer(H);
  if (a.has_rnn()) {
    const std::size_t G = std::size_t(a.gates());
    // bilstm's directions run in lstm_run's own buffers (proj, hstate): no xh, no gates.
    const bool causal = !a.bidirectional();
    if (causal) {
      s.gates = buffer(G * H);
      s.gates2 = buffer(G * H);
    }
    for (int l = 0; l < a.layers; ++l) {
      s.in.push_back(in);
      if (a.is_gru()) {
        s.xh.push_back(buffer(in));
        s.h.push_back(buffer(H));
      } else {
        if (causal) s.xh.push_back(buffer(in + H));
        s.c.push_back(buffer(H));
      }
      in = std::size_t(a.head_inputs());
    }
  }
  if (a.bidirectional()) {
    const std::size_t W = std::size_t(a.window);
    s.win = buffer(2 * W * s.C);
    s.seq_ld = stream::round_up(2 * H, stream::kLanes);
    s.seq_a = buffer(W * s.seq_ld);
    s.seq_b = buffer(W * s.seq_ld);
    s.proj = buffer(W * 4 * H);
    s.hstate = buffer(stream::round_up(H, stream::kLanes));
  }
  reset();
}

Engine::Engine(Engine&&) noexcept = default;
Engine& Engine::operator=(Engine&&) noexcept = default;
Engine::~Engine() = default;

Engine Engine::open(const std::string& path, EngineOptions opt) { return Engine(EngineModel::load(path, opt)); }

void Engine::reset() noexcept PLIES_NONBLOCKING {
  State& s = *s_;
  s.step = 0;
  for (auto& r : s.ring) {
    r.buf.zero();
    r.head = 0;
  }
  for (auto& v : s.xh) v.zero();
  for (auto& v : s.h) v.zero();
  for (auto& v : s.c) v.zero();
  s.win.zero();
  s.win_head = 0;
  s.win_count = 0;
  s.logits.zero();
  s.proba.zero();
}

namespace {

// Writes x [cin] as the newest input of a mirrored ring; returns the window [kernel * cin].
inline const float* ring_push(Aligned<float>& buf, std::size_t& head, std::size_t cin, std::size_t kernel,
                              const float* x) noexcept {
  std::copy_n(x, cin, buf.data() + head * cin);
  std::copy_n(x, cin, buf.data() + (head + kernel) * cin);
  head = head + 1 == kernel ? 0 : head + 1;
  return buf.data() + head * cin;
}

// One LSTM direction over input rows [first, n) of X (stride `ld`), from
// zero state, forward from `first` or in reverse from n-1 down to `first`:
// the rows' input projections in one pass over W_ih, then per step the
// recurrent GEMV over W_hh and the cell. Writes each step's h into out rows
// (stride `ldo`) at column `col`.
void lstm_run(const stream::PanelMatrix& ih, const PackedMatrix& hh, const float* X, std::size_t ld, std::size_t first,
              std::size_t n, bool reverse, float* proj, float* h, float* c, std::size_t H, float* out,
              std::size_t ldo, std::size_t col) noexcept {
  const std::size_t G = 4 * H;
  stream::gemm_cols(ih, X + first * ld, ld, n - first, proj + first * G, G);
  std::fill_n(h, hh.Np, 0.0f);
  std::fill_n(c, H, 0.0f);
  for (std::size_t i = first; i < n; ++i) {
    const std::size_t t = reverse ? n - 1 - (i - first) : i;
    float* g = proj + t * G;
    stream::gemv_acc(hh, h, g, (i - first) % 2 == 1);
    stream::lstm_cell(g, c, h, H);
    std::copy_n(h, H, out + t * ldo + col);
  }
}

// A refused or invalid reading: no label, and NaN probabilities (as the
// Python binding and predict_window give), so a caller that reads proba
// without checking `valid` gets NaN, not the previous reading's answer.
void mark_invalid(Prediction& out, std::size_t K) noexcept PLIES_NONBLOCKING {
  out.valid = false;
  out.label = -1;
  out.classes = int(K);
  std::fill_n(out.proba.data(), K, std::numeric_limits<float>::quiet_NaN());
}

}  // namespace

bool Engine::push(const float* reading, std::size_t n, Prediction& out) noexcept PLIES_NONBLOCKING {
  if (n != s_->C || reading == nullptr) {
    mark_invalid(out, s_->K);
    return false;
  }
  return push(reading, out);
}

bool Engine::push(const float* reading, Prediction& out) noexcept PLIES_NONBLOCKING {
  State& s = *s_;
  const EngineModel& m = *model_;
  out.classes = int(s.K);
  // Checked before any state changes: a bad reading leaves the stream as it was.
  // z is scratch, not state. |z| > kMaxAbsZ (a million standard deviations: a
  // garbled serial frame, not a touch) would overflow the network's state.
  m.scaler.apply(reading, s.z.data());
  for (std::size_t c = 0; c < s.C; ++c)
    if (!std::isfinite(reading[c]) || !(std::fabs(s.z[c]) <= kMaxAbsZ)) {
      mark_invalid(out, s.K);
      out.step = s.step;
      return false;
    }
  ++s.step;

  if (!m.deep) {
    if (m.classical_proba) {
      out.label = s.pred->predict_with_proba(s.z.data(), s.proba.data());
    } else {
      out.label = s.pred->predict(s.z.data());
      std::fill_n(s.proba.data(), s.K, 0.0f);
      s.proba[std::size_t(out.label)] = 1.0f;
    }
    std::copy_n(s.proba.data(), s.K, s.logits.data());
  } else {
    const DeepArch& a = m.arch;
    const std::size_t H = s.H;
    const float* feat = s.z.data();
    if (a.bidirectional()) {
      const std::size_t W = std::size_t(a.window);
      const float* rows = ring_push(s.win, s.win_head, s.C, W, s.z.data());  // [W, C], oldest first
      s.win_count = std::min(s.win_count + 1, W);
      const std::size_t nn = s.win_count;
      const float* X = rows + (W - nn) * s.C;
      std::size_t ld = s.C;
      float* bufs[2] = {s.seq_a.data(), s.seq_b.data()};
      for (std::size_t l = 0; l < m.rnn.size(); ++l) {
        float* o = bufs[l % 2];
        const auto& r = m.rnn[l];
        // The last layer's reverse direction is needed at the last step
        // only, where it has seen one reading.
        const std::size_t rev_first = l + 1 == m.rnn.size() ? nn - 1 : 0;
        lstm_run(r.ih_window, r.hh, X, ld, 0, nn, false, s.proj.data(), s.hstate.data(), s.c[l].data(), H, o,
                 s.seq_ld, 0);
        lstm_run(r.rev_ih_window, r.rev_hh, X, ld, rev_first, nn, true, s.proj.data(), s.hstate.data(),
                 s.c[l].data(), H, o, s.seq_ld, H);
        X = o;
        ld = s.seq_ld;
      }
      feat = X + (nn - 1) * ld;
    } else {
      for (std::size_t i = 0; i < m.mlp.size(); ++i) {
        stream::gemv(m.mlp[i], feat, s.act[i].data());
        stream::relu(s.act[i].data(), H);
        feat = s.act[i].data();
      }
      const std::size_t k = std::size_t(a.kernel);
      for (std::size_t i = 0; i < m.conv.size(); ++i) {
        auto& r = s.ring[i];
        const float* w = ring_push(r.buf, r.head, r.cin, k, feat);
        stream::gemv(m.conv[i], w, s.conv_out.data());
        stream::relu(s.conv_out.data(), H);
        feat = s.conv_out.data();
      }
      for (std::size_t l = 0; l < m.rnn.size(); ++l) {
        const std::size_t in = s.in[l];
        float* xh = s.xh[l].data();
        std::copy_n(feat, in, xh);
        if (a.is_gru()) {
          stream::gemv(m.rnn[l].ih, xh, s.gates.data());
          stream::gemv(m.rnn[l].hh, s.h[l].data(), s.gates2.data());
          stream::gru_cell(s.gates.data(), s.gates2.data(), s.h[l].data(), H);
          feat = s.h[l].data();
        } else {
          stream::gemv(m.rnn[l].fwd, xh, s.gates.data());
          stream::lstm_cell(s.gates.data(), s.c[l].data(), xh + in, H);
          feat = xh + in;
        }
      }
    }
    stream::gemv(m.head, feat, s.logits.data());
    // softmax
    float mx = s.logits[0];
    for (std::size_t j = 1; j < s.K; ++j) mx = std::max(mx, s.logits[j]);
    float sum = 0;
    for (std::size_t j = 0; j < s.K; ++j) sum += s.proba[j] = std::exp(s.logits[j] - mx);
    for (std::size_t j = 0; j < s.K; ++j) s.proba[j] /= sum;
    int best = 0;
    for (std::size_t j = 1; j < s.K; ++j)
      if (s.proba[j] > s.proba[std::size_t(best)]) best = int(j);
    out.label = best;
  }
  std::copy_n(s.proba.data(), s.K, out.proba.data());
  out.valid = true;
  out.step = s.step;
  return true;
}

const float* Engine::logits() const noexcept PLIES_NONBLOCKING { return s_->logits.data(); }

void Engine::predict_window(const float* raw, std::size_t T, float* proba) noexcept {
  reset();
  Prediction p;
  const std::size_t C = s_->C, K = s_->K;
  for (std::size_t t = 0; t < T; ++t) {
    if (push(raw + t * C, p))
      std::copy_n(p.proba.data(), K, proba + t * K);
    else
      std::fill_n(proba + t * K, K, std::numeric_limits<float>::quiet_NaN());
  }
}

std::size_t Engine::channels() const noexcept { return s_->C; }
std::size_t Engine::classes() const noexcept { return s_->K; }
const std::vector<std::string>& Engine::class_names() const noexcept { return model_->classes; }
const std::string& Engine::kind() const noexcept { return model_->kind; }
std::size_t Engine::streaming_window() const noexcept {
  return model_->deep && model_->arch.bidirectional() ? std::size_t(model_->arch.window) : 0;
}
const EngineModel& Engine::model() const noexcept { return *model_; }
std::shared_ptr<const EngineModel> Engine::shared_model() const noexcept { return model_; }

}  // namespace plies
