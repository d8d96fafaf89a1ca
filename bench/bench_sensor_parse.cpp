// Parsing the ReSkin board's byte stream: plies' packet parser against the
// Python driver's algorithm (bench/reskin_python_driver.py, written from
// SENSOR.md) on the same bytes, measured in the same run, and the floor
// (the bytes over this machine's memcpy bandwidth: a parser reads each byte
// at least once).
//
//   bench_sensor_parse [--benchmark_repetitions=5]   (env PLIES_BENCH_PACKETS, default 400,000 = 1000 s at 400 Hz)
//
// The stream: 5-chip binary packets of a random walk, a garbage burst of
// 1..64 bytes every 200 packets (2 per second at 400 Hz) and CR LF inside a
// float every 80 packets (5 per second), as the emulator's faults.
// Counters: packets/s; peer_packets_per_s (the Python algorithm's); x_vs_python
// (plies packets/s over the peer's); packets (plies accepted, = sent) and
// peer_packets (the peer accepted: misaligned chunks that end in CR LF count
// as packets there); floor_ns_per_packet.
#include <benchmark/benchmark.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "bench/bench_util.hpp"
#include "sensor/packet_parser.hpp"
#include "src/rng.hpp"

namespace {

// The stream file the peer reads is removed after the run (it was left in /tmp).
bool g_stream_written = false;

using plies::bench::copy_bandwidth;
using plies::bench::median;

using plies::sensor::Packet;

std::size_t bench_packets() {
  return std::size_t(plies::bench::env_whole("PLIES_BENCH_PACKETS", 400'000, 1, 100'000'000));
}

struct Stream {
  std::vector<uint8_t> bytes;
  std::size_t packets = 0;
  std::string path;
};

const Stream& stream() {
  static const Stream s = [] {
    Stream st;
    plies::Rng rng(1);
    double walk[15] = {};
    for (std::size_t i = 0; i < bench_packets(); ++i) {
      if (i % 200 == 199) {
        const std::size_t g = 1 + rng.below(64);
        for (std::size_t b = 0; b < g; ++b) st.bytes.push_back(uint8_t(rng.next()));
      }
      float v[20];
      for (int c = 0; c < 5; ++c) {
        v[4 * c] = 30.0f + 0.2f * float(c);
        for (int a = 0; a < 3; ++a) v[4 * c + 1 + a] = float(walk[3 * c + a] += rng.normal());
      }
      if (i % 80 == 0) {  // CR LF as the low bytes of one float
        uint32_t u;
        std::memcpy(&u, &v[1 + i % 19], 4);
        u = (u & 0xffff0000u) | 0x0a0du;
        std::memcpy(&v[1 + i % 19], &u, 4);
      }
      const auto* b = reinterpret_cast<const uint8_t*>(v);  // little-endian host
      st.bytes.insert(st.bytes.end(), b, b + 80);
      st.bytes.push_back('\r');
      st.bytes.push_back('\n');
    }
    st.packets = bench_packets();
    st.path = (std::filesystem::temp_directory_path() / ("plies_bench_stream_" + std::to_string(::getpid()) + ".bin")).string();
    g_stream_written = true;
    std::ofstream f(st.path, std::ios::binary);
    f.write(reinterpret_cast<const char*>(st.bytes.data()), std::streamsize(st.bytes.size()));
    return st;
  }();
  return s;
}

struct Peer {
  double seconds = 0;
  std::size_t packets = 0;
};

const Peer& peer() {
  static const Peer p = [] {
    Peer r;
    const auto out = plies::bench::run_peer("/usr/bin/python3 " +
                                            plies::bench::peer_script("reskin_python_driver.py") + " " +
                                            stream().path + " 5");
    if (!out) return r;  // seconds 0: it failed
    std::istringstream lines(*out);
    std::string line;
    while (std::getline(lines, line)) {
      if (line.rfind("packets ", 0) == 0) r.packets = std::size_t(std::atoll(line.c_str() + 8));
      else if (!line.empty()) r.seconds = std::atof(line.c_str());
    }
    return r;
  }();
  return p;
}

// The reader's way: 4096-byte reads fed to the parser, each packet's 15 fluxes taken out.
void BM_ParseStream(benchmark::State& state) {
  const Stream& st = stream();
  const Peer& py = peer();
  if (py.seconds <= 0) return plies::bench::peer_failed(state, "bench/reskin_python_driver.py");
  std::vector<double> times;
  std::size_t got = 0;
  float field[15];
  for (auto _ : state) {
    plies::sensor::PacketParser parser({plies::sensor::Variant::Binary, 5});
    got = 0;
    const auto t0 = std::chrono::steady_clock::now();
    for (std::size_t at = 0; at < st.bytes.size(); at += 4096)
      parser.feed(st.bytes.data() + at, std::min<std::size_t>(4096, st.bytes.size() - at), 0.0, [&](const Packet& p) {
        p.field(field);
        benchmark::DoNotOptimize(field);
        ++got;
      });
    times.push_back(std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count());
  }
  const double ours = median(times);
  state.SetBytesProcessed(int64_t(state.iterations() * st.bytes.size()));
  state.counters["packets_per_s"] = double(got) / ours;
  state.counters["peer_packets_per_s"] = double(py.packets) / py.seconds;
  state.counters["x_vs_python"] = (double(got) / ours) / (double(py.packets) / py.seconds);
  state.counters["packets"] = double(got);
  state.counters["sent"] = double(st.packets);
  state.counters["peer_packets"] = double(py.packets);
  state.counters["ns_per_packet"] = 1e9 * ours / double(got);
  state.counters["floor_ns_per_packet"] = 1e9 * (double(st.bytes.size()) / copy_bandwidth(st.bytes.size())) / double(got);
}
BENCHMARK(BM_ParseStream)->Unit(benchmark::kMillisecond)->UseRealTime();

}  // namespace

int main(int argc, char** argv) {
  plies::bench::help_if_asked(argc, argv,
      "bench_sensor_parse: parsing the ReSkin board's byte stream against the Python driver's parser on\n"
      "the same bytes, and the memcpy floor. Ratio: x_vs_python; floor_ns_per_packet.\n"
      "Settings (environment): PLIES_BENCH_PACKETS (400000).");
  bench_packets();
  plies::bench::peer_script("reskin_python_driver.py");
  return plies::bench::run_main(argc, argv, [] {
    if (g_stream_written) std::filesystem::remove(stream().path);
  });
}
