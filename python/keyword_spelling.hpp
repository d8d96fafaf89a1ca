// The library's messages name options as the CLI spells them (`--val-frac`,
// `--no-balance`); from Python they are keywords (`val_frac`,
// `balanced=False`). Both modules' exception translators pass every message
// through this, so an error names what the Python caller typed.
#pragma once

#include <cctype>
#include <string>

namespace plies::python {

// Only the flags that are keywords of plies.train, plies.cv or plies.Engine
// are respelt: a message that names another command's flag (`plies simulate
// --camera`) keeps it.
inline std::string keyword_spelling(const std::string& message) {
  static const char* const keywords[] = {
      "epochs", "batch",      "lr",        "window",     "stride",      "burn-in",    "patience", "val-frac",
      "clip",   "weight-decay", "aug-offset", "aug-gain", "aug-noise",   "no-balance", "checkpoint", "resume",
      "metrics", "weights",   "folds",     "scheme",     "train-frac",  "seed",       "group-column", "rule",
      "threads", "precision", "model"};
  std::string out;
  out.reserve(message.size());
  for (std::size_t i = 0; i < message.size();) {
    const bool starts = message.compare(i, 2, "--") == 0 &&
                        (i == 0 || !(std::isalnum((unsigned char)message[i - 1]) || message[i - 1] == '-' ||
                                     message[i - 1] == '/' || message[i - 1] == '_' || message[i - 1] == '.'));
    std::size_t j = i + 2;
    while (starts && j < message.size() &&
           (std::islower((unsigned char)message[j]) ||
            (message[j] == '-' && j + 1 < message.size() && std::islower((unsigned char)message[j + 1]))))
      ++j;
    std::string name = starts ? message.substr(i + 2, j - i - 2) : std::string();
    bool keyword = false;
    for (const char* k : keywords) keyword |= name == k;
    if (!keyword) {
      out += message[i++];
      continue;
    }
    if (name == "no-balance") name = "balanced=False";
    else if (name == "model") name = "spec";
    else
      for (char& c : name)
        if (c == '-') c = '_';
    out += name;
    i = j;
    // "--train-frac 1" is train_frac=1 in a call.
    if (i + 1 < message.size() && message[i] == ' ' &&
        (std::isdigit((unsigned char)message[i + 1]) ||
         (message[i + 1] == '-' && i + 2 < message.size() && std::isdigit((unsigned char)message[i + 2])))) {
      out += '=';
      ++i;
    }
  }
  return out;
}

}  // namespace plies::python
