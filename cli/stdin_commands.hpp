// Commands on stdin, read without blocking: the live loops (`plies run
// --port`, `plies record`) take "start", "end", "quit"... from a person at the
// terminal or a controller on a pipe, between readings.
#pragma once

#include <poll.h>
#include <unistd.h>

#include <string>

namespace plies::cli {

class Commands {
 public:
  Commands() { interactive_ = ::isatty(0); }
  // The next complete line, if one is there.
  bool next(std::string& line) {
    for (;;) {
      const auto nl = buf_.find('\n');
      if (nl != std::string::npos) {
        line = buf_.substr(0, nl);
        buf_.erase(0, nl + 1);
        while (!line.empty() && (line.back() == '\r' || line.back() == ' ')) line.pop_back();
        return true;
      }
      if (eof_) return false;
      pollfd p{0, POLLIN, 0};
      if (::poll(&p, 1, 0) <= 0) return false;
      char b[256];
      const ssize_t n = ::read(0, b, sizeof b);
      if (n <= 0) {
        eof_ = true;  // no controller: the loop runs until --duration or Ctrl-C
        return false;
      }
      buf_.append(b, std::size_t(n));
    }
  }
  bool interactive() const { return interactive_; }

 private:
  std::string buf_;
  bool eof_ = false, interactive_ = false;
};

}  // namespace plies::cli
