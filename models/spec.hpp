// Model SPEC strings: a name with optional parameters, e.g.
//   knn   knn:k=10,weights=distance   svm:C=1,gamma=scale   forest:trees=100
//   cnn-lstm:conv=4,hidden=256,rnn=2
// Parsing is strict: an unknown name or parameter is a plies::UsageError
// naming it and listing what is known.
#pragma once

#include <map>
#include <set>
#include <string>

namespace plies {

struct ModelSpec {
  std::string name;
  std::map<std::string, std::string> params;

  static ModelSpec parse(const std::string& text);  // throws UsageError on syntax
  std::string str() const;                          // canonical text form

  // Throws UsageError("model 'knn': unknown parameter 'q' (known: k, weights)").
  void require_known(const std::set<std::string>& known) const;
  bool has(const std::string& key) const { return params.count(key) > 0; }
  // Typed getters with defaults; a value that does not parse is a UsageError.
  long long get_int(const std::string& key, long long fallback) const;
  double get_double(const std::string& key, double fallback) const;
  std::string get_string(const std::string& key, const std::string& fallback) const;
};

}  // namespace plies
