// A number as a message shows it: %g, as a user would type it (1e-3, 1e+30,
// nan, inf). std::to_string printed 1e308 as 309 digits and 1e-3 as
// 0.001000; JSON's dump printed NaN as null.
#pragma once

#include <cstdio>
#include <string>

namespace plies {

inline std::string number_text(double v) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%g", v);
  return buf;
}

}  // namespace plies
