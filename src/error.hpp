// Errors that reach the user. Every input is checked where it enters (files,
// CSV cells, serial bytes, CLI arguments); a failure throws one of these with
// a one-line message naming the file, line or argument and what was expected.
// The CLI maps them to exit codes: Error -> 1 (runtime), UsageError -> 2.
#pragma once

#include <stdexcept>
#include <string>

namespace plies {

// A runtime failure: bad file, bad data, I/O error. Exit code 1.
class Error : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

// The user asked for something that cannot be: unknown option, bad value. Exit code 2.
class UsageError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

}  // namespace plies
