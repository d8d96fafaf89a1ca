#include "sensor/packet_parser.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>

namespace plies::sensor {

bool parse_variant(const std::string& text, Variant& out) {
  if (text == "binary") out = Variant::Binary;
  else if (text == "ascii") out = Variant::Ascii;
  else return false;
  return true;
}

const char* variant_name(Variant v) { return v == Variant::Binary ? "binary" : "ascii"; }

PacketParser::PacketParser(StreamFormat format, Plausibility limits) : format_(format), limits_(limits) {
  format_.chips = std::clamp(format_.chips, 1, kMaxChips);
  packet_.chips = scratch_.chips = format_.chips;
}

void PacketParser::reset() {
  counters_.truncated_bytes += size_;
  size_ = 0;
  have_last_ = false;
  dropping_ = false;
}

namespace {
float load_le_float(const uint8_t* b) {
  const uint32_t u = uint32_t(b[0]) | uint32_t(b[1]) << 8 | uint32_t(b[2]) << 16 | uint32_t(b[3]) << 24;
  float f;
  std::memcpy(&f, &u, sizeof f);
  return f;
}
}  // namespace

bool PacketParser::plausible(const Packet& pk, double time_s) const {
  const int C = format_.chips;
  float lo = 1e30f, hi = -1e30f;
  for (int k = 0; k < C; ++k) {
    const float temp = pk.temperature(k);
    // NaN fails both comparisons.
    if (!(temp >= limits_.temp_min_c && temp <= limits_.temp_max_c)) return false;
    lo = std::min(lo, temp);
    hi = std::max(hi, temp);
    for (int a = 1; a <= 3; ++a)
      if (!(std::fabs(pk.values[std::size_t(4 * k + a)]) <= limits_.flux_max_ut)) return false;
  }
  // The chips of one board share its temperature.
  if (hi - lo > limits_.temp_spread_c) return false;
  // And it changes slowly: a misaligned frame puts flux values or bytes of
  // two packets where the temperatures belong.
  if (have_last_ && time_s - last_time_ < limits_.step_reset_s)
    for (int k = 0; k < C; ++k)
      if (std::fabs(pk.temperature(k) - last_temp_[std::size_t(k)]) > limits_.temp_step_c) return false;
  return true;
}

bool PacketParser::plausible_binary(const uint8_t* frame, double time_s, Packet& into) const {
  const std::size_t n = std::size_t(4 * format_.chips);
  for (std::size_t i = 0; i < n; ++i) into.values[i] = load_le_float(frame + 4 * i);
  if (!plausible(into, time_s)) return false;
  // Text decodes to tiny positive floats that pass every range check; a real
  // packet whose 16 * chips bytes are all printable has odds below 1e-30
  // (its first non-text byte comes within a few bytes: the exponent of a
  // temperature near 30 C is 0x41, its next byte above 0x7f).
  for (std::size_t i = 0; i < 4 * n; ++i)
    if (!((frame[i] >= 0x20 && frame[i] < 0x7f) || frame[i] == '\t')) return true;
  return false;
}

bool PacketParser::accept_binary(const uint8_t* frame, double time_s) {
  if (!plausible_binary(frame, time_s, packet_)) {
    ++counters_.implausible;
    return false;
  }
  const std::size_t payload = std::size_t(16 * format_.chips);
  for (const uint8_t* p = frame; (p = static_cast<const uint8_t*>(std::memchr(p, '\r', std::size_t(frame + payload - 1 - p))));
       ++p)
    if (p[1] == '\n') {
      ++counters_.crlf_inside;
      break;
    }
  accepted(time_s);
  return true;
}

bool PacketParser::accept_ascii(const uint8_t* line, std::size_t n, double time_s) {
  // "x\ty\tz\tt\t" per chip, then CR LF (a bare LF is taken too).
  const char* p = reinterpret_cast<const char*>(line);
  const char* end = p + n;
  while (end > p && (end[-1] == '\n' || end[-1] == '\r' || end[-1] == '\t' || end[-1] == ' ')) --end;
  const int want = 4 * format_.chips;
  int got = 0;
  while (p < end) {
    while (p < end && (*p == '\t' || *p == ' ')) ++p;
    if (p == end) break;
    if (got == want) return false;  // more numbers than chips
    float v = 0;
    const auto r = std::from_chars(p, end, v);
    if (r.ec != std::errc() || (r.ptr < end && *r.ptr != '\t' && *r.ptr != ' ')) return false;
    // Line order is x, y, z, t per chip; the packet keeps the binary order t, x, y, z.
    const int chip = got / 4, field = got % 4;
    scratch_.values[std::size_t(4 * chip + (field == 3 ? 0 : field + 1))] = v;
    ++got;
    p = r.ptr;
  }
  if (got != want) return false;
  if (!plausible(scratch_, time_s)) {
    ++counters_.implausible;
    return false;
  }
  packet_ = scratch_;
  accepted(time_s);
  return true;
}

void PacketParser::accepted(double time_s) {
  ++counters_.packets;
  for (int k = 0; k < format_.chips; ++k) last_temp_[std::size_t(k)] = packet_.temperature(k);
  last_time_ = time_s;
  have_last_ = true;
  dropping_ = false;
  dropped_since_packet_ = 0;
}

void PacketParser::drop(std::size_t from, std::size_t to) {
  if (to <= from) return;
  if (!dropping_) ++counters_.resyncs;
  dropping_ = true;
  counters_.bytes_dropped += to - from;
  dropped_since_packet_ += to - from;
  for (std::size_t i = from; i < to; ++i) {
    dropped_tail_[dropped_tail_pos_] = buf_[i];
    dropped_tail_pos_ = (dropped_tail_pos_ + 1) % dropped_tail_.size();
    dropped_tail_size_ = std::min(dropped_tail_size_ + 1, dropped_tail_.size());
  }
}

void PacketParser::shift(std::size_t consumed) {
  if (consumed == 0) return;
  std::memmove(buf_.data(), buf_.data() + consumed, size_ - consumed);
  size_ -= consumed;
}

StreamDiagnosis PacketParser::diagnose() const {
  // The recent dropped bytes in arrival order, then what is still buffered.
  std::array<uint8_t, 2048 + kBuffer> all{};
  std::size_t n = 0;
  const std::size_t start = dropped_tail_size_ < dropped_tail_.size() ? 0 : dropped_tail_pos_;
  for (std::size_t i = 0; i < dropped_tail_size_; ++i) all[n++] = dropped_tail_[(start + i) % dropped_tail_.size()];
  for (std::size_t i = 0; i < size_; ++i) all[n++] = buf_[i];
  StreamDiagnosis d;
  if (n < 64) return d;
  std::size_t text = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const uint8_t c = all[i];
    text += (c >= 0x20 && c < 0x7f) || c == '\t' || c == '\r' || c == '\n';
  }
  d.looks_ascii = text * 100 >= n * 98;
  // The most common distance between CR LF pairs.
  std::array<uint32_t, 64 * kMaxChips> gaps{};
  std::size_t last = SIZE_MAX, pairs = 0;
  for (std::size_t i = 0; i + 1 < n; ++i)
    if (all[i] == '\r' && all[i + 1] == '\n') {
      if (last != SIZE_MAX && i - last < gaps.size()) {
        ++gaps[i - last];
        ++pairs;
      }
      last = i;
    }
  const auto top = std::max_element(gaps.begin(), gaps.end());
  const std::size_t gap = std::size_t(top - gaps.begin());
  if (pairs >= 4 && *top * 10 >= pairs * 8) {
    if (d.looks_ascii) {
      // Count the numbers on one line of that length: fields end in tabs.
      std::size_t line_start = 0;
      for (std::size_t i = 0; i + 1 < n; ++i)
        if (all[i] == '\r' && all[i + 1] == '\n') {
          line_start = i + 2;
          break;
        }
      int fields = 0;
      for (std::size_t i = line_start; i + 1 < n && !(all[i] == '\r' && all[i + 1] == '\n'); ++i)
        fields += all[i] == '\t';
      d.ascii_fields = fields;
    } else if (gap >= 18 && (gap - 2) % 16 == 0) {
      d.binary_chips = int((gap - 2) / 16);
    }
  }
  return d;
}

}  // namespace plies::sensor
