#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "src/csv.hpp"
#include "src/error.hpp"
#include "tests/test_util.hpp"

using namespace plies;

// In this process's plies_csv_<pid> folder, which tests/temp_cleanup.cpp
// removes at exit; the file keeps its name, which the messages quote.
static std::string write_tmp(const std::string& name, const std::string& text) {
  const auto d = std::filesystem::temp_directory_path() / ("plies_csv_" + std::to_string(::getpid()));
  std::filesystem::create_directories(d);
  const auto p = d / name;
  std::ofstream(p, std::ios::binary) << text;
  return p.string();
}

TEST(Csv, ParsesCrLfBlankLinesAndNumbers) {
  CsvFile f(write_tmp("plies_csv_ok.csv", "a,b\r\n1.5,-2e3\r\n\r\n +7 , 3\n"));
  ASSERT_EQ(f.rows(), 3u);
  EXPECT_EQ(f.row(0)[1], "b");
  EXPECT_FLOAT_EQ(f.number_f(1, 1), -2000.f);
  EXPECT_EQ(f.line(2), 4u);
  EXPECT_EQ(f.integer(2, 0), 7);
}

TEST(Csv, AByteOrderMarkIsNotPartOfTheFirstCell) {
  CsvFile f(write_tmp("plies_csv_bom.csv", "\xEF\xBB\xBF" "file,label\na.csv,1\n"));
  EXPECT_EQ(f.row(0)[0], "file");
  EXPECT_EQ(f.row(1)[0], "a.csv");
}

TEST(Csv, ErrorsNameFileLineAndColumn) {
  CsvFile f(write_tmp("plies_csv_bad.csv", "x,y\n1,abc\n2,nan\n3\n"));
  try {
    f.number_f(1, 1, "y");
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("plies_csv_bad.csv:2: column 2 (y): 'abc' is not a number"), std::string::npos)
        << e.what();
  }
  try {
    f.number(2, 1);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(":3: column 2: 'nan' is not finite"), std::string::npos) << e.what();
  }
  EXPECT_THROW(f.number(3, 1), Error);
  EXPECT_THROW(CsvFile("/nonexistent/plies.csv"), Error);
}

TEST(Csv, CellsThatNeedQuotesAreQuoted) {
  EXPECT_EQ(csv_cell("2 layers"), "2 layers");
  EXPECT_EQ(csv_cell("a,b"), "\"a,b\"");
  EXPECT_EQ(csv_cell("5\" cloth"), "\"5\"\" cloth\"");
  EXPECT_EQ(csv_cell("two\nlines"), "\"two\nlines\"");
  EXPECT_EQ(csv_cell(""), "");
}

// What csv_cell, Python's csv and pandas write for a name holding a comma, a
// quote or a line break reads back as that name; later rows keep their line
// numbers. A quoted cell left open or followed by text is named by its line.
TEST(Csv, QuotedCellsReadAsRfc4180) {
  const std::vector<std::string> names = {"trial,1.csv", "5\" cloth", "two\nlines", "plain", ""};
  std::string text = "file,label\n";
  for (const auto& name : names) text += csv_cell(name) + ", 1\r\n";
  text += " \"padded\" ,\"\"\n";
  CsvFile f(write_tmp("plies_csv_quoted.csv", text));
  ASSERT_EQ(f.rows(), names.size() + 2);
  for (std::size_t i = 0; i < names.size(); ++i) {
    ASSERT_EQ(f.row(i + 1).size(), 2u) << i;
    EXPECT_EQ(f.row(i + 1)[0], names[i]);
    EXPECT_EQ(f.integer(i + 1, 1), 1);
  }
  EXPECT_EQ(f.line(3), 4u);  // "two\nlines" starts on line 4 and ends on 5
  EXPECT_EQ(f.line(4), 6u);
  EXPECT_EQ(f.row(6)[0], "padded");
  EXPECT_EQ(f.row(6)[1], "");
  EXPECT_EQ(f.line(6), 8u);

  std::string e = test::error_of([] { CsvFile(write_tmp("plies_csv_open.csv", "file,label\na.csv,1\n\"b.csv,2\nc.csv,3\n")); });
  EXPECT_NE(e.find("plies_csv_open.csv:3: a quoted cell is not closed"), std::string::npos) << e;
  e = test::error_of([] { CsvFile(write_tmp("plies_csv_after.csv", "file,label\n\"a\"b.csv,1\n")); });
  EXPECT_NE(e.find("plies_csv_after.csv:2: text after a quoted cell's closing quote"), std::string::npos) << e;
}

// A blank that is the delimiter separates cells; it is not trimmed away.
TEST(Csv, ATabDelimiterIsNotABlank) {
  CsvFile f(write_tmp("plies_csv_tabs.csv", "a\t\tb\n\"q\"\tr\n\t\n"), '\t');
  ASSERT_EQ(f.rows(), 3u);
  EXPECT_EQ(f.row(0).size(), 3u);
  EXPECT_EQ(f.row(0)[1], "");
  EXPECT_EQ(f.row(1)[0], "q");
  EXPECT_EQ(f.row(1)[1], "r");
  EXPECT_EQ(f.row(2).size(), 2u);  // a line of one tab is two empty cells, not a blank line
}

TEST(Csv, IntegersPast64BitsAreNamedNotWrapped) {
  CsvFile f(write_tmp("plies_csv_huge.csv", "label\n1e30\n99999999999999999999\n-9223372036854775808\n2.0\n"));
  for (std::size_t r : {1u, 2u}) {
    const std::string e = test::error_of([&] { f.integer(r, 0, "label"); });
    EXPECT_NE(e.find(":" + std::to_string(r + 1) + ": column 1 (label): "), std::string::npos) << e;
    EXPECT_NE(e.find("is an integer too large for 64 bits"), std::string::npos) << e;
  }
  EXPECT_EQ(f.integer(3, 0), INT64_MIN);
  EXPECT_EQ(f.integer(4, 0), 2);
}

// A number past a float's range is named as such, not as "not a number"; one
// too small to tell from zero reads as zero (both were "not a number").
TEST(Csv, NumbersPastAFloatsRangeAreNamed) {
  CsvFile f(write_tmp("plies_csv_range.csv", "x\n1e39\n-1e300\n1e5000\n1e-320\n-1e-5000\n3.4e38\n1e39x\n"));
  for (std::size_t r : {1u, 2u, 3u}) {
    const std::string e = test::error_of([&] { f.number_f(r, 0, "x"); });
    EXPECT_NE(e.find(":" + std::to_string(r + 1) + ": column 1 (x): "), std::string::npos) << e;
    EXPECT_NE(e.find("is too large for a 32-bit float reading"), std::string::npos) << e;
  }
  EXPECT_EQ(f.number_f(4, 0), 0.0f);
  EXPECT_EQ(f.number_f(5, 0), 0.0f);
  EXPECT_TRUE(std::signbit(f.number_f(5, 0)));
  EXPECT_EQ(f.number_f(6, 0), 3.4e38f);
  EXPECT_NE(test::error_of([&] { f.number_f(7, 0, "x"); }).find("'1e39x' is not a number"), std::string::npos);
  // Doubles (timestamps) the same at their own range.
  EXPECT_EQ(f.number(2, 0), -1e300);
  EXPECT_NE(test::error_of([&] { f.number(3, 0, "x"); }).find("is too large for a 64-bit float"), std::string::npos);
  EXPECT_EQ(f.number(4, 0), 1e-320);
}

// A ';'-separated file (a European spreadsheet's CSV) reads as one column a
// line: the message says what it likely is.
TEST(Csv, ASemicolonFileIsNamedAsSuch) {
  CsvFile f(write_tmp("plies_csv_semicolon.csv", "x;y\n1.5;2\n"));
  const std::string e = test::error_of([&] { f.number_f(1, 0, "x;y"); });
  EXPECT_NE(e.find("plies_csv_semicolon.csv:2: column 1 (x;y): '1.5;2' is not a number (a ';'-separated file? plies "
                   "reads comma-separated CSV)"),
            std::string::npos)
      << e;
}
