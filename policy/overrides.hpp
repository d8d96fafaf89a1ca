// `key=value,...` overrides of a parameter struct, as `plies trials --world`
// and `--policy` take them: each key names one double or int field.
#pragma once

#include <string>
#include <vector>

namespace plies::policy {

struct OverrideField {
  const char* key;
  double* d;  // one of d and i is set
  int* i;
};

// Sets each named field; throws plies::UsageError naming `flag` for an item
// without '=', an unknown key (listing the known ones), a value that is not
// a finite number, or a fraction for an int field. Fields named earlier in
// `text` may already be set when it throws: apply to a copy.
void apply_overrides(const std::string& flag, const std::vector<OverrideField>& fields, const std::string& text);

}  // namespace plies::policy
