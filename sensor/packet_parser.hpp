// The ReSkin board's serial stream, parsed byte by byte (../docs/sensor.md,
// the firmware's formats in SENSOR.md):
//   binary: per chip k, four little-endian float32 (temperature C, Bx, By,
//           Bz uT) at bytes 16k..16k+15, then CR LF; no header, no checksum.
//   ascii:  per chip "x\ty\tz\tt\t" with two decimals, then CR LF.
// The parser takes bytes in whatever pieces the port delivers (split,
// merged, with garbage between) and calls back once per packet it accepts.
// No packet has a header or a checksum, so acceptance rests on the frame
// (CR LF exactly where the packet ends) and on plausibility: temperatures
// in range and close to each other and to the last accepted packet's,
// fluxes finite and within the chip's range. CR LF bytes inside a float are
// never mistaken for a packet end while in sync (the end is only looked for
// at the packet's length), and a misaligned candidate after garbage fails
// the temperature checks.
//
// Allocation-free after construction: a fixed buffer, no strings.
#pragma once

#include <array>
#include <cstddef>
#include <cstdint>
#include <string>

namespace plies::sensor {

enum class Variant { Binary, Ascii };

inline constexpr int kMaxChips = 16;

struct StreamFormat {
  Variant variant = Variant::Binary;
  int chips = 5;  // MLX90393 chips on the board (ReSkin 5X: 5)
  std::size_t packet_bytes() const { return std::size_t(16 * chips + 2); }  // binary variant
  std::size_t channels() const { return std::size_t(3 * chips); }          // Bx, By, Bz per chip
};

// "binary" or "ascii"; false for anything else.
bool parse_variant(const std::string& text, Variant& out);
const char* variant_name(Variant v);

// One packet, in the firmware's binary order: chip k's temperature, Bx, By, Bz
// at values[4k .. 4k+3], for k < chips.
struct Packet {
  std::array<float, 4 * kMaxChips> values{};
  int chips = 0;
  float temperature(int chip) const { return values[std::size_t(4 * chip)]; }
  // The 3 * chips flux values [Bx, By, Bz] per chip: the reading models use.
  void field(float* out) const {
    for (int k = 0; k < chips; ++k)
      for (int a = 0; a < 3; ++a) out[3 * k + a] = values[std::size_t(4 * k + 1 + a)];
  }
};

// Plausibility limits (defaults: the MLX90393's range and a board in a lab).
struct Plausibility {
  float temp_min_c = -40.0f, temp_max_c = 125.0f;  // the chip's operating range
  float temp_spread_c = 15.0f;  // the chips of one board sit within this of each other
  float temp_step_c = 3.0f;     // between consecutive packets (2.5 ms apart at 400 Hz)
  float flux_max_ut = 60000.0f; // |B| per axis: the chip saturates at 50 mT on its widest gain
  double step_reset_s = 1.0;    // the step check is skipped after a gap this long
};

struct ParserCounters {
  uint64_t bytes = 0;           // every byte fed
  uint64_t packets = 0;         // packets accepted
  uint64_t bytes_dropped = 0;   // bytes discarded while resynchronising (garbage, cut packets)
  uint64_t resyncs = 0;         // runs of discarded bytes (each loss of sync that was recovered or is pending)
  uint64_t implausible = 0;     // framed candidates rejected by the plausibility checks
  uint64_t truncated_bytes = 0; // bytes of an unfinished packet thrown away by reset() (e.g. the link dropped)
  uint64_t crlf_inside = 0;     // accepted binary packets with CR LF inside their floats
};

// What the dropped bytes look like, for a one-line diagnosis when nothing
// parses: the other variant, or another chip count.
struct StreamDiagnosis {
  bool looks_ascii = false;  // nearly all printable / tab / CR / LF
  int binary_chips = 0;      // > 0: CR LF recur every 16k+2 bytes with this k
  int ascii_fields = 0;      // > 0: lines carry this many numbers
};

class PacketParser {
 public:
  explicit PacketParser(StreamFormat format, Plausibility limits = {});

  // Feeds n bytes that arrived at `time_s`; calls on_packet(const Packet&) for
  // each packet completed. Never throws, never allocates.
  template <class F>
  void feed(const uint8_t* data, std::size_t n, double time_s, F&& on_packet) {
    counters_.bytes += n;
    while (n > 0) {
      const std::size_t take = n < kBuffer - size_ ? n : kBuffer - size_;
      for (std::size_t i = 0; i < take; ++i) buf_[size_ + i] = data[i];
      size_ += take;
      data += take;
      n -= take;
      if (format_.variant == Variant::Binary)
        parse_binary(time_s, on_packet);
      else
        parse_ascii(time_s, on_packet);
    }
  }

  // The link dropped: throw away an unfinished packet and forget the last
  // temperatures (a replugged board starts afresh).
  void reset();

  const ParserCounters& counters() const { return counters_; }
  const StreamFormat& format() const { return format_; }
  // Bytes dropped since the last accepted packet (the stream is unusable
  // when this grows without bound: see diagnose()).
  uint64_t dropped_since_packet() const { return dropped_since_packet_; }
  // Looks at the bytes still buffered and recently dropped.
  StreamDiagnosis diagnose() const;

 private:
  static constexpr std::size_t kBuffer = 8192;

  template <class F>
  void parse_binary(double time_s, F& on_packet) {
    const std::size_t P = format_.packet_bytes();
    std::size_t p = 0;
    while (size_ - p >= P) {
      if (buf_[p + P - 2] == '\r' && buf_[p + P - 1] == '\n' && accept_binary(buf_.data() + p, time_s)) {
        on_packet(packet_);
        p += P;
        continue;
      }
      // Out of sync: the next start s > p whose frame ends in CR LF and whose
      // floats are plausible. Bytes p..s-1 are dropped.
      std::size_t s = p + 1;
      bool found = false;
      for (; size_ - s >= P; ++s)
        if (buf_[s + P - 2] == '\r' && buf_[s + P - 1] == '\n' && plausible_binary(buf_.data() + s, time_s, scratch_)) {
          found = true;
          break;
        }
      drop(p, s);
      p = s;
      if (!found) break;  // keep the tail (shorter than a packet) for the next bytes
    }
    shift(p);
  }

  template <class F>
  void parse_ascii(double time_s, F& on_packet) {
    std::size_t p = 0;
    for (std::size_t i = 0; i < size_; ++i) {
      if (buf_[i] != '\n') continue;
      if (accept_ascii(buf_.data() + p, i + 1 - p, time_s))
        on_packet(packet_);
      else
        drop(p, i + 1);
      p = i + 1;
    }
    // A line longer than any packet is garbage: drop it rather than fill the buffer.
    if (size_ - p > kMaxAsciiLine) {
      drop(p, size_);
      p = size_;
    }
    shift(p);
  }

  static constexpr std::size_t kMaxAsciiLine = 64 * kMaxChips;

  bool plausible_binary(const uint8_t* frame, double time_s, Packet& into) const;  // decodes into `into`
  bool accept_binary(const uint8_t* frame, double time_s);
  bool accept_ascii(const uint8_t* line, std::size_t n, double time_s);
  bool plausible(const Packet& pk, double time_s) const;
  void accepted(double time_s);
  void drop(std::size_t from, std::size_t to);
  void shift(std::size_t consumed);

  StreamFormat format_;
  Plausibility limits_;
  ParserCounters counters_;
  std::array<uint8_t, kBuffer> buf_{};
  std::size_t size_ = 0;
  Packet packet_;
  mutable Packet scratch_;
  std::array<float, kMaxChips> last_temp_{};
  double last_time_ = -1e300;
  bool have_last_ = false;
  bool dropping_ = false;  // inside a run of dropped bytes (counts one resync per run)
  uint64_t dropped_since_packet_ = 0;
  // The last bytes dropped, for diagnose().
  std::array<uint8_t, 2048> dropped_tail_{};
  std::size_t dropped_tail_size_ = 0, dropped_tail_pos_ = 0;
};

}  // namespace plies::sensor
