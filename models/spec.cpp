#include "models/spec.hpp"

#include <cerrno>
#include <cmath>
#include <cctype>
#include <cstdlib>

#include "src/error.hpp"

namespace plies {

static std::string trim(const std::string& s) {
  const auto b = s.find_first_not_of(" \t");
  if (b == std::string::npos) return "";
  const auto e = s.find_last_not_of(" \t");
  return s.substr(b, e - b + 1);
}

ModelSpec ModelSpec::parse(const std::string& text) {
  ModelSpec spec;
  const auto colon = text.find(':');
  spec.name = trim(text.substr(0, colon));
  if (spec.name.empty()) throw UsageError("model spec '" + text + "': missing model name (e.g. knn:k=10)");
  for (char ch : spec.name)
    if (!(std::isalnum(static_cast<unsigned char>(ch)) || ch == '-' || ch == '_'))
      throw UsageError("model spec '" + text + "': bad model name '" + spec.name + "'");
  if (colon == std::string::npos) return spec;
  const std::string rest = text.substr(colon + 1);
  std::size_t pos = 0;
  while (pos <= rest.size()) {
    auto comma = rest.find(',', pos);
    if (comma == std::string::npos) comma = rest.size();
    const std::string item = trim(rest.substr(pos, comma - pos));
    pos = comma + 1;
    if (item.empty()) {
      if (comma == rest.size() && rest.empty()) break;
      throw UsageError("model spec '" + text + "': empty parameter (expected name=value,name=value)");
    }
    const auto eq = item.find('=');
    if (eq == std::string::npos)
      throw UsageError("model spec '" + text + "': parameter '" + item + "' has no value (expected name=value)");
    const std::string key = trim(item.substr(0, eq)), value = trim(item.substr(eq + 1));
    if (key.empty() || value.empty())
      throw UsageError("model spec '" + text + "': parameter '" + item + "' needs a name and a value");
    if (spec.params.count(key)) throw UsageError("model spec '" + text + "': parameter '" + key + "' given twice");
    spec.params[key] = value;
    if (comma == rest.size()) break;
  }
  return spec;
}

std::string ModelSpec::str() const {
  std::string s = name;
  char sep = ':';
  for (const auto& [k, v] : params) {
    s += sep;
    s += k + "=" + v;
    sep = ',';
  }
  return s;
}

void ModelSpec::require_known(const std::set<std::string>& known) const {
  for (const auto& [k, v] : params) {
    if (known.count(k)) continue;
    std::string list;
    for (const auto& n : known) list += (list.empty() ? "" : ", ") + n;
    throw UsageError("model '" + name + "': unknown parameter '" + k + "' (known: " + (list.empty() ? "none" : list) +
                     ")");
  }
}

long long ModelSpec::get_int(const std::string& key, long long fallback) const {
  const auto it = params.find(key);
  if (it == params.end()) return fallback;
  const char* s = it->second.c_str();
  char* end = nullptr;
  errno = 0;
  const long long v = std::strtoll(s, &end, 10);
  if (errno != 0 || end == s || *end != '\0')
    throw UsageError("model '" + name + "': parameter " + key + "='" + it->second + "' is not an integer");
  return v;
}

double ModelSpec::get_double(const std::string& key, double fallback) const {
  const auto it = params.find(key);
  if (it == params.end()) return fallback;
  const char* s = it->second.c_str();
  char* end = nullptr;
  errno = 0;
  const double v = std::strtod(s, &end);
  if (errno != 0 || end == s || *end != '\0' || !std::isfinite(v))
    throw UsageError("model '" + name + "': parameter " + key + "='" + it->second + "' is not a number");
  return v;
}

std::string ModelSpec::get_string(const std::string& key, const std::string& fallback) const {
  const auto it = params.find(key);
  return it == params.end() ? fallback : it->second;
}

}  // namespace plies
