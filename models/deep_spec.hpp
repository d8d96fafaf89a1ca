// Deep model SPECs -> architectures:
//   mlp:hidden=256,layers=2           cnn:conv=4,hidden=256,kernel=5
//   lstm:hidden=256,rnn=2             bilstm:hidden=256,rnn=2,window=64
//   gru, cnn-lstm:conv=4,hidden=256,rnn=2, cnn-gru       (+ dropout=0.1 everywhere)
// Channels and classes come from the data, never from the spec.
#pragma once

#include <string>

#include "infer/deep_model.hpp"
#include "models/spec.hpp"

namespace plies {

// True for mlp, cnn, lstm, bilstm, gru, cnn-lstm, cnn-gru.
bool is_deep_model(const std::string& name);

// Checks names and values; throws UsageError naming the bad part.
DeepArch deep_arch_from_spec(const ModelSpec& spec, int channels, int classes);

}  // namespace plies
