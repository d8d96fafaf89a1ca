#include "sensor/serial_reader.hpp"

#include <fcntl.h>
#include <poll.h>
#include <sys/stat.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cstdio>
#include <cstring>

#include "src/error.hpp"

namespace plies::sensor {

double monotonic_s() {
  timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return double(ts.tv_sec) + 1e-9 * double(ts.tv_nsec);
}

SerialReader::SerialReader(std::string path, StreamFormat format, ReaderOptions options)
    : path_(std::move(path)), options_(options), parser_(format, options.limits) {
  on_status_ = [p = path_](const std::string& s) { std::fprintf(stderr, "plies: %s: %s\n", p.c_str(), s.c_str()); };
  struct stat st;
  if (::stat(path_.c_str(), &st) != 0)
    throw Error(path_ + ": no such serial port (" + std::strerror(errno) + ")");
  if (!S_ISCHR(st.st_mode)) throw Error(path_ + ": not a serial port (a character device such as /dev/ttyACM0 was expected)");
  std::string why;
  if (!try_open(&why)) throw Error(path_ + ": " + why);
}

SerialReader::~SerialReader() {
  if (fd_ >= 0) ::close(fd_);
}

bool SerialReader::try_open(std::string* why) {
  // O_NONBLOCK: open(2) of a tty can otherwise wait for carrier detect.
  const int fd = ::open(path_.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    *why = std::string("cannot open: ") + std::strerror(errno);
    return false;
  }
  termios t;
  if (!::isatty(fd) || ::tcgetattr(fd, &t) != 0) {
    ::close(fd);
    *why = "not a terminal (a serial port or pseudo-terminal was expected)";
    return false;
  }
  // Raw bytes: no CR/LF translation, no echo, no line buffering.
  ::cfmakeraw(&t);
  ::cfsetispeed(&t, B115200);
  ::cfsetospeed(&t, B115200);
  t.c_cflag |= CLOCAL | CREAD;
  t.c_cc[VMIN] = 0;
  t.c_cc[VTIME] = 0;
  if (::tcsetattr(fd, TCSANOW, &t) != 0) {
    *why = std::string("cannot set raw mode: ") + std::strerror(errno);
    ::close(fd);
    return false;
  }
  // Bytes queued before we opened are stale: their arrival time is unknown.
  ::tcflush(fd, TCIFLUSH);
  fd_ = fd;
  return true;
}

void SerialReader::lost(const char* why) {
  ::close(fd_);
  fd_ = -1;
  parser_.reset();
  ++counters_.disconnects;
  lost_at_ = monotonic_s();
  next_try_ = lost_at_ + 1e-3 * options_.reconnect_ms;
  on_status_(std::string("the board is gone (") + why + "); reconnecting every " +
             std::to_string(options_.reconnect_ms) + " ms");
}

bool SerialReader::pop(Sample& out) {
  if (head_ == tail_) return false;
  out = queue_[head_];
  head_ = (head_ + 1) % kQueue;
  return true;
}

bool SerialReader::next(Sample& out, int timeout_ms) {
  if (pop(out)) return true;
  const double deadline = monotonic_s() + 1e-3 * (timeout_ms > 0 ? timeout_ms : 0);
  uint8_t buf[4096];  // at most 227 packets of the smallest board (1 chip, 18 bytes): the queue holds them
  for (;;) {
    const double now = monotonic_s();
    if (fd_ < 0) {
      if (now >= next_try_) {
        std::string why;
        if (try_open(&why)) {
          ++counters_.reconnects;
          char msg[96];
          std::snprintf(msg, sizeof msg, "reconnected after %.2f s", now - lost_at_);
          on_status_(msg);
          continue;
        }
        next_try_ = now + 1e-3 * options_.reconnect_ms;
      }
      const double wake = next_try_ < deadline ? next_try_ : deadline;
      if (now >= deadline) return false;
      const double dt = wake - now;
      timespec ts{time_t(dt), long((dt - double(time_t(dt))) * 1e9)};
      ::nanosleep(&ts, nullptr);
      continue;
    }
    pollfd pfd{fd_, POLLIN, 0};
    const int wait_ms = now >= deadline ? 0 : int((deadline - now) * 1e3 + 0.999);
    const int r = ::poll(&pfd, 1, wait_ms);
    if (r < 0) {
      if (errno == EINTR) return false;  // a signal: let the caller look at its stop flag
      lost(std::strerror(errno));
      continue;
    }
    if (r == 0) return false;  // timeout
    if (pfd.revents & POLLNVAL) {
      lost("invalid descriptor");
      continue;
    }
    const ssize_t n = ::read(fd_, buf, sizeof buf);
    if (n > 0) {
      const double t = monotonic_s();
      ++counters_.reads;
      parser_.feed(buf, std::size_t(n), t, [&](const Packet& p) {
        Sample& s = queue_[tail_];
        s.time_s = t;
        s.seq = seq_++;
        s.packet = p;
        tail_ = (tail_ + 1) % kQueue;
      });
      if (parser_.dropped_since_packet() >= options_.give_up_bytes) {
        const std::string d = diagnosis();
        throw Error(path_ + ": " + (d.empty() ? "no valid packet in the last " + std::to_string(parser_.dropped_since_packet()) + " bytes" : d));
      }
      if (pop(out)) return true;
      continue;
    }
    if (n < 0 && (errno == EAGAIN || errno == EINTR)) continue;
    // n == 0 after POLLIN, POLLHUP, EIO or ENXIO: the other end is gone.
    lost(n == 0 ? "hangup" : std::strerror(errno));
  }
}

ReaderCounters SerialReader::counters() const {
  ReaderCounters c = counters_;
  c.parser = parser_.counters();
  return c;
}

std::string SerialReader::diagnosis() const {
  const StreamDiagnosis d = parser_.diagnose();
  const StreamFormat& f = parser_.format();
  const std::string expected = std::string("expected the ") + variant_name(f.variant) + " variant with " +
                               std::to_string(f.chips) + " chips";
  if (f.variant == Variant::Binary && d.looks_ascii)
    return "the board sends text lines (the ASCII variant), " + expected + "; pass --variant ascii";
  if (f.variant == Variant::Ascii && !d.looks_ascii)
    return "the board sends binary bytes (the binary variant), " + expected + "; pass --variant binary";
  if (f.variant == Variant::Binary && d.binary_chips > 0 && d.binary_chips != f.chips)
    return "packets are " + std::to_string(16 * d.binary_chips + 2) + " bytes, a board of " +
           std::to_string(d.binary_chips) + " chips, " + expected + " (" + std::to_string(f.packet_bytes()) +
           "-byte packets); pass --chips " + std::to_string(d.binary_chips) +
           " (plies run also needs a model of " + std::to_string(3 * d.binary_chips) + " channels)";
  if (f.variant == Variant::Ascii && d.ascii_fields > 0 && d.ascii_fields % 4 == 0 && d.ascii_fields / 4 != f.chips)
    return "lines carry " + std::to_string(d.ascii_fields) + " numbers, a board of " + std::to_string(d.ascii_fields / 4) +
           " chips, " + expected + "; pass --chips " + std::to_string(d.ascii_fields / 4) +
           " (plies run also needs a model of " + std::to_string(3 * (d.ascii_fields / 4)) + " channels)";
  if (parser_.dropped_since_packet() > 0 && parser_.counters().implausible > 0)
    return "packets are framed but implausible (temperatures outside -40..125 C or fluxes out of range), " + expected;
  return "";
}

}  // namespace plies::sensor
