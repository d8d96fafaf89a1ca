// A ReSkin board on a pseudo-terminal: writes a dataset's readings as the
// firmware's byte stream at the board's rate, with faults on request, so the
// reader, `plies record` and `plies run --port` can be tested without the
// board. The readings come from a dataset ([N, 3 * chips] fluxes in uT); the
// temperatures, which datasets do not keep, are made up: a slow course
// around temperature_c, one offset per chip (deterministic by seed).
//
// The pty's slave path is published as a symlink (`link`), like udev's
// /dev/serial/by-id/...: a disconnect closes the pty and makes a new one
// behind the same link, as replugging the board does. The emulator starts
// writing only once a reader has the port open (so the reader's flush of
// stale bytes loses nothing it counted as sent), and pauses while none has.
//
// Every fault is counted, and with log_sent every packet sent whole is kept,
// so a test can check a reader packet for packet.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "sensor/packet_parser.hpp"
#include "src/rng.hpp"

namespace plies::sensor {

// Faults per second of streaming (each packet draws against rate / packet
// rate), and disconnects at given times.
struct EmulatorFaults {
  double garbage = 0;  // a burst of 1..garbage_max random bytes before a packet
  double split = 0;    // a packet written in 2..4 pieces, up to 1 ms apart
  double merge = 0;    // 2..4 packets written at once (the first ones late)
  double crlf = 0;     // a packet with CR LF bytes inside one of its floats
  double stall = 0;    // the board stops for stall_s, then sends the backlog at once
  std::vector<double> disconnects;  // seconds after the start: cut a packet, unplug for disconnect_s, replug
  int garbage_max = 64;
  double stall_s = 0.1, disconnect_s = 0.5;
  // Parses "garbage=2,split=5,merge=5,crlf=5,stall=0.5,disconnect=20;40" (rates per second,
  // disconnect times in seconds separated by ';'), or "all" for one of each
  // kind every few seconds. Throws UsageError naming the bad item.
  static EmulatorFaults parse(const std::string& text);
};

struct EmulatorOptions {
  StreamFormat format;
  double rate_hz = 400;
  double duration_s = 0;  // 0: one pass over the readings
  bool loop = false;      // wrap around the readings until duration_s or stop
  uint64_t seed = 1;
  EmulatorFaults faults;
  std::string link;       // symlink to the current pty (required)
  bool log_sent = false;  // keep every packet sent whole (tests)
  double temperature_c = 30;
  double wait_reader_s = 1e9;  // give up when no reader opens the port for this long
};

struct EmulatorCounters {
  uint64_t packets = 0;         // packets sent whole
  uint64_t bytes = 0;           // every byte written
  uint64_t garbage_bursts = 0, garbage_bytes = 0;
  uint64_t splits = 0, merges = 0, crlf = 0, stalls = 0;
  uint64_t disconnects = 0;
  uint64_t cut_bytes = 0;       // bytes of the packets cut by a disconnect
};

class BoardEmulator {
 public:
  // `readings` is [n, 3 * chips], row-major. Creates the first pty and the
  // link. Throws plies::Error (no pty, link not writable) or UsageError.
  BoardEmulator(const float* readings, std::size_t n, EmulatorOptions options);
  ~BoardEmulator();  // closes the pty and removes the link
  BoardEmulator(const BoardEmulator&) = delete;
  BoardEmulator& operator=(const BoardEmulator&) = delete;

  // Streams until done, or *stop becomes true (checked at least every 50 ms).
  // Returns false when no reader had the port open within wait_reader_s (at
  // the start, or after a reader closed it) or when stopped.
  bool run(const std::atomic<bool>* stop = nullptr);
  // Streams readings first, first + 1, ... (count of them, wrapping), with
  // the faults; successive calls continue the fault and disconnect schedule
  // (a test sends one episode per call). False as run().
  bool send(std::size_t first, uint64_t count, const std::atomic<bool>* stop = nullptr);

  // Link events ("a reader opened the port", "unplugged", ...), one line each.
  void set_on_status(std::function<void(const std::string&)> f) { on_status_ = std::move(f); }
  const std::string& link() const { return options_.link; }
  const std::string& device() const { return device_; }  // the current /dev/pts/N
  const EmulatorCounters& counters() const { return counters_; }
  const std::vector<Packet>& sent() const { return sent_; }
  // CLOCK_MONOTONIC seconds when the write holding each sent packet's last byte returned.
  const std::vector<double>& sent_times() const { return sent_times_; }
  // The bytes of one packet of reading i as the firmware sends them (tests).
  std::size_t encode(std::size_t i, uint8_t* out);

 private:
  void open_pty();
  void close_pty();  // removes our link first: an unplugged board has no path
  bool wait_reader(const std::atomic<bool>* stop);
  void drain();
  bool write_all(const uint8_t* p, std::size_t n, const std::atomic<bool>* stop);
  void make_packet(std::size_t i, double t);
  void log(const std::vector<Packet>& batch);

  std::vector<float> readings_;
  std::size_t n_ = 0;
  EmulatorOptions options_;
  EmulatorCounters counters_;
  std::vector<Packet> sent_;
  std::vector<double> sent_times_;
  Rng rng_{0};
  bool reader_seen_ = false;
  bool gave_up_ = false;  // no reader within wait_reader_s: run() returns false, nothing more is sent
  std::size_t next_disconnect_ = 0;
  double streamed_s_ = 0;
  std::vector<float> chip_offset_;
  Packet packet_;
  int master_ = -1;
  std::string device_;
  std::function<void(const std::string&)> on_status_ = [](const std::string&) {};
};

}  // namespace plies::sensor
