// Deep time-series classifiers as plain data: the architecture, the scaler,
// the names and the weights. Written by train/ (LibTorch), read by the engine
// (no LibTorch) and by the TorchScript exporter; stored in the native model
// file (kind "deep", infer/model_file.hpp).
//
// Letters: B batch, T time steps, C channels, H hidden size, K classes, L layers.
//
// Every architecture maps a window [T, C] of standardised readings to
// per-step logits [T, K]:
//   mlp        per reading: L x (Linear H, ReLU), Linear K
//   cnn        conv stack, Linear K per step
//   lstm, gru  L recurrent layers (H), Linear K per step
//   bilstm     bidirectional L x LSTM (H each way), Linear K per step: not
//              causal, streamed over a trailing window of `window` readings
//   cnn-lstm, cnn-gru   conv stack feeding the recurrent layers
// The conv stack is `conv` causal Conv1d layers (kernel `kernel`, H output
// channels, left zero padding kernel-1, ReLU), so step t sees only readings
// <= t and a streaming engine with zeroed ring buffers gives exactly the
// windowed result.
//
// Weight names (PyTorch's conventions, shapes row-major):
//   conv{i}.weight [H, Cin, kernel], conv{i}.bias [H]   (Cin = C for i = 0, else H)
//   mlp{i}.weight [H, Cin], mlp{i}.bias [H]
//   rnn.weight_ih_l{l}[_reverse] [G*H, In], rnn.weight_hh_l{l}[_reverse] [G*H, H],
//   rnn.bias_ih_l{l}[_reverse] [G*H], rnn.bias_hh_l{l}[_reverse] [G*H]
//     (G = 4 for LSTM, gate order i, f, g, o; G = 3 for GRU, order r, z, n)
//   head.weight [K, H or 2H], head.bias [K]
#pragma once

#include <map>
#include <nlohmann/json.hpp>

#include "infer/training_baseline.hpp"
#include <string>
#include <vector>

#include "infer/classical.hpp"  // Scaler
#include "infer/model_file.hpp"

namespace plies {

enum class DeepKind { Mlp, Cnn, Lstm, BiLstm, Gru, CnnLstm, CnnGru };

struct DeepArch {
  DeepKind kind = DeepKind::CnnLstm;
  int channels = 15;   // C, from the data
  int classes = 4;     // K, from the data
  int conv = 4;        // conv layers (cnn, cnn-lstm, cnn-gru)
  int kernel = 5;      // conv kernel size
  int hidden = 256;    // H
  int layers = 2;      // recurrent layers (or MLP hidden layers)
  float dropout = 0.1f;
  int window = 64;     // bilstm's trailing streaming window

  bool has_conv() const { return kind == DeepKind::Cnn || kind == DeepKind::CnnLstm || kind == DeepKind::CnnGru; }
  bool has_rnn() const { return !(kind == DeepKind::Mlp || kind == DeepKind::Cnn); }
  bool is_gru() const { return kind == DeepKind::Gru || kind == DeepKind::CnnGru; }
  bool bidirectional() const { return kind == DeepKind::BiLstm; }
  bool causal() const { return !bidirectional(); }
  int gates() const { return is_gru() ? 3 : 4; }
  int head_inputs() const { return bidirectional() ? 2 * hidden : hidden; }

  std::string name() const;  // "cnn-lstm", ...
  nlohmann::json to_json() const;
  // Throws plies::Error("<where>: ...") on a missing or bad field.
  static DeepArch from_json(const nlohmann::json& j, const std::string& where);

  // Every weight this architecture has, with its shape, in a fixed order.
  std::vector<std::pair<std::string, std::vector<int64_t>>> weight_shapes() const;
};

// Parses a deep kind name; returns false if `name` is not one.
bool parse_deep_kind(const std::string& name, DeepKind& out);

struct DeepModel {
  DeepArch arch;
  Scaler scaler;                      // applied to raw readings before the network
  std::vector<std::string> classes;   // [K]
  std::vector<std::string> channels;  // [C]
  std::string spec;                   // the SPEC it was trained from
  std::map<std::string, std::vector<float>> weights;  // name -> row-major values (shapes: arch.weight_shapes())
  nlohmann::json training;            // how it was trained (epochs, seed, metrics), for provenance
  TrainingBaseline baseline;          // the training data's no-contact field (empty: unknown)

  const std::vector<float>& weight(const std::string& name) const;  // throws if missing
};

// Native model file (kind "deep"). Loading checks every weight's shape
// against the architecture and names the file on any mismatch.
void save_deep_model(const DeepModel& m, const std::string& path);
DeepModel load_deep_model(const std::string& path);
DeepModel deep_model_from_file(const ModelFile& f);
ModelFile deep_model_to_file(const DeepModel& m);

// A training record as a model file keeps it (deep and image models): without
// its wall-clock figures (readings_per_s, seconds, ...; top level and each
// epoch's row), so the same seed gives the same file byte for byte. They stay
// in the metrics log and in the in-memory record the trainer returns.
nlohmann::json training_record_for_file(nlohmann::json training);

}  // namespace plies
