#include "src/csv.hpp"

#include <charconv>
#include <cmath>
#include <fstream>
#include <sstream>

#include "src/error.hpp"

namespace plies {

CsvFile::CsvFile(std::string path, char delim) : path_(std::move(path)) {
  std::ifstream in(path_, std::ios::binary);
  if (!in) throw Error(path_ + ": cannot open file");
  std::ostringstream ss;
  ss << in.rdbuf();
  text_ = ss.str();
  std::string_view all(text_);
  // A UTF-8 byte-order mark (spreadsheets write one) is not part of the first cell.
  if (all.substr(0, 3) == "\xEF\xBB\xBF") all.remove_prefix(3);
  std::size_t line_no = 0, pos = 0;
  while (pos < all.size()) {
    std::size_t end = all.find('\n', pos);
    if (end == std::string_view::npos) end = all.size();
    std::string_view ln = all.substr(pos, end - pos);
    pos = end + 1;
    ++line_no;
    if (!ln.empty() && ln.back() == '\r') ln.remove_suffix(1);
    if (ln.find_first_not_of(" \t") == std::string_view::npos) continue;
    std::vector<std::string_view> cells;
    std::size_t p = 0;
    while (true) {
      std::size_t q = ln.find(delim, p);
      std::string_view cell = ln.substr(p, q == std::string_view::npos ? std::string_view::npos : q - p);
      while (!cell.empty() && (cell.front() == ' ' || cell.front() == '\t')) cell.remove_prefix(1);
      while (!cell.empty() && (cell.back() == ' ' || cell.back() == '\t')) cell.remove_suffix(1);
      if (cell.size() >= 2 && cell.front() == '"' && cell.back() == '"') cell = cell.substr(1, cell.size() - 2);
      cells.push_back(cell);
      if (q == std::string_view::npos) break;
      p = q + 1;
    }
    rows_.push_back(std::move(cells));
    lines_.push_back(line_no);
  }
}

std::string CsvFile::where(std::size_t r) const { return path_ + ":" + std::to_string(lines_[r]) + ": "; }

void CsvFile::bad_cell(std::size_t r, std::size_t c, std::string_view column_name, const char* what) const {
  std::string col = "column " + std::to_string(c + 1);
  if (!column_name.empty()) col += " (" + std::string(column_name) + ")";
  if (c >= rows_[r].size())
    throw Error(where(r) + col + " is missing: the row has " + std::to_string(rows_[r].size()) + " cells");
  throw Error(where(r) + col + ": '" + std::string(rows_[r][c]) + "' " + what);
}

template <class T>
static bool parse_number(std::string_view s, T& out) {
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto res = std::from_chars(s.data(), s.data() + s.size(), out);
  return res.ec == std::errc() && res.ptr == s.data() + s.size();
}

// A well-formed number past T's range: too large is refused as such (not as
// "not a number"); too small to tell from zero (1e-320 in a float) reads as
// zero. Returns false if `s` is no number or too large (then `too_large`).
template <class T>
static bool parse_real(std::string_view s, T& out, bool& too_large) {
  too_large = false;
  if (!s.empty() && s.front() == '+') s.remove_prefix(1);
  const auto res = std::from_chars(s.data(), s.data() + s.size(), out);
  if (res.ptr != s.data() + s.size()) return false;
  if (res.ec == std::errc()) return true;
  if (res.ec != std::errc::result_out_of_range) return false;
  long double wide;  // the same text at a wider range tells overflow from underflow
  const auto w = std::from_chars(s.data(), s.data() + s.size(), wide);
  const bool tiny = w.ec == std::errc() ? std::fabs(wide) < 1
                                        : s.find("e-") != s.npos || s.find("E-") != s.npos;  // 1e-5000
  if (!tiny) {
    too_large = true;
    return false;
  }
  out = s.front() == '-' ? -T(0) : T(0);
  return true;
}

float CsvFile::number_f(std::size_t r, std::size_t c, std::string_view column_name) const {
  if (c >= rows_[r].size()) bad_cell(r, c, column_name, "");
  float v;
  bool too_large;
  if (!parse_real(rows_[r][c], v, too_large))
    bad_cell(r, c, column_name, too_large ? "is too large for a 32-bit float reading (at most 3.4e38 in magnitude)"
                                          : "is not a number");
  if (!std::isfinite(v)) bad_cell(r, c, column_name, "is not finite (NaN or Inf)");
  return v;
}

double CsvFile::number(std::size_t r, std::size_t c, std::string_view column_name) const {
  if (c >= rows_[r].size()) bad_cell(r, c, column_name, "");
  double v;
  bool too_large;
  if (!parse_real(rows_[r][c], v, too_large))
    bad_cell(r, c, column_name, too_large ? "is too large for a 64-bit float (at most 1.8e308 in magnitude)"
                                          : "is not a number");
  if (!std::isfinite(v)) bad_cell(r, c, column_name, "is not finite (NaN or Inf)");
  return v;
}

long long CsvFile::integer(std::size_t r, std::size_t c, std::string_view column_name) const {
  if (c >= rows_[r].size()) bad_cell(r, c, column_name, "");
  long long v;
  if (parse_number(rows_[r][c], v)) return v;
  double d;  // "2.0" is an integer too
  if (!parse_number(rows_[r][c], d) || !std::isfinite(d) || d != std::floor(d))
    bad_cell(r, c, column_name, "is not an integer");
  // 2^63: the cast of anything at or past it is undefined (it printed as -2^63).
  if (!(d >= -9223372036854775808.0 && d < 9223372036854775808.0))
    bad_cell(r, c, column_name, "is an integer too large for 64 bits");
  return (long long)d;
}

std::string csv_cell(std::string_view text) {
  if (text.find_first_of(",\"\r\n") == std::string_view::npos) return std::string(text);
  std::string q = "\"";
  for (char c : text) {
    if (c == '"') q += '"';
    q += c;
  }
  return q + '"';
}

}  // namespace plies
