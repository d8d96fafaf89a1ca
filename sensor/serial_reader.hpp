// The ReSkin board's serial port: open, read, resynchronise, reconnect.
//
//   plies::sensor::SerialReader r("/dev/ttyACM0", {Variant::Binary, 5});
//   plies::sensor::Sample s;
//   while (running)
//     if (r.next(s, 10)) { s.packet.field(reading); engine.push(reading, 15, p); }
//
// Opening uses termios directly (raw mode, 115200 baud, non-blocking): the
// port is a USB CDC device or a pseudo-terminal, and termios is all either
// needs; libserialport adds port enumeration and Windows support, neither of
// which plies uses, for one more dependency.
//
// Bound: next(s, timeout_ms) returns within timeout_ms plus one read(2) and,
// while the board is gone, one open(2) of a non-blocking tty (microseconds):
// it never waits on the board. Every sample is time-stamped with
// CLOCK_MONOTONIC right after the read(2) that completed it.
//
// When the board goes away (unplugged: hangup, EIO, ENXIO) the reader drops
// the unfinished packet, closes the port, tells on_status, and tries to open
// the same path again every reconnect_ms (a udev symlink such as
// /dev/serial/by-id/... or the emulator's link follows the board).
#pragma once

#include <cstdint>
#include <functional>
#include <string>

#include "sensor/packet_parser.hpp"

namespace plies::sensor {

struct Sample {
  double time_s = 0;  // CLOCK_MONOTONIC seconds at arrival
  uint64_t seq = 0;   // 0, 1, 2, ... over the reader's life (across reconnects)
  Packet packet;
};

struct ReaderCounters {
  ParserCounters parser;
  uint64_t reads = 0;        // read(2) calls that returned bytes
  uint64_t disconnects = 0;  // times the board went away
  uint64_t reconnects = 0;   // times it came back
};

struct ReaderOptions {
  int reconnect_ms = 200;
  Plausibility limits;
  // When nothing parses for this many bytes, the stream is diagnosed (other
  // variant? other chip count?) and next() throws the one-line diagnosis.
  uint64_t give_up_bytes = 16384;
};

// Monotonic clock in seconds (the time base of Sample::time_s).
double monotonic_s();

class SerialReader {
 public:
  // Opens `path` now. Throws plies::Error naming it when it does not exist,
  // is not a terminal, or cannot be opened; later losses only reconnect.
  SerialReader(std::string path, StreamFormat format, ReaderOptions options = {});
  ~SerialReader();
  SerialReader(const SerialReader&) = delete;
  SerialReader& operator=(const SerialReader&) = delete;

  // The next packet, waiting at most timeout_ms (0 = only what is already
  // there). False on timeout. Throws plies::Error with a diagnosis when
  // options.give_up_bytes arrive without one packet (wrong variant or chip
  // count).
  bool next(Sample& out, int timeout_ms);

  bool connected() const { return fd_ >= 0; }
  const std::string& path() const { return path_; }
  const StreamFormat& format() const { return parser_.format(); }
  ReaderCounters counters() const;
  // Link events ("the board is gone", "reconnected"): one line each. The
  // default prints "plies: PATH: ..." to stderr.
  void set_on_status(std::function<void(const std::string&)> f) { on_status_ = std::move(f); }
  // Why nothing parses, as one line ("" when nothing is wrong).
  std::string diagnosis() const;

 private:
  bool try_open(std::string* why);
  void lost(const char* why);
  bool pop(Sample& out);

  std::string path_;
  ReaderOptions options_;
  PacketParser parser_;
  int fd_ = -1;
  ReaderCounters counters_;
  double lost_at_ = 0, next_try_ = 0;
  uint64_t seq_ = 0;
  // Packets parsed but not yet returned (one read(2) can complete ~50).
  static constexpr std::size_t kQueue = 256;
  Sample queue_[kQueue];
  std::size_t head_ = 0, tail_ = 0;
  std::function<void(const std::string&)> on_status_;
};

}  // namespace plies::sensor
