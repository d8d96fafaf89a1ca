#include "policy/overrides.hpp"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <string>
#include <vector>

#include "src/error.hpp"

namespace plies::policy {

void apply_overrides(const std::string& flag, const std::vector<OverrideField>& fields, const std::string& text) {
  std::size_t pos = 0;
  std::vector<std::string> given;  // a key given twice would keep only its last value, silently
  while (pos < text.size()) {
    std::size_t end = text.find(',', pos);
    if (end == std::string::npos) end = text.size();
    const std::string item = text.substr(pos, end - pos);
    pos = end + 1;
    if (item.empty()) continue;
    const auto eq = item.find('=');
    if (eq == std::string::npos) throw UsageError(flag + ": expected key=value, got '" + item + "'");
    const std::string key = item.substr(0, eq), val = item.substr(eq + 1);
    const OverrideField* f = nullptr;
    for (const auto& x : fields)
      if (key == x.key) f = &x;
    if (!f) {
      std::string known;
      for (const auto& x : fields) known += (known.empty() ? "" : ", ") + std::string(x.key);
      throw UsageError(flag + ": unknown parameter '" + key + "' (known: " + known + ")");
    }
    if (std::find(given.begin(), given.end(), key) != given.end())
      throw UsageError(flag + ": " + key + " is given twice; give each parameter once");
    given.push_back(key);
    char* e = nullptr;
    const double v = std::strtod(val.c_str(), &e);
    if (val.empty() || *e != '\0' || !std::isfinite(v)) throw UsageError(flag + ": " + key + " needs a number, got '" + val + "'");
    if (f->d) {
      *f->d = v;
    } else {
      if (v != std::floor(v) || std::abs(v) > 1e9) throw UsageError(flag + ": " + key + " needs an integer, got '" + val + "'");
      *f->i = int(v);
    }
  }
}

}  // namespace plies::policy
