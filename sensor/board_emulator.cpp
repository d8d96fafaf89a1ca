#include "sensor/board_emulator.hpp"

#include <fcntl.h>
#include <sys/stat.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <stdlib.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <sstream>

#include "sensor/serial_reader.hpp"
#include "src/error.hpp"
#include "src/rng.hpp"

namespace plies::sensor {

namespace {

void sleep_until(double t) {
  timespec ts{time_t(t), long((t - std::floor(t)) * 1e9)};
  while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
  }
}

void store_le_float(float f, uint8_t* b) {
  uint32_t u;
  std::memcpy(&u, &f, sizeof u);
  for (int i = 0; i < 4; ++i) b[i] = uint8_t(u >> (8 * i));
}

double number(const std::string& item, const std::string& v) {
  char* end = nullptr;
  const double x = std::strtod(v.c_str(), &end);
  if (v.empty() || *end != '\0' || !std::isfinite(x) || x < 0)
    throw UsageError("--faults: '" + item + "': expected a number >= 0");
  return x;
}

}  // namespace

EmulatorFaults EmulatorFaults::parse(const std::string& text) {
  EmulatorFaults f;
  if (text.empty() || text == "none") return f;
  if (text == "all") {
    f.garbage = f.split = f.merge = f.crlf = 0.5;
    f.stall = 0.1;
    return f;
  }
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto eq = item.find('=');
    if (eq == std::string::npos)
      throw UsageError("--faults: '" + item + "': expected KIND=VALUE (garbage, split, merge, crlf, stall, disconnect, "
                       "garbage-max, stall-s, disconnect-s)");
    const std::string k = item.substr(0, eq), v = item.substr(eq + 1);
    if (k == "garbage") f.garbage = number(item, v);
    else if (k == "split") f.split = number(item, v);
    else if (k == "merge") f.merge = number(item, v);
    else if (k == "crlf") f.crlf = number(item, v);
    else if (k == "stall") f.stall = number(item, v);
    else if (k == "stall-s") f.stall_s = number(item, v);
    else if (k == "disconnect-s") f.disconnect_s = number(item, v);
    else if (k == "garbage-max") {
      f.garbage_max = int(number(item, v));
      if (f.garbage_max < 1) throw UsageError("--faults: '" + item + "': expected at least 1 byte");
    } else if (k == "disconnect") {
      std::stringstream ts(v);
      std::string t;
      while (std::getline(ts, t, ';')) f.disconnects.push_back(number(item, t));
    } else {
      throw UsageError("--faults: unknown fault '" + k + "' (garbage, split, merge, crlf, stall, disconnect, "
                       "garbage-max, stall-s, disconnect-s)");
    }
  }
  return f;
}

BoardEmulator::BoardEmulator(const float* readings, std::size_t n, EmulatorOptions options)
    : readings_(readings, readings + n * options.format.channels()), n_(n), options_(std::move(options)) {
  if (n_ == 0) throw UsageError("emulator: no readings to send");
  if (options_.format.chips < 1 || options_.format.chips > kMaxChips)
    throw UsageError("--chips: must be in [1, " + std::to_string(kMaxChips) + "]");
  if (!(options_.rate_hz > 0 && options_.rate_hz <= 100000)) throw UsageError("--rate: must be in (0, 100000] Hz");
  if (options_.link.empty()) throw UsageError("emulator: a link path is required");
  // The link replaces only a link (a previous emulator's): never a user's file.
  for (const std::string& path : {options_.link, options_.link + ".tmp"}) {
    struct stat st;
    if (::lstat(path.c_str(), &st) == 0 && !S_ISLNK(st.st_mode))
      throw UsageError("--link " + path + " exists and is not a symlink (" +
                       (S_ISDIR(st.st_mode) ? "a directory" : "a file") +
                       "); the emulator makes a symlink to its pseudo-terminal there: choose another path");
  }
  for (float x : readings_)
    if (!std::isfinite(x)) throw Error("emulator: the readings hold a NaN or an infinity; the board sends neither");
  Rng rng(derive_seed(options_.seed, 0x7e3));
  for (int c = 0; c < options_.format.chips; ++c) chip_offset_.push_back(float(rng.uniform(-1.5, 1.5)));
  packet_.chips = options_.format.chips;
  rng_ = Rng(derive_seed(options_.seed, 0xfa17));
  open_pty();
}

BoardEmulator::~BoardEmulator() { close_pty(); }

void BoardEmulator::open_pty() {
  const int m = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
  if (m < 0 || ::grantpt(m) != 0 || ::unlockpt(m) != 0) {
    if (m >= 0) ::close(m);
    throw Error(std::string("emulator: cannot create a pseudo-terminal: ") + std::strerror(errno));
  }
  const char* name = ::ptsname(m);
  // Raw mode on the slave now: the line discipline must never turn CR into
  // LF or echo bytes back, even before the reader has set its own mode.
  const int s = name ? ::open(name, O_RDWR | O_NOCTTY | O_CLOEXEC) : -1;
  termios t;
  if (s < 0 || ::tcgetattr(s, &t) != 0) {
    ::close(m);
    if (s >= 0) ::close(s);
    throw Error(std::string("emulator: cannot open the pseudo-terminal's slave: ") + std::strerror(errno));
  }
  ::cfmakeraw(&t);
  ::tcsetattr(s, TCSANOW, &t);
  ::close(s);  // the master now reports POLLHUP until a reader opens the slave
  ::fcntl(m, F_SETFL, ::fcntl(m, F_GETFL) | O_NONBLOCK);
  master_ = m;
  device_ = name;
  const std::string tmp = options_.link + ".tmp";
  ::unlink(tmp.c_str());
  if (::symlink(device_.c_str(), tmp.c_str()) != 0 || ::rename(tmp.c_str(), options_.link.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    close_pty();
    throw Error(options_.link + ": cannot create the link to " + device_ + ": " + why);
  }
}

void BoardEmulator::close_pty() {
  if (master_ < 0) return;
  // The link goes first, as a USB port's node does: Linux gives a freed
  // /dev/pts number to the next process that opens a terminal, and a reader
  // retrying a link to it would "reconnect" to that stranger. Only our own
  // link: another emulator may have taken the path since.
  char to[4096];
  const ssize_t n = ::readlink(options_.link.c_str(), to, sizeof to - 1);
  if (n > 0 && std::string(to, std::size_t(n)) == device_) ::unlink(options_.link.c_str());
  ::close(master_);
  master_ = -1;
}

bool BoardEmulator::wait_reader(const std::atomic<bool>* stop) {
  const double give_up = monotonic_s() + options_.wait_reader_s;
  while (!(stop && *stop)) {
    pollfd p{master_, POLLOUT, 0};
    ::poll(&p, 1, 20);
    if (p.revents & POLLHUP) {
      // No reader: poll returns at once with POLLHUP (its timeout never
      // waits), so sleep here, or an idle board would spin a core.
      sleep_until(monotonic_s() + 0.02);
    } else {
      // Opened: give the reader time to set raw mode and flush before the first byte.
      sleep_until(monotonic_s() + 0.02);
      on_status_("a reader opened " + device_ + ": streaming");
      return true;
    }
    if (monotonic_s() > give_up) {
      gave_up_ = true;
      return false;
    }
  }
  return false;
}

void BoardEmulator::drain() {
  // The reader's unread bytes, seen from a second descriptor on the slave.
  const int s = ::open(device_.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (s < 0) return;
  // Bytes written reach the slave's queue through the kernel's flip buffer a
  // moment later: wait until the queue has been empty for 20 ms in a row.
  const double give_up = monotonic_s() + 5.0;
  double empty_since = monotonic_s();
  int queued = 0;
  while (monotonic_s() < give_up && ::ioctl(s, FIONREAD, &queued) == 0) {
    const double now = monotonic_s();
    if (queued > 0) empty_since = now;
    else if (now - empty_since >= 0.02) break;
    sleep_until(now + 1e-3);
  }
  ::close(s);
}

bool BoardEmulator::write_all(const uint8_t* p, std::size_t n, const std::atomic<bool>* stop) {
  while (n > 0) {
    const ssize_t w = ::write(master_, p, n);
    if (w > 0) {
      p += w;
      n -= std::size_t(w);
      counters_.bytes += uint64_t(w);
      continue;
    }
    if (w < 0 && errno != EAGAIN && errno != EINTR) return false;
    if (stop && *stop) return false;
    pollfd q{master_, POLLOUT, 0};
    ::poll(&q, 1, 50);  // the reader is behind: wait for room
    if (q.revents & POLLHUP) {  // the reader closed the port: pause until one opens it again
      on_status_("the reader closed " + device_ + ": paused");
      if (!wait_reader(stop)) return false;
    }
  }
  return true;
}

void BoardEmulator::make_packet(std::size_t i, double t) {
  const int C = options_.format.chips;
  const float* r = readings_.data() + (i % n_) * std::size_t(3 * C);
  const double course = options_.temperature_c + 0.5 * std::sin(2 * M_PI * t / 60.0);
  for (int c = 0; c < C; ++c) {
    packet_.values[std::size_t(4 * c)] = float(course + chip_offset_[std::size_t(c)]);
    for (int a = 0; a < 3; ++a) packet_.values[std::size_t(4 * c + 1 + a)] = r[3 * c + a];
  }
}

namespace {

// The firmware's bytes for one packet; ASCII packets are rounded to two
// decimals, so `p` is replaced by what a reader parses back.
std::size_t encode_packet(Packet& p, Variant variant, uint8_t* out) {
  const int C = p.chips;
  if (variant == Variant::Binary) {
    for (int i = 0; i < 4 * C; ++i) store_le_float(p.values[std::size_t(i)], out + 4 * i);
    out[16 * C] = '\r';
    out[16 * C + 1] = '\n';
    return std::size_t(16 * C + 2);
  }
  std::size_t n = 0;
  for (int c = 0; c < C; ++c)
    for (int f : {1, 2, 3, 0}) {  // x, y, z, t
      char cell[32];
      const int len = std::snprintf(cell, sizeof cell, "%.2f\t", double(p.values[std::size_t(4 * c + f)]));
      std::memcpy(out + n, cell, std::size_t(len));
      n += std::size_t(len);
      p.values[std::size_t(4 * c + f)] = std::strtof(cell, nullptr);
    }
  out[n++] = '\r';
  out[n++] = '\n';
  return n;
}

}  // namespace

std::size_t BoardEmulator::encode(std::size_t i, uint8_t* out) {
  make_packet(i, 0.0);
  return encode_packet(packet_, options_.format.variant, out);
}

bool BoardEmulator::run(const std::atomic<bool>* stop) {
  const uint64_t ticks = options_.duration_s > 0 ? uint64_t(std::llround(options_.duration_s * options_.rate_hz))
                         : options_.loop         ? UINT64_MAX
                                                 : uint64_t(n_);
  return send(0, ticks, stop);
}

bool BoardEmulator::send(std::size_t first, uint64_t count, const std::atomic<bool>* stop) {
  const EmulatorFaults& f = options_.faults;
  const Variant variant = options_.format.variant;
  const double per_packet = 1.0 / options_.rate_hz;
  Rng& rng = rng_;
  const auto draw = [&](double per_s) { return per_s > 0 && rng.uniform() < per_s * per_packet; };
  if (!reader_seen_ && !wait_reader(stop)) return false;
  reader_seen_ = true;

  std::vector<uint8_t> out;
  std::vector<Packet> batch;  // packets in `out` (a merge holds several)
  out.reserve(size_t(64) * 4096);
  uint8_t pk[64 * kMaxChips];
  int merge_left = 0;
  std::size_t& next_disconnect = next_disconnect_;
  const double streamed_before = streamed_s_;  // seconds of streaming in earlier calls (pauses excluded)
  double t0 = monotonic_s(), streamed = streamed_before;
  for (uint64_t tick = 0; tick < count; ++tick) {
    if (stop && *stop) break;
    sleep_until(t0 + double(tick) * per_packet);
    streamed = streamed_before + double(tick) * per_packet;
    streamed_s_ = streamed + per_packet;
    if (draw(f.stall)) {
      ++counters_.stalls;
      sleep_until(monotonic_s() + f.stall_s);  // later deadlines are past: the backlog goes at once
    }
    make_packet(first + tick, streamed);
    if (variant == Variant::Binary && draw(f.crlf)) {
      // CR LF as the two low bytes of one float: a tiny change to its value.
      const std::size_t j = std::size_t(rng.below(uint64_t(4 * packet_.chips)));
      uint32_t u;
      std::memcpy(&u, &packet_.values[j], sizeof u);
      u = (u & 0xffff0000u) | 0x0a0du;
      std::memcpy(&packet_.values[j], &u, sizeof u);
      ++counters_.crlf;
    }
    const std::size_t len = encode_packet(packet_, variant, pk);

    if (next_disconnect < f.disconnects.size() && streamed >= f.disconnects[next_disconnect]) {
      ++next_disconnect;
      // Unplugged in the middle of this packet: flush what was held, send part of it, close.
      if (!out.empty() && write_all(out.data(), out.size(), stop)) log(batch);
      out.clear();
      batch.clear();
      merge_left = 0;
      const std::size_t cut = 1 + std::size_t(rng.below(len - 1));
      if (write_all(pk, cut, stop)) counters_.cut_bytes += cut;
      drain();  // the hangup discards what the reader has not read yet
      close_pty();
      ++counters_.disconnects;
      char msg[64];
      std::snprintf(msg, sizeof msg, "unplugged for %g s", f.disconnect_s);
      on_status_(msg);
      sleep_until(monotonic_s() + f.disconnect_s);
      open_pty();
      on_status_("replugged as " + device_);
      if (!wait_reader(stop)) return false;
      t0 = monotonic_s() - double(tick + 1) * per_packet;  // resume the schedule from now
      continue;
    }

    if (draw(f.garbage)) {
      const std::size_t g = 1 + std::size_t(rng.below(uint64_t(f.garbage_max)));
      for (std::size_t b = 0; b < g; ++b) out.push_back(uint8_t(rng.next()));
      ++counters_.garbage_bursts;
      counters_.garbage_bytes += g;
    }
    out.insert(out.end(), pk, pk + len);
    batch.push_back(packet_);
    if (merge_left > 0 && --merge_left > 0) continue;
    if (merge_left == 0 && batch.size() == 1 && draw(f.merge)) {
      merge_left = 1 + int(rng.below(3));  // 1..3 more packets in the same write
      ++counters_.merges;
      continue;
    }
    bool ok = true;
    if (out.size() >= 2 && draw(f.split)) {
      ++counters_.splits;
      const std::size_t pieces = std::min(out.size(), 2 + std::size_t(rng.below(3)));
      std::size_t at = 0;
      for (std::size_t s = 0; s < pieces && ok; ++s) {
        const std::size_t end = s + 1 == pieces ? out.size() : at + 1 + std::size_t(rng.below(out.size() - at - (pieces - s - 1)));
        ok = write_all(out.data() + at, end - at, stop);
        at = end;
        if (s + 1 < pieces) sleep_until(monotonic_s() + 1e-6 * double(rng.below(1000)));
      }
    } else {
      ok = write_all(out.data(), out.size(), stop);
    }
    if (!ok) break;
    log(batch);
    out.clear();
    batch.clear();
  }
  // A merge still held at the end (not after giving up on a reader: that
  // would wait wait_reader_s again).
  if (!gave_up_ && !out.empty() && write_all(out.data(), out.size(), stop)) log(batch);
  return !gave_up_;  // a reader that closed and none came back within wait_reader_s: false, as at the start
}

void BoardEmulator::log(const std::vector<Packet>& batch) {
  counters_.packets += batch.size();
  if (!options_.log_sent) return;
  const double t = monotonic_s();
  sent_.insert(sent_.end(), batch.begin(), batch.end());
  sent_times_.insert(sent_times_.end(), batch.size(), t);
}

}  // namespace plies::sensor
