// The ReSkin serial packet parser: arbitrary bytes in arbitrary pieces, both
// variants and any chip count. It must never crash, never accept a packet
// whose values fail its own plausibility limits, and keep its counters sane.
#include <cmath>

#include "sensor/packet_parser.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  using namespace plies::sensor;
  if (size < 2) return 0;
  StreamFormat f;
  f.variant = (data[0] & 1) ? Variant::Ascii : Variant::Binary;
  f.chips = 1 + (data[0] >> 1) % kMaxChips;
  const std::size_t piece = 1 + data[1] % 97;  // the port's delivery size
  data += 2;
  size -= 2;
  const Plausibility lim;
  PacketParser p(f, lim);
  uint64_t seen = 0;
  double t = 0;
  for (std::size_t at = 0; at < size; at += piece) {
    const std::size_t n = size - at < piece ? size - at : piece;
    p.feed(data + at, n, t, [&](const Packet& pk) {
      ++seen;
      if (pk.chips != f.chips) __builtin_trap();
      for (int k = 0; k < pk.chips; ++k) {
        const float tc = pk.temperature(k);
        if (!(tc >= lim.temp_min_c && tc <= lim.temp_max_c)) __builtin_trap();
        for (int a = 1; a <= 3; ++a) {
          const float v = pk.values[std::size_t(4 * k + a)];
          if (!std::isfinite(v) || std::fabs(v) > lim.flux_max_ut) __builtin_trap();
        }
      }
    });
    t += 0.0025;
    if (at % 1024 == 0 && (data[at] & 0x80) && at) p.reset();
  }
  const ParserCounters& c = p.counters();
  if (c.packets != seen || c.bytes != size || c.bytes_dropped > c.bytes) __builtin_trap();
  p.diagnose();
  return 0;
}
