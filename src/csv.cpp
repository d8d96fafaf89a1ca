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
  // A UTF-8 byte-order mark (spreadsheets write one) is not part of the first cell.
  std::size_t pos = text_.compare(0, 3, "\xEF\xBB\xBF") == 0 ? 3 : 0;
  const std::size_t n = text_.size();
  char* const buf = text_.data();
  std::size_t line_no = 1;
  // Blanks around a cell are not part of it, unless the blank is the delimiter.
  const auto blank = [delim](char c) { return (c == ' ' || c == '\t') && c != delim; };
  while (pos < n) {
    // A line of nothing but blanks is no row.
    std::size_t p = pos;
    while (p < n && (blank(buf[p]) || buf[p] == '\r')) ++p;
    if (p == n || buf[p] == '\n') {
      pos = p + 1;
      ++line_no;
      continue;
    }
    const std::size_t row_line = line_no;
    std::vector<std::string_view> cells;
    while (true) {  // one cell per pass; `pos` is at its first character
      while (pos < n && blank(buf[pos])) ++pos;
      std::string_view cell;
      if (pos < n && buf[pos] == '"') {
        // RFC 4180: delimiters and line breaks inside quotes are text, "" is
        // one quote. Unescaped in place: the cell never grows.
        const std::size_t open_line = line_no;
        std::size_t out = pos, in = pos + 1;
        while (true) {
          if (in == n)
            throw Error(path_ + ":" + std::to_string(open_line) + ": a quoted cell is not closed (a '\"' without its pair)");
          if (buf[in] == '"') {
            if (in + 1 < n && buf[in + 1] == '"') {
              buf[out++] = '"';
              in += 2;
              continue;
            }
            ++in;
            break;
          }
          if (buf[in] == '\n') ++line_no;
          buf[out++] = buf[in++];
        }
        cell = std::string_view(buf + pos, out - pos);
        pos = in;
        while (pos < n && (blank(buf[pos]) || buf[pos] == '\r')) ++pos;
        if (pos < n && buf[pos] != delim && buf[pos] != '\n')
          throw Error(path_ + ":" + std::to_string(line_no) + ": text after a quoted cell's closing quote (a '\"' inside a " +
                      "quoted cell is written '\"\"')");
      } else {
        const std::size_t b = pos;
        while (pos < n && buf[pos] != delim && buf[pos] != '\n') ++pos;
        cell = std::string_view(buf + b, pos - b);
        while (!cell.empty() && (blank(cell.back()) || cell.back() == '\r')) cell.remove_suffix(1);
      }
      cells.push_back(cell);
      if (pos < n && buf[pos] == delim) {
        ++pos;
        continue;
      }
      if (pos < n) ++pos, ++line_no;  // the row's '\n'
      break;
    }
    rows_.push_back(std::move(cells));
    lines_.push_back(row_line);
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

namespace {

// "is not a number", with the likely cause when the cell shows one: a file
// separated by ';' (or tabs) reads as one column per line.
const char* not_a_number(std::string_view cell) {
  if (cell.find(';') != cell.npos) return "is not a number (a ';'-separated file? plies reads comma-separated CSV)";
  if (cell.find('\t') != cell.npos) return "is not a number (a tab-separated file? plies reads comma-separated CSV)";
  return "is not a number";
}

}  // namespace

float CsvFile::number_f(std::size_t r, std::size_t c, std::string_view column_name) const {
  if (c >= rows_[r].size()) bad_cell(r, c, column_name, "");
  float v;
  bool too_large;
  if (!parse_real(rows_[r][c], v, too_large))
    bad_cell(r, c, column_name, too_large ? "is too large for a 32-bit float reading (at most 3.4e38 in magnitude)"
                                          : not_a_number(rows_[r][c]));
  if (!std::isfinite(v)) bad_cell(r, c, column_name, "is not finite (NaN or Inf)");
  return v;
}

double CsvFile::number(std::size_t r, std::size_t c, std::string_view column_name) const {
  if (c >= rows_[r].size()) bad_cell(r, c, column_name, "");
  double v;
  bool too_large;
  if (!parse_real(rows_[r][c], v, too_large))
    bad_cell(r, c, column_name, too_large ? "is too large for a 64-bit float (at most 1.8e308 in magnitude)"
                                          : not_a_number(rows_[r][c]));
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
