// CSV input with errors that name file, line and column. The whole file is
// read at once and split in place; numbers parse with std::from_chars (no
// locale, no allocation per cell).
#pragma once

#include <string>
#include <string_view>
#include <vector>

namespace plies {

class CsvFile {
 public:
  // Reads `path`; throws plies::Error if it cannot be read or a quoted cell
  // is malformed. Blank lines are skipped; CR LF and LF line ends are
  // accepted; `delim` separates cells; blanks around a cell are not part of
  // it. A cell in double quotes is RFC 4180's (what csv_cell, Python's csv
  // and pandas write): delimiters and line breaks inside are text, "" is one
  // quote. A quote inside an unquoted cell is taken literally.
  explicit CsvFile(std::string path, char delim = ',');

  const std::string& path() const { return path_; }
  std::size_t rows() const { return rows_.size(); }
  // Cells of row r (0-based) and that row's 1-based line number in the file.
  const std::vector<std::string_view>& row(std::size_t r) const { return rows_[r]; }
  std::size_t line(std::size_t r) const { return lines_[r]; }

  // Parses cell (r, c) as a finite float/double/integer, or throws
  // "<path>:<line>: column <c+1> (<name>): '<cell>' is not a number".
  float number_f(std::size_t r, std::size_t c, std::string_view column_name = {}) const;
  double number(std::size_t r, std::size_t c, std::string_view column_name = {}) const;
  long long integer(std::size_t r, std::size_t c, std::string_view column_name = {}) const;

  // "<path>:<line>: " prefix for messages about row r.
  std::string where(std::size_t r) const;

 private:
  [[noreturn]] void bad_cell(std::size_t r, std::size_t c, std::string_view column_name, const char* what) const;
  std::string path_;
  std::string text_;
  std::vector<std::vector<std::string_view>> rows_;
  std::vector<std::size_t> lines_;
};

// `text` as one cell of a CSV that plies writes: as it is, or, when it holds
// a comma, a quote or a line break (a class name from `record --label`),
// quoted with its quotes doubled (RFC 4180, as Python's csv and pandas read).
std::string csv_cell(std::string_view text);

}  // namespace plies
