// The reader against the board emulator over a real pseudo-terminal: a
// minute at 400 Hz with every fault kind, and the bad ports and streams.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <sys/stat.h>
#include <unistd.h>

#include <atomic>
#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <filesystem>
#include <thread>
#include <vector>

#include "sensor/board_emulator.hpp"
#include "sensor/serial_reader.hpp"
#include "src/error.hpp"
#include "src/rng.hpp"
#include "tests/test_util.hpp"

using namespace plies;
using namespace plies::sensor;
namespace fs = std::filesystem;

namespace {

// Readings a board could send: a slow random walk per channel, in uT.
std::vector<float> walk(std::size_t n, int chips, uint64_t seed) {
  Rng rng(seed);
  std::vector<float> x(n * std::size_t(3 * chips));
  std::vector<double> v(std::size_t(3 * chips), 0.0);
  for (std::size_t i = 0; i < n; ++i)
    for (std::size_t c = 0; c < v.size(); ++c) {
      v[c] += rng.normal();
      x[i * v.size() + c] = float(v[c] - 40.0 * double(c % 3));
    }
  return x;
}

std::string temp_link(const char* name) {
  const fs::path d = fs::temp_directory_path() / ("plies_sensor_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return (d / name).string();
}

bool has_crlf_inside(const Packet& p) {
  uint8_t b[4 * 4 * kMaxChips];
  std::memcpy(b, p.values.data(), std::size_t(16 * p.chips));
  for (int i = 0; i + 1 < 16 * p.chips; ++i)
    if (b[i] == '\r' && b[i + 1] == '\n') return true;
  return false;
}

// Runs the board on its own thread and reads until it is done and a quarter
// second has passed without a packet; returns what the board's run() did.
// If the reader throws, the board is stopped and joined, and the test fails
// on the exception instead of aborting in std::thread's destructor.
bool read_whole_run(BoardEmulator& em, SerialReader& reader, std::vector<Sample>& got) {
  std::atomic<bool> done{false}, stop{false};
  bool streamed_to_the_end = false;
  std::jthread board([&] {
    streamed_to_the_end = em.run(&stop);
    done = true;
  });
  struct StopOnExit {  // destroyed before `board` joins
    std::atomic<bool>& stop;
    ~StopOnExit() { stop = true; }
  } stop_on_exit{stop};
  Sample s;
  double quiet_since = monotonic_s();
  while (!(done && monotonic_s() - quiet_since > 0.25))
    if (reader.next(s, 10)) {
      got.push_back(s);
      quiet_since = monotonic_s();
    }
  board.join();
  return streamed_to_the_end;
}

}  // namespace

// Must show (#18): over a pty at 400 Hz for 60 s with every fault kind, every
// packet sent whole is read exactly once and bit for bit, no reading is
// invented, the counters equal what the emulator injected, and reconnect works.
TEST(SerialLink, AMinuteOfEveryFaultLosesAndInventsNothing) {
  const std::vector<float> readings = walk(24000, 5, 11);
  EmulatorOptions eo;
  eo.link = temp_link("board-faults");
  eo.rate_hz = 400;
  eo.duration_s = 60;
  eo.loop = true;
  eo.log_sent = true;
  eo.faults = EmulatorFaults::parse("garbage=2,split=5,merge=5,crlf=5,stall=0.5,disconnect=20;40");
  BoardEmulator em(readings.data(), readings.size() / 15, eo);

  ReaderOptions ro;
  ro.reconnect_ms = 50;
  SerialReader reader(eo.link, {Variant::Binary, 5}, ro);
  std::vector<std::string> events;
  reader.set_on_status([&](const std::string& s) { events.push_back(s); });

  std::atomic<bool> done{false};
  std::thread board([&] {
    em.run();
    done = true;
  });
  std::vector<Sample> got;
  got.reserve(30000);
  double longest_call = 0, last_time = 0;
  std::size_t calls = 0, late_calls = 0;  // calls that took more than the timeout + 50 ms
  bool times_monotone = true;
  Sample s;
  // Read until the board is done and a quarter second has passed without a packet.
  double quiet_since = monotonic_s();
  while (!(done && monotonic_s() - quiet_since > 0.25)) {
    const double t0 = monotonic_s();
    const bool any = reader.next(s, 10);
    const double took = monotonic_s() - t0;
    longest_call = std::max(longest_call, took);
    ++calls;
    late_calls += took > 0.010 + 0.050;
    if (any) {
      times_monotone &= s.time_s >= last_time;
      last_time = s.time_s;
      got.push_back(s);
      quiet_since = monotonic_s();
    }
  }
  board.join();

  const EmulatorCounters& e = em.counters();
  const ReaderCounters r = reader.counters();
  std::printf("sent %llu packets (%llu garbage bursts of %llu bytes, %llu splits, %llu merges, %llu CR LF, %llu stalls, "
              "%llu disconnects); read %zu; longest next(10 ms) %.1f ms\n",
              (unsigned long long)e.packets, (unsigned long long)e.garbage_bursts, (unsigned long long)e.garbage_bytes,
              (unsigned long long)e.splits, (unsigned long long)e.merges, (unsigned long long)e.crlf,
              (unsigned long long)e.stalls, (unsigned long long)e.disconnects, got.size(), 1e3 * longest_call);
  // The run exercised every fault kind.
  EXPECT_GT(e.packets, 23000u);
  EXPECT_GT(e.garbage_bursts, 50u);
  EXPECT_GT(e.splits, 100u);
  EXPECT_GT(e.merges, 100u);
  EXPECT_GT(e.crlf, 100u);
  EXPECT_GT(e.stalls, 10u);
  EXPECT_EQ(e.disconnects, 2u);

  // Every packet sent whole, once, in order, bit for bit; nothing else.
  ASSERT_EQ(got.size(), em.sent().size());
  for (std::size_t i = 0; i < got.size(); ++i) {
    ASSERT_EQ(0, std::memcmp(got[i].packet.values.data(), em.sent()[i].values.data(), 20 * sizeof(float)))
        << "packet " << i;
    ASSERT_EQ(got[i].seq, i);
  }
  EXPECT_TRUE(times_monotone);

  // The counters equal what was injected.
  EXPECT_EQ(r.parser.packets, e.packets);
  EXPECT_EQ(r.parser.bytes, e.bytes);
  EXPECT_EQ(r.parser.bytes_dropped, e.garbage_bytes);
  EXPECT_EQ(r.parser.resyncs, e.garbage_bursts);
  EXPECT_EQ(r.parser.truncated_bytes, e.cut_bytes);
  std::size_t crlf = 0;
  for (const Packet& p : em.sent()) crlf += has_crlf_inside(p);
  EXPECT_EQ(r.parser.crlf_inside, crlf);  // the injected ones and those the data made
  EXPECT_GE(crlf, e.crlf);
  EXPECT_EQ(r.disconnects, 2u);
  EXPECT_EQ(r.reconnects, 2u);
  ASSERT_EQ(events.size(), 4u);
  EXPECT_NE(events[0].find("the board is gone"), std::string::npos) << events[0];
  EXPECT_NE(events[1].find("reconnected after"), std::string::npos) << events[1];

  // The bound: next(s, 10) returns within its timeout; a reader that waited
  // on the board would overrun in each of its 27 stalls (0.1 s) and 2
  // disconnects (0.5 s). A loaded machine can delay a few calls by itself.
  std::printf("%zu calls, %zu took longer than 60 ms, the longest %.1f ms\n", calls, late_calls, 1e3 * longest_call);
  if (!test::kSanitized) {
    EXPECT_LE(late_calls, 5u);
  }
}

// While the board is unplugged, its path must lead nowhere. Linux hands a
// freed /dev/pts number to the next process that asks for a terminal (under
// ctest --parallel, another test): a link left pointing at the closed one
// let the reader "reconnect" to that stranger and read its bytes. Here the
// test itself tries to take the freed number the moment the board is
// unplugged; another process may take it first, so the link's absence is
// checked too.
TEST(SerialLink, AnUnpluggedBoardLeavesNoPathToAStrangersTerminal) {
  const std::vector<float> readings = walk(800, 5, 5);
  EmulatorOptions eo;
  eo.link = temp_link("board-unplugged");
  eo.rate_hz = 400;
  eo.duration_s = 1.5;
  eo.log_sent = true;
  eo.wait_reader_s = 2;  // without a reader on the new terminal, run() gives up
  eo.faults = EmulatorFaults::parse("disconnect=0.5,disconnect-s=0.5");
  BoardEmulator em(readings.data(), 800, eo);
  std::vector<int> squatters;  // masters of the terminals the "stranger" took
  bool took_the_freed_number = false, link_gone = false;
  em.set_on_status([&](const std::string& msg) {
    if (msg.rfind("unplugged", 0) != 0) return;
    // Called after the board's terminal closed; device() is still its name.
    struct stat st;
    link_gone = ::lstat(eo.link.c_str(), &st) != 0 && errno == ENOENT;
    // The number is free once the reader has closed its end too. Linux gives
    // the lowest free number: hold those below it, give back those above.
    const int freed = std::atoi(em.device().c_str() + std::strlen("/dev/pts/"));
    const double give_up = monotonic_s() + 0.3;
    while (!took_the_freed_number && squatters.size() < 64 && monotonic_s() < give_up) {
      const int m = ::posix_openpt(O_RDWR | O_NOCTTY | O_CLOEXEC);
      if (m < 0) break;
      const int got = std::atoi(::ptsname(m) + std::strlen("/dev/pts/"));
      if (got > freed) {
        ::close(m);
        ::usleep(1000);
        continue;
      }
      ::grantpt(m);
      ::unlockpt(m);
      squatters.push_back(m);
      took_the_freed_number = got == freed;
    }
  });
  ReaderOptions ro;
  ro.reconnect_ms = 50;
  SerialReader reader(eo.link, {Variant::Binary, 5}, ro);
  std::vector<Sample> got;
  const bool streamed_to_the_end = read_whole_run(em, reader, got);
  for (int m : squatters) ::close(m);
  EXPECT_TRUE(link_gone) << eo.link << " still there while the board was unplugged";
  std::printf("the test %s the freed terminal\n", took_the_freed_number ? "took" : "could not take");
  EXPECT_TRUE(streamed_to_the_end) << "the reader never opened the replugged board";
  EXPECT_EQ(reader.counters().reconnects, 1u);
  ASSERT_EQ(got.size(), em.sent().size());
  EXPECT_GT(got.size(), 500u);
}

TEST(SerialLink, PortsThatAreNotPortsAreRefusedByName) {
  try {
    SerialReader r("/nonexistent/ttyACM9", {Variant::Binary, 5});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/nonexistent/ttyACM9: no such serial port"), std::string::npos) << e.what();
  }
  const std::string file = temp_link("regular-file");
  { std::FILE* f = std::fopen(file.c_str(), "w"); std::fclose(f); }
  try {
    SerialReader r(file, {Variant::Binary, 5});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("not a serial port"), std::string::npos) << e.what();
  }
  try {
    SerialReader r("/dev/null", {Variant::Binary, 5});
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("/dev/null: not a terminal"), std::string::npos) << e.what();
  }
}

namespace {

// Streams `sent` from an emulator while a reader of format `want` reads; returns its error.
std::string read_error(StreamFormat board, StreamFormat want, const char* name) {
  const std::vector<float> readings = walk(4000, board.chips, 2);
  EmulatorOptions eo;
  eo.link = temp_link(name);
  eo.format = board;
  eo.duration_s = 5;
  eo.loop = true;
  BoardEmulator em(readings.data(), readings.size() / board.channels(), eo);
  SerialReader reader(eo.link, want);
  std::atomic<bool> stop{false};
  std::thread t([&] { em.run(&stop); });
  std::string error;
  Sample s;
  const double give_up = monotonic_s() + 5;
  try {
    while (monotonic_s() < give_up) reader.next(s, 10);
  } catch (const Error& e) {
    error = e.what();
  }
  stop = true;
  t.join();
  return error;
}

}  // namespace

TEST(SerialLink, AWrongStreamIsDiagnosedInOneLine) {
  const std::string ascii = read_error({Variant::Ascii, 5}, {Variant::Binary, 5}, "board-ascii");
  EXPECT_NE(ascii.find("the board sends text lines (the ASCII variant)"), std::string::npos) << ascii;
  EXPECT_NE(ascii.find("--variant ascii"), std::string::npos) << ascii;
  const std::string four = read_error({Variant::Binary, 4}, {Variant::Binary, 5}, "board-four");
  EXPECT_NE(four.find("packets are 66 bytes, a board of 4 chips"), std::string::npos) << four;
  EXPECT_NE(four.find("--chips 4"), std::string::npos) << four;
  const std::string binary = read_error({Variant::Binary, 5}, {Variant::Ascii, 5}, "board-binary");
  EXPECT_NE(binary.find("the board sends binary bytes"), std::string::npos) << binary;
  EXPECT_EQ(binary.find('\n'), std::string::npos);
}

TEST(SerialLink, TheAsciiVariantReadsWhatWasSent) {
  const std::vector<float> readings = walk(800, 5, 4);
  EmulatorOptions eo;
  eo.link = temp_link("board-text");
  eo.format = {Variant::Ascii, 5};
  eo.log_sent = true;
  eo.faults = EmulatorFaults::parse("garbage=5,split=20,merge=20");
  BoardEmulator em(readings.data(), 800, eo);
  SerialReader reader(eo.link, {Variant::Ascii, 5});
  std::vector<Sample> got;
  EXPECT_TRUE(read_whole_run(em, reader, got));
  // Garbage bytes can end a line early and spoil the packet after them; every
  // packet read is one that was sent (as its two decimals parse), in order.
  ASSERT_GE(got.size(), em.sent().size() - em.counters().garbage_bursts);
  std::size_t j = 0;
  for (const Sample& g : got) {
    while (j < em.sent().size() && std::memcmp(g.packet.values.data(), em.sent()[j].values.data(), 80) != 0) ++j;
    ASSERT_LT(j, em.sent().size()) << "a packet that was never sent";
    ++j;
  }
}

// A board with no reader waits for one. poll() on a pty master with no slave
// open returns POLLHUP at once, its timeout unused: the wait spun a core
// (90 % of one, 135,000 polls in 2 s). Waiting a second must cost a small
// share of it; the bound is loose (sanitizers, a loaded machine), the spin
// was ten times over it.
TEST(SerialLink, ABoardWithNoReaderWaitsWithoutSpinning) {
  const std::vector<float> readings = walk(100, 5, 5);
  EmulatorOptions eo;
  eo.link = temp_link("board-idle");
  eo.wait_reader_s = 1.0;
  BoardEmulator em(readings.data(), 100, eo);
  timespec a{}, b{};
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &a);
  const double t0 = monotonic_s();
  EXPECT_FALSE(em.run(nullptr));  // no reader within wait_reader_s
  const double wall = monotonic_s() - t0;
  ::clock_gettime(CLOCK_THREAD_CPUTIME_ID, &b);
  const double cpu = double(b.tv_sec - a.tv_sec) + 1e-9 * double(b.tv_nsec - a.tv_nsec);
  EXPECT_GE(wall, 0.9);
  EXPECT_LT(cpu, 0.25 * wall) << cpu << " s of CPU in " << wall << " s waiting";
}
