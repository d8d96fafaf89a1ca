// The real-time inference engine: one reading in, one prediction out, no
// heap allocation, no lock, no LibTorch.
//
//   plies::Engine eng = plies::Engine::open("cnn_lstm.plies");   // allocates everything
//   plies::Prediction p;
//   eng.reset();                                  // at grasp onset (the gripper closes)
//   for (each 400 Hz ReSkin reading r[15]) {
//     if (eng.push(r, 15, p) && p.valid) use(p.label, p.proba);   // noexcept, O(1) per reading
//   }
//
// Any native model file: deep (mlp, cnn, lstm, gru, bilstm, cnn-lstm, cnn-gru)
// or classical (knn, svm, logreg, forest).
//
// Streaming semantics (identical to the TorchScript export's step()):
//   - causal convolutions keep a ring buffer of their last kernel inputs,
//     zeroed by reset(): streaming gives exactly the windowed model's output;
//   - recurrent state (h, c) is carried from reset();
//   - bilstm is not causal: each push runs the network over the trailing
//     arch.window readings (fewer right after reset) and returns the output
//     at the newest one. Work per reading is O(window), not O(1); the engine
//     says so through streaming_window().
//   - classical models see each standardised reading on its own.
//
// Bad readings: a reading with NaN or Inf (or one that standardises beyond
// 1e6 standard deviations: a garbled frame) gives p.valid = false, label -1
// and NaN in proba[0..K), and leaves every state untouched; push(reading, n,
// p) with n != channels() returns false (refused) the same way.
//
// Threads: one Engine serves one thread at a time. Engines built from one
// shared EngineModel (Engine(model)) share its read-only packed weights, each
// with its own state; classical engines each hold their own predictor (the
// kNN search scratch is per object).
//
// Letters: C channels, K classes, H hidden, T readings.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "infer/classical.hpp"
#include "infer/deep_model.hpp"
#include "infer/stream_kernels.hpp"
#include "infer/nonblocking.hpp"

namespace plies {

// Throws plies::Error when this CPU lacks an instruction set the engine was
// compiled for (PLIES_NATIVE=ON builds for the build machine's CPU); every
// open calls it, and so does plies' main().
void require_cpu_features();

// The most classes a Prediction holds (checked at open).
inline constexpr std::size_t kMaxClasses = 32;

struct Prediction {
  bool valid = false;  // false: bad reading (NaN/Inf) or nothing pushed yet
  int label = -1;      // predicted class, -1 when !valid (proba is NaN then)
  int classes = 0;     // K: proba[0..K) are meaningful
  uint64_t step = 0;   // readings accepted since reset() (this one included)
  std::array<float, kMaxClasses> proba{};  // softmax (deep) or predict_proba (classical)
};

struct EngineOptions {
  stream::Precision precision = stream::Precision::F32;  // deep weights only; classical models are exact
  // Classical models: also compute predict_proba (a second kNN search). false:
  // the label alone (predict), proba one-hot; half the kNN latency.
  bool classical_proba = true;
};

// A loaded, packed model: read-only after construction, shared between engines.
struct EngineModel {
  std::string path, kind;  // kind: "cnn-lstm", ..., "knn", ...
  bool deep = false;
  DeepArch arch;           // deep only
  stream::Precision precision = stream::Precision::F32;
  bool classical_proba = true;
  std::vector<std::string> classes, channels;
  Scaler scaler;
  TrainingBaseline baseline;  // the training data's no-contact field (empty: the file predates it)

  // Deep: one packed matrix per layer (bias folded in).
  struct Rnn {
    stream::PackedMatrix fwd;       // causal LSTM: [4H, In+H] ([W_ih | W_hh], b_ih + b_hh), one GEMV a step
    stream::PackedMatrix ih, hh;    // GRU: W_ih [3H, In] + b_ih, W_hh [3H, H] + b_hh (the n gate needs them apart);
                                    // bilstm: hh = W_hh [4H, H] of the forward direction
    stream::PanelMatrix ih_window;  // bilstm: W_ih [4H, In] + b_ih + b_hh, for the whole window at once
    stream::PanelMatrix rev_ih_window;
    stream::PackedMatrix rev_hh;    // bilstm, reverse direction
  };
  std::vector<stream::PackedMatrix> mlp, conv;  // conv: [H, kernel * Cin], columns (tap j, channel c), oldest tap first
  std::vector<Rnn> rnn;
  stream::PackedMatrix head;                    // [K, H or 2H]

  ModelFile classical_file;  // classical only: each engine builds its own predictor from it

  // Loads and packs; throws plies::Error naming the file, UsageError for
  // bf16 or int8 precision with a classical model (it runs exactly).
  static std::shared_ptr<const EngineModel> load(const std::string& path, EngineOptions opt = {});
  static std::shared_ptr<const EngineModel> from_deep(const DeepModel& m, EngineOptions opt = {});
  static std::shared_ptr<const EngineModel> from_file(const ModelFile& f, EngineOptions opt = {});

  std::size_t weight_bytes() const;  // bytes one push streams (deep), for the floor
};

class Engine {
 public:
  // Loads `path` and allocates every buffer. Throws as EngineModel::load.
  static Engine open(const std::string& path, EngineOptions opt = {});
  // An engine over a shared model (own state, shared weights).
  explicit Engine(std::shared_ptr<const EngineModel> model);
  Engine(Engine&&) noexcept;
  Engine& operator=(Engine&&) noexcept;
  ~Engine();

  // Zeroes ring buffers and recurrent state. noexcept, no allocation.
  void reset() noexcept PLIES_NONBLOCKING;
  // reading: [C] raw (unstandardised) values. Returns out.valid.
  bool push(const float* reading, Prediction& out) noexcept PLIES_NONBLOCKING;
  // The checked form: refuses (returns false, state untouched, out.valid =
  // false) a reading whose width n is not channels().
  bool push(const float* reading, std::size_t n, Prediction& out) noexcept PLIES_NONBLOCKING;
  // Raw per-step logits of the last valid push (deep: [K] logits; classical: proba).
  const float* logits() const noexcept PLIES_NONBLOCKING;

  // Batch: reset(), then push T readings raw [T, C]; proba [T, K] (rows of
  // invalid readings are NaN). May not be called concurrently with push.
  void predict_window(const float* raw, std::size_t T, float* proba) noexcept;

  std::size_t channels() const noexcept;
  std::size_t classes() const noexcept;
  const std::vector<std::string>& class_names() const noexcept;
  const std::string& kind() const noexcept;
  // bilstm: the trailing window each push runs over; 0 for O(1) streaming models.
  std::size_t streaming_window() const noexcept;
  const EngineModel& model() const noexcept;
  std::shared_ptr<const EngineModel> shared_model() const noexcept;

 private:
  struct State;
  std::shared_ptr<const EngineModel> model_;
  std::unique_ptr<State> s_;
};

}  // namespace plies
