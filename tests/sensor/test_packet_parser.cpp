// The packet parser on hand-made byte streams: whole, split, with garbage,
// CR LF inside floats, the ASCII variant, and the diagnoses of a wrong stream.
#include <gtest/gtest.h>

#include <cstring>
#include <vector>

#include "sensor/packet_parser.hpp"
#include "src/rng.hpp"

using namespace plies;
using namespace plies::sensor;

namespace {

Packet make(int chips, uint64_t i, float temp = 30.0f) {
  Packet p;
  p.chips = chips;
  for (int c = 0; c < chips; ++c) {
    p.values[std::size_t(4 * c)] = temp + 0.1f * float(c);
    for (int a = 1; a <= 3; ++a) p.values[std::size_t(4 * c + a)] = float(i % 997) * 0.37f - float(a * 50 + c);
  }
  return p;
}

void append_binary(std::vector<uint8_t>& out, const Packet& p) {
  for (int i = 0; i < 4 * p.chips; ++i) {
    uint8_t b[4];
    std::memcpy(b, &p.values[std::size_t(i)], 4);  // little-endian host
    out.insert(out.end(), b, b + 4);
  }
  out.push_back('\r');
  out.push_back('\n');
}

struct Collected {
  std::vector<Packet> packets;
  void operator()(const Packet& p) { packets.push_back(p); }
};

bool same(const Packet& a, const Packet& b) {
  return a.chips == b.chips && std::memcmp(a.values.data(), b.values.data(), sizeof(float) * std::size_t(4 * a.chips)) == 0;
}

}  // namespace

TEST(PacketParser, WholePacketsInAnyPiecesAreReadOnceBitForBit) {
  std::vector<uint8_t> bytes;
  std::vector<Packet> sent;
  for (uint64_t i = 0; i < 500; ++i) {
    sent.push_back(make(5, i));
    append_binary(bytes, sent.back());
  }
  Rng rng(3);
  PacketParser parser({Variant::Binary, 5});
  Collected got;
  for (std::size_t at = 0; at < bytes.size();) {
    const std::size_t n = std::min<std::size_t>(bytes.size() - at, 1 + rng.below(200));
    parser.feed(bytes.data() + at, n, 0.0, got);
    at += n;
  }
  ASSERT_EQ(got.packets.size(), sent.size());
  for (std::size_t i = 0; i < sent.size(); ++i) EXPECT_TRUE(same(got.packets[i], sent[i])) << i;
  EXPECT_EQ(parser.counters().bytes_dropped, 0u);
  EXPECT_EQ(parser.counters().resyncs, 0u);
}

TEST(PacketParser, GarbageIsDroppedExactlyAndCrLfInsideFloatsIsNoPacketEnd) {
  Rng rng(5);
  std::vector<uint8_t> bytes;
  std::vector<Packet> sent;
  uint64_t garbage = 0, bursts = 0, crlf = 0;
  for (uint64_t i = 0; i < 2000; ++i) {
    if (i > 0 && i % 37 == 0) {  // a burst of random bytes between packets
      const std::size_t g = 1 + rng.below(100);
      for (std::size_t b = 0; b < g; ++b) bytes.push_back(uint8_t(rng.next()));
      garbage += g;
      ++bursts;
    }
    Packet p = make(5, i);
    if (i % 11 == 0) {  // CR LF in the low bytes of a float, at every possible place
      uint32_t u;
      const std::size_t j = std::size_t(i / 11 % 20);
      std::memcpy(&u, &p.values[j], 4);
      u = (u & 0xffff0000u) | 0x0a0du;
      std::memcpy(&p.values[j], &u, 4);
      ++crlf;
    }
    sent.push_back(p);
    append_binary(bytes, p);
  }
  PacketParser parser({Variant::Binary, 5});
  Collected got;
  for (std::size_t at = 0; at < bytes.size(); at += 64)
    parser.feed(bytes.data() + at, std::min<std::size_t>(64, bytes.size() - at), 0.0, got);
  ASSERT_EQ(got.packets.size(), sent.size());
  for (std::size_t i = 0; i < sent.size(); ++i) ASSERT_TRUE(same(got.packets[i], sent[i])) << i;
  EXPECT_EQ(parser.counters().bytes_dropped, garbage);
  EXPECT_EQ(parser.counters().resyncs, bursts);
  EXPECT_EQ(parser.counters().crlf_inside, crlf);
}

TEST(PacketParser, StartingMidPacketDropsOnlyTheCutPart) {
  std::vector<uint8_t> bytes;
  for (uint64_t i = 0; i < 10; ++i) append_binary(bytes, make(5, i));
  PacketParser parser({Variant::Binary, 5});
  Collected got;
  parser.feed(bytes.data() + 30, bytes.size() - 30, 0.0, got);
  EXPECT_EQ(got.packets.size(), 9u);
  EXPECT_EQ(parser.counters().bytes_dropped, 82u - 30u);
  // The link drops with half a packet buffered: reset() throws it away and counts it.
  parser.feed(bytes.data(), 40, 0.0, got);
  parser.reset();
  EXPECT_EQ(parser.counters().truncated_bytes, 40u);
  parser.feed(bytes.data(), 82, 5.0, got);
  EXPECT_EQ(got.packets.size(), 10u);
}

TEST(PacketParser, ImplausiblePacketsAreRejectedNotInvented) {
  std::vector<uint8_t> bytes;
  Packet hot = make(5, 1, 300.0f);  // no MLX90393 runs at 300 C
  append_binary(bytes, hot);
  Packet nan = make(5, 2);
  nan.values[6] = std::numeric_limits<float>::quiet_NaN();
  append_binary(bytes, nan);
  Packet ok = make(5, 3);
  append_binary(bytes, ok);
  Packet jump = make(5, 4, 40.0f);  // 10 C hotter 2.5 ms later: not a temperature, a misaligned frame
  append_binary(bytes, jump);
  PacketParser parser({Variant::Binary, 5});
  Collected got;
  parser.feed(bytes.data(), bytes.size(), 0.0, got);
  ASSERT_EQ(got.packets.size(), 1u);
  EXPECT_TRUE(same(got.packets[0], ok));
  EXPECT_EQ(parser.counters().implausible, 2u);  // hot and jump, where a packet was due (nan fell inside the resync)
  // After a second without packets the temperature may have moved: accepted again.
  std::vector<uint8_t> later;
  append_binary(later, jump);
  parser.feed(later.data(), later.size(), 2.0, got);
  EXPECT_EQ(got.packets.size(), 2u);
}

TEST(PacketParser, AsciiLinesGiveTheSameOrderAsBinary) {
  // x, y, z, t per chip, tab-separated, two decimals, a tab and CR LF.
  const std::string line =
      "1.25\t-2.50\t3.75\t30.10\t4.00\t5.00\t6.00\t30.20\t7.00\t8.00\t9.00\t30.30\t"
      "10.00\t11.00\t12.00\t30.40\t13.00\t14.00\t-15.00\t30.50\t\r\n";
  std::string stream = "12\t\r\n" + line + line;  // starts with the tail of a cut line
  PacketParser parser({Variant::Ascii, 5});
  Collected got;
  parser.feed(reinterpret_cast<const uint8_t*>(stream.data()), stream.size(), 0.0, got);
  ASSERT_EQ(got.packets.size(), 2u);
  const Packet& p = got.packets[0];
  EXPECT_FLOAT_EQ(p.temperature(0), 30.10f);
  EXPECT_FLOAT_EQ(p.values[1], 1.25f);
  EXPECT_FLOAT_EQ(p.values[2], -2.50f);
  EXPECT_FLOAT_EQ(p.temperature(4), 30.50f);
  float field[15];
  p.field(field);
  EXPECT_FLOAT_EQ(field[14], -15.0f);
  EXPECT_EQ(parser.counters().resyncs, 1u);
}

TEST(PacketParser, DiagnosesTheOtherVariantAndAnotherChipCount) {
  {  // a 4-chip board (66-byte packets) read as a 5-chip one
    std::vector<uint8_t> bytes;
    for (uint64_t i = 0; i < 100; ++i) append_binary(bytes, make(4, i));
    PacketParser parser({Variant::Binary, 5});
    Collected got;
    parser.feed(bytes.data(), bytes.size(), 0.0, got);
    EXPECT_EQ(got.packets.size(), 0u);
    EXPECT_EQ(parser.diagnose().binary_chips, 4);
    EXPECT_FALSE(parser.diagnose().looks_ascii);
  }
  {  // ASCII lines read as binary
    std::string text;
    for (int i = 0; i < 60; ++i)
      text += "1.25\t-2.50\t3.75\t30.10\t4.00\t5.00\t6.00\t30.20\t7.00\t8.00\t9.00\t30.30\t"
              "10.00\t11.00\t12.00\t30.40\t13.00\t14.00\t-15.00\t30.50\t\r\n";
    PacketParser parser({Variant::Binary, 5});
    Collected got;
    parser.feed(reinterpret_cast<const uint8_t*>(text.data()), text.size(), 0.0, got);
    EXPECT_EQ(got.packets.size(), 0u);
    EXPECT_TRUE(parser.diagnose().looks_ascii);
  }
  {  // binary read as ASCII
    std::vector<uint8_t> bytes;
    for (uint64_t i = 0; i < 100; ++i) append_binary(bytes, make(5, i));
    PacketParser parser({Variant::Ascii, 5});
    Collected got;
    parser.feed(bytes.data(), bytes.size(), 0.0, got);
    EXPECT_EQ(got.packets.size(), 0u);
    EXPECT_FALSE(parser.diagnose().looks_ascii);
  }
}
