// bench_soak: the engine's soak (issue 20). A replay at 400 Hz on absolute
// deadlines for minutes on end, every model kind the engine runs, each
// loaded through the native model file (save, then Engine::open: what a
// controller runs), the other core kept busy. It reports, per kind: pushes,
// heap allocations inside push()/reset() after open (must be 0), push
// latency percentiles and deadline misses; and the process's resident
// memory sampled every second (first, last, max, least-squares slope).
//
//   build/bench/bench_soak                      # 10 minutes, every kind interleaved, --busy
//   build/bench/bench_soak --minutes 0.05       # a few seconds: the smoke run
//   build/bench/bench_soak --sequential --minutes 1 --json soak.json
//
// Not a Google Benchmark binary: a plain main (CLI11). No LibTorch: the deep
// models are native engine models with seeded random weights (latency and
// allocation do not depend on their values), the classical ones are fitted
// on the replayed recording.
//
// Allocation counting: this binary replaces malloc, calloc, realloc,
// posix_memalign, aligned_alloc and every global operator new with counting
// versions (as tests/infer/test_engine_alloc.cpp does). The count per kind
// is taken around each push() and reset() on the soak thread only (a
// thread-local counter), so bookkeeping (which makes none either: latency
// buffers are preallocated and touched, /proc is read with read(2), the
// progress line is written with write(2)) is not in it; the process-wide
// count over the whole loop is reported beside it.
#include <fcntl.h>
#include <pthread.h>
#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <sys/time.h>
#include <time.h>
#include <unistd.h>

#include <CLI/CLI.hpp>
#include <algorithm>
#include <atomic>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <new>
#include <nlohmann/json.hpp>
#include <string>
#include <thread>
#include <vector>

#include "datasets/importers.hpp"
#include "datasets/simulator.hpp"
#include "infer/classical.hpp"
#include "infer/deep_model.hpp"
#include "infer/engine.hpp"
#include "infer/realtime_loop.hpp"
#include "models/classical.hpp"
#include "models/scaler.hpp"
#include "models/spec.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/rng.hpp"

// The replacements pair malloc with free; GCC cannot see that through the
// inlined operators and warns at every delete.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"

// ---- counting allocator ---------------------------------------------------------
namespace {
std::atomic<long> g_allocs{0};   // every thread
thread_local long t_allocs = 0;  // this thread (trivial type: no TLS constructor, safe inside malloc)
inline void count_alloc() noexcept {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  ++t_allocs;
}
}  // namespace

extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);

void* malloc(std::size_t n) {
  count_alloc();
  return __libc_malloc(n);
}
void* calloc(std::size_t a, std::size_t b) {
  count_alloc();
  return __libc_calloc(a, b);
}
void* realloc(void* p, std::size_t n) {
  count_alloc();
  return __libc_realloc(p, n);
}
void free(void* p) { __libc_free(p); }
int posix_memalign(void** out, std::size_t align, std::size_t n) {
  count_alloc();
  *out = __libc_memalign(align, n);
  return *out ? 0 : ENOMEM;
}
void* aligned_alloc(std::size_t align, std::size_t n) {
  count_alloc();
  return __libc_memalign(align, n);
}
void* memalign(std::size_t align, std::size_t n) {
  count_alloc();
  return __libc_memalign(align, n);
}
}

void* operator new(std::size_t n) {
  count_alloc();
  if (void* p = __libc_malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void* operator new(std::size_t n, std::align_val_t a) {
  count_alloc();
  if (void* p = __libc_memalign(std::size_t(a), n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) { return operator new(n, a); }
void* operator new(std::size_t n, const std::nothrow_t&) noexcept {
  count_alloc();
  return __libc_malloc(n ? n : 1);
}
void* operator new[](std::size_t n, const std::nothrow_t&) noexcept {
  count_alloc();
  return __libc_malloc(n ? n : 1);
}
void operator delete(void* p) noexcept { __libc_free(p); }
void operator delete[](void* p) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::align_val_t) noexcept { __libc_free(p); }
void operator delete(void* p, std::size_t, std::align_val_t) noexcept { __libc_free(p); }
void operator delete[](void* p, std::size_t, std::align_val_t) noexcept { __libc_free(p); }

using namespace plies;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

volatile std::sig_atomic_t g_stop = 0;
void on_signal(int) { g_stop = 1; }

// ---- small system helpers (no allocation: used inside the loop) ------------------

long page_kib() {
  static const long k = sysconf(_SC_PAGESIZE) / 1024;
  return k;
}

// Reads a small /proc file into `buf` with open/read/close: no heap
// allocation, so the loop may call it. False on failure.
bool read_proc(const char* path, char (&buf)[128]) noexcept {
  const int fd = ::open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return false;
  const ssize_t n = ::read(fd, buf, sizeof buf - 1);
  ::close(fd);
  if (n <= 0) return false;
  buf[n] = 0;
  return true;
}

// Resident set size in KiB from /proc/self/statm (second field). -1 on failure.
long rss_kib() noexcept {
  char buf[128];
  if (!read_proc("/proc/self/statm", buf)) return -1;
  char* p = buf;
  std::strtol(p, &p, 10);                   // size
  const long res = std::strtol(p, &p, 10);  // resident
  return res * page_kib();
}

double loadavg1() noexcept {
  char buf[128];
  return read_proc("/proc/loadavg", buf) ? std::strtod(buf, nullptr) : -1;
}

// Writes a formatted line to stderr with write(2) (no stdio buffer, no allocation).
template <class... A>
void say(const char* fmt, A... a) noexcept {
  char buf[512];
  const int n = std::snprintf(buf, sizeof buf, fmt, a...);
  if (n > 0) {
    ssize_t w = ::write(2, buf, std::size_t(std::min(n, int(sizeof buf) - 1)));
    (void)w;
  }
}

bool pin_this_thread(int cpu) {
  cpu_set_t set;
  CPU_ZERO(&set);
  CPU_SET(cpu, &set);
  return sched_setaffinity(0, sizeof set, &set) == 0;  // 0: the calling thread
}

std::string cpu_model() {
  std::ifstream in("/proc/cpuinfo");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("model name", 0) == 0) {
      const auto p = line.find(':');
      return p == std::string::npos ? line : line.substr(p + 2);
    }
  return "?";
}

// ---- the busy core --------------------------------------------------------------

struct Busy {
  std::thread th;
  std::atomic<bool> stop{false};
  std::atomic<int> pinned{-1};  // -1 not yet, 0 failed, 1 ok
  std::atomic<int> on_cpu{-1};
  std::atomic<int> nice_ok{-1};
  std::atomic<unsigned long long> loops{0};

  void start(int cpu, int nice_value, bool memory) {
    th = std::thread([this, cpu, nice_value, memory] {
      pinned = cpu >= 0 && pin_this_thread(cpu) ? 1 : 0;
      nice_ok = setpriority(PRIO_PROCESS, id_t(::syscall(SYS_gettid)), nice_value) == 0 ? 1 : 0;
      on_cpu = sched_getcpu();
      // memory: stream over 64 MiB (evicts the shared cache, loads the memory bus).
      std::vector<uint64_t> buf(memory ? (64u << 20) / 8 : 0, 1);
      volatile uint64_t sink = 0;
      unsigned long long n = 0;
      while (!stop.load(std::memory_order_relaxed)) {
        if (memory) {
          uint64_t s = 0;
          for (std::size_t i = 0; i < buf.size(); i += 8) s += buf[i]++;
          sink = sink + s;
        } else {
          for (int i = 0; i < 100000; ++i) sink = sink + 1;
        }
        ++n;
      }
      loops = n;
    });
  }
  void finish() {
    if (!th.joinable()) return;
    stop = true;
    th.join();
  }
};

// ---- the replay -----------------------------------------------------------------

struct Replay {
  std::string source;  // what it is, for the report
  bool real = false;
  std::size_t C = 0, K = 0, N = 0, episodes = 0;
  std::vector<std::string> classes, channels;
  std::vector<float> X;          // [N, C] raw readings, episodes concatenated
  std::vector<uint8_t> reset_at; // [N] 1: reset() before pushing this reading (episode start, grasp onset)
  std::size_t resets_per_pass = 0;
  // Labelled readings for the classical fits.
  std::vector<float> labX;
  std::vector<int32_t> laby;
};

Replay make_replay(const Dataset& ds, const std::string& source, bool real) {
  Replay r;
  r.source = source;
  r.real = real;
  r.C = ds.num_channels();
  r.K = ds.num_classes();
  r.N = ds.num_readings();
  r.episodes = ds.num_episodes();
  r.classes = ds.classes;
  r.channels = ds.channels;
  r.X = ds.readings;
  r.reset_at.assign(r.N, 0);
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
    const auto lo = std::size_t(ds.episode_offsets[e]), hi = std::size_t(ds.episode_offsets[e + 1]);
    if (lo == hi) continue;
    r.reset_at[lo] = 1;                        // episode start
    r.reset_at[ds.labelled_range(e).first] = 1;  // grasp onset: the first labelled reading (plies run does the same)
    for (std::size_t i = lo; i < hi; ++i) {
      const int32_t y = ds.reading_label(i, e);
      if (y < 0) continue;
      r.labX.insert(r.labX.end(), ds.reading(i), ds.reading(i) + r.C);
      r.laby.push_back(y);
    }
  }
  for (auto f : r.reset_at) r.resets_per_pass += f;
  if (r.N == 0 || r.laby.empty()) throw Error(source + ": no readings (or no labelled readings) to replay");
  return r;
}

Replay load_replay(const std::string& what, uint64_t seed) {
  if (what == "eflesh") {
    const std::string dir = std::string(PLIES_DATA_DIR) + "/eflesh/slip";
    if (!fs::is_directory(dir))
      throw Error(dir + ": the eFlesh recordings are not unpacked (configure the build, or use --data sim)");
    CsvDirOptions o;
    o.labels_file = dir + "/labels.csv";
    o.label_column = "slip";
    o.channel_patterns = {"b1_*"};  // board 1: the eFlesh skin, 15 channels like one ReSkin
    o.rate_hz = 100;
    const Dataset ds = import_csv_dir(dir, o);
    return make_replay(ds,
                       "real: eFlesh slip recordings (" + dir + "), board 1 (15 channels), recorded at ~100 Hz, replayed at the soak's rate",
                       true);
  }
  if (what == "sim") {
    SimOptions o;
    o.seed = seed;
    o.progress = false;
    o.threads = 2;
    const Dataset ds = simulate_dataset(load_sim_config(), o);
    return make_replay(ds, "SIMULATED: plies simulate --seed " + std::to_string(seed) + " (gray towel, 400 Hz)", false);
  }
  const Dataset ds = read_dataset(what);
  return make_replay(ds, "file: " + what + " (" + ds.source + ")", !ds.is_simulated());
}

// ---- the models -----------------------------------------------------------------

struct Kind {
  std::string name, spec, path, note;
  bool deep = false;
  std::size_t train_readings = 0;  // classical
  std::size_t file_bytes = 0, weight_bytes = 0, streaming_window = 0;
  std::unique_ptr<Engine> eng;
  // Results.
  std::vector<uint32_t> lat;  // ns per push (preallocated, touched)
  std::size_t n = 0;          // pushes recorded
  uint64_t resets = 0, invalid = 0;
  long allocs_push = 0, allocs_reset = 0;
  // A loop of this kind alone, replayed from the measured times: each of its
  // ticks starts at max(release + the kernel's wake-up lateness, its previous
  // tick's end) and lasts this kind's push; a miss ends after the next release.
  uint64_t misses_alone = 0, miss_events_alone = 0;
  int64_t vdone = 0;
  bool vmissed = false;
  uint64_t over_period = 0;   // one push longer than the whole period
  int64_t reset_max_ns = 0;
  uint64_t label_sink = 0;
};

DeepArch reference_arch(DeepKind kind, int C, int K, int bilstm_window) {
  DeepArch a;
  a.kind = kind;
  a.channels = C;
  a.classes = K;
  // As models/deep_spec.cpp reads the SPEC (which lives beside LibTorch, so not linked here).
  a.hidden = 256;
  a.conv = a.has_conv() ? 4 : 0;
  a.kernel = a.has_conv() ? 5 : 1;
  a.layers = a.kind == DeepKind::Mlp || a.has_rnn() ? 2 : 0;
  a.window = a.bidirectional() ? bilstm_window : 1;
  a.dropout = 0;
  return a;
}

// The SPEC `plies train --model` would take for it.
std::string spec_of(const DeepArch& a) {
  std::string s = a.name() + ":";
  if (a.has_conv()) s += "conv=" + std::to_string(a.conv) + ",kernel=" + std::to_string(a.kernel) + ",";
  s += "hidden=" + std::to_string(a.hidden);
  if (a.kind == DeepKind::Mlp) s += ",layers=" + std::to_string(a.layers);
  if (a.has_rnn()) s += ",rnn=" + std::to_string(a.layers);
  if (a.bidirectional()) s += ",window=" + std::to_string(a.window);
  return s;
}

DeepModel random_deep_model(const DeepArch& a, const Replay& r, const Scaler& sc, uint64_t seed) {
  DeepModel m;
  m.arch = a;
  m.spec = a.name() + " (bench_soak: random weights)";
  m.classes = r.classes;
  m.channels = r.channels;
  m.scaler = sc;
  Rng rng(seed);
  for (const auto& [name, shape] : a.weight_shapes()) {
    std::size_t n = 1;
    for (auto s : shape) n *= std::size_t(s);
    const double fan_in = shape.size() >= 2 ? double(n / std::size_t(shape[0])) : double(a.hidden);
    const double lim = 1.0 / std::sqrt(fan_in);  // PyTorch's default init range
    auto& w = m.weights[name];
    w.resize(n);
    for (auto& v : w) v = float(rng.uniform(-lim, lim));
  }
  return m;
}

// Every n-th labelled reading so that at most `cap` remain.
void subsample(const Replay& r, std::size_t cap, std::vector<float>& X, std::vector<int32_t>& y) {
  const std::size_t n = r.laby.size();
  const std::size_t take = std::min(cap, n);
  X.resize(take * r.C);
  y.resize(take);
  for (std::size_t i = 0; i < take; ++i) {
    const std::size_t j = std::size_t(double(i) * double(n) / double(take));
    std::copy_n(r.labX.begin() + long(j * r.C), r.C, X.begin() + long(i * r.C));
    y[i] = r.laby[j];
  }
}

// ---- statistics -----------------------------------------------------------------

struct Pct {
  double p50 = 0, p99 = 0, p999 = 0, max = 0, mean = 0;  // us
};
Pct percentiles(std::vector<uint32_t> v) {  // a copy: sorted here, after the loop
  Pct p;
  if (v.empty()) return p;
  std::sort(v.begin(), v.end());
  auto at = [&](double q) {
    std::size_t k = std::size_t(std::ceil(q * double(v.size())));
    k = k == 0 ? 0 : k - 1;
    return double(v[std::min(k, v.size() - 1)]) * 1e-3;
  };
  double s = 0;
  for (auto x : v) s += double(x);
  p.p50 = at(0.50);
  p.p99 = at(0.99);
  p.p999 = at(0.999);
  p.max = double(v.back()) * 1e-3;
  p.mean = s / double(v.size()) * 1e-3;
  return p;
}
json pct_json(const Pct& p) {
  return {{"p50_us", p.p50}, {"p99_us", p.p99}, {"p999_us", p.p999}, {"max_us", p.max}, {"mean_us", p.mean}};
}

inline uint32_t sat32(int64_t ns) { return ns < 0 ? 0u : (ns > int64_t(UINT32_MAX) ? UINT32_MAX : uint32_t(ns)); }

struct RssSample {
  double t_s;
  long kib;
};

// Least-squares slope of kib against minutes.
double slope_kib_per_min(const std::vector<RssSample>& s) {
  if (s.size() < 2) return 0;
  double mt = 0, mk = 0;
  for (const auto& x : s) mt += x.t_s / 60.0, mk += double(x.kib);
  mt /= double(s.size());
  mk /= double(s.size());
  double num = 0, den = 0;
  for (const auto& x : s) {
    const double dt = x.t_s / 60.0 - mt;
    num += dt * (double(x.kib) - mk);
    den += dt * dt;
  }
  return den > 0 ? num / den : 0;
}

struct Phase {
  std::string name;             // "interleaved" or a kind
  std::vector<std::size_t> kinds;
  uint64_t planned_ticks = 0, ticks = 0, misses = 0, miss_events = 0;
  uint64_t backlog_ticks = 0;  // released while the previous tick still ran
  std::vector<uint32_t> work, response;  // per tick, ns
  double wall_s = 0;
  bool fell_behind = false, interrupted = false;
  long allocs_process = 0, allocs_thread = 0;  // over the whole loop, bookkeeping included
  rusage ru0{}, ru1{};
  double load0 = 0, load1 = 0;
};

struct Progress {
  bool tty = false;
  double every_s = 1;  // 0: no progress line (--quiet)
};

// One phase: `kinds` pushed one after another each tick (order rotated per
// tick), `ticks` ticks at `rate_hz` on absolute deadlines. Allocation-free.
void run_phase(Phase& ph, std::vector<Kind>& ks, const Replay& r, double rate_hz, uint64_t& replay_pos,
               std::vector<RssSample>& rss, std::size_t rss_cap, int64_t t_origin, const Progress& prog,
               double total_planned_s, double done_before_s) {
  const int64_t period = int64_t(std::llround(1e9 / rate_hz));
  const std::size_t nk = ph.kinds.size();
  Prediction pred;
  getrusage(RUSAGE_THREAD, &ph.ru0);
  ph.load0 = loadavg1();
  for (std::size_t ki : ph.kinds) ks[ki].vdone = 0, ks[ki].vmissed = false;
  const long g0 = g_allocs.load(), th0 = t_allocs;
  const int64_t start = monotonic_ns() + period;
  // --quiet: never (a huge every_s had overflowed int64 nanoseconds into a line every tick).
  int64_t next_rss = monotonic_ns(),
          next_prog = prog.every_s > 0 ? next_rss + int64_t(prog.every_s * 1e9) : std::numeric_limits<int64_t>::max();
  bool last_missed = false;
  for (uint64_t i = 0; i < ph.planned_ticks; ++i) {
    if (g_stop) {
      ph.interrupted = true;
      break;
    }
    const int64_t release = start + int64_t(i) * period;
    timespec ts{time_t(release / 1000000000LL), long(release % 1000000000LL)};
    const bool behind = monotonic_ns() >= release;  // the previous tick overran: no sleep, a backlog
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR && !g_stop) {
    }
    const int64_t wake = monotonic_ns();
    const int64_t late = wake - release;
    // The wake-up lateness a kind alone in the loop would see: the kernel's,
    // not the backlog the other kinds' pushes left (0 when no sleep was needed).
    const int64_t jitter = behind ? 0 : late;
    if (behind) ++ph.backlog_ticks;
    if (late > 10'000'000'000LL) {  // 10 s behind: the work per tick exceeds the period
      ph.fell_behind = true;
      break;
    }
    const std::size_t idx = std::size_t(replay_pos % r.N);
    const float* reading = r.X.data() + idx * r.C;
    const bool do_reset = r.reset_at[idx] != 0;
    const std::size_t first = std::size_t(i % nk);
    for (std::size_t j = 0; j < nk; ++j) {
      Kind& k = ks[ph.kinds[(first + j) % nk]];
      if (do_reset) {
        const long a0 = t_allocs;
        const int64_t r0 = monotonic_ns();
        k.eng->reset();
        const int64_t r1 = monotonic_ns();
        k.allocs_reset += t_allocs - a0;
        k.reset_max_ns = std::max(k.reset_max_ns, r1 - r0);
        ++k.resets;
      }
      const long a0 = t_allocs;
      const int64_t t0 = monotonic_ns();
      k.eng->push(reading, r.C, pred);
      const int64_t t1 = monotonic_ns();
      k.allocs_push += t_allocs - a0;
      const int64_t d = t1 - t0;
      if (k.n < k.lat.size()) k.lat[k.n++] = sat32(d);
      const int64_t vdone = std::max(release + jitter, k.vdone) + d;
      k.vdone = vdone;
      if (vdone > release + period) {
        ++k.misses_alone;
        if (!k.vmissed) ++k.miss_events_alone;
        k.vmissed = true;
      } else {
        k.vmissed = false;
      }
      if (d > period) ++k.over_period;
      if (!pred.valid) ++k.invalid;
      k.label_sink += uint64_t(pred.label + 1);
    }
    ++replay_pos;
    const int64_t done = monotonic_ns();
    ph.work[i] = sat32(done - wake);
    ph.response[i] = sat32(done - release);
    ++ph.ticks;
    if (done > release + period) {
      ++ph.misses;
      if (!last_missed) ++ph.miss_events;
      last_missed = true;
    } else {
      last_missed = false;
    }
    // Bookkeeping, outside the timed region.
    if (done >= next_rss) {
      if (rss.size() < rss_cap) rss.push_back({double(done - t_origin) * 1e-9, rss_kib()});  // capacity reserved
      next_rss += 1'000'000'000LL;
    }
    if (prog.every_s > 0 && done >= next_prog) {
      next_prog += int64_t(prog.every_s * 1e9);
      const double el = done_before_s + double(done - start) * 1e-9;
      say("%ssoak %s %6.0f/%.0f s  ticks %llu  misses %llu  rss %.1f MiB  load %.2f%s", prog.tty ? "\r" : "",
          ph.name.c_str(), el, total_planned_s, (unsigned long long)ph.ticks, (unsigned long long)ph.misses,
          double(rss.empty() ? 0 : rss.back().kib) / 1024.0, loadavg1(), prog.tty ? "   " : "\n");
    }
  }
  ph.wall_s = double(monotonic_ns() - start) * 1e-9;
  ph.allocs_process = g_allocs.load() - g0;
  ph.allocs_thread = t_allocs - th0;
  getrusage(RUSAGE_THREAD, &ph.ru1);
  ph.load1 = loadavg1();
  if (prog.tty) say("\n");
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{
      "bench_soak: the engine's soak (issue 20). Replays a recording at --rate Hz on absolute deadlines\n"
      "(clock_nanosleep TIMER_ABSTIME, CLOCK_MONOTONIC) through every engine model kind, each saved as a\n"
      "native model file and opened with Engine::open, with reset() at each episode start and grasp onset,\n"
      "cycling over the recording. Reports per kind: pushes, heap allocations inside push()/reset() after\n"
      "open (must be 0), push latency p50/p99/p99.9/max, deadline misses; and resident memory (/proc/self/statm)\n"
      "every second: first, last, max and the least-squares slope in KiB per minute.\n\n"
      "Modes. Default (interleaved): each tick pushes the tick's reading into every kind's engine, one after\n"
      "another (order rotated each tick) and times each push on its own, so in one run of --minutes every kind\n"
      "gets a full --minutes replay at --rate Hz, 'in turn' within each tick. A tick misses when all of its\n"
      "pushes end after the next release; per kind, misses* are those of a loop running that kind alone,\n"
      "replayed from its measured push times and the kernel's measured wake-up lateness. The kinds\n"
      "evict each other's weights from the caches, so pushes here are slower than alone.\n"
      "--sequential: each kind alone in the loop for --minutes, one after another (11 x --minutes in all):\n"
      "each kind's misses are its own.\n\n"
      "Models: knn (k=10, distance), svm (RBF, C=1), logreg, forest (100 trees), fitted on the replay's\n"
      "labelled readings (knn and logreg on up to 18,838, the deployed data set's size; svm and forest on up\n"
      "to 5,000); mlp, cnn, lstm, bilstm, gru, cnn-lstm, cnn-gru at the reference sizes (conv 4 x kernel 5,\n"
      "hidden 256, 2 layers) with SEEDED RANDOM WEIGHTS (latency and allocation do not depend on the values),\n"
      "fp32 unless --precision. bilstm is not causal: each push runs over its trailing window; at the\n"
      "reference window of 64 one fp32 push takes ~4 ms on this machine (bench_engine: 4.11 ms, more than the\n"
      "2.5 ms period of 400 Hz), so the soak runs it with --bilstm-window (default 8) and says so.\n\n"
      "--busy (default on): a spinner thread pinned to another core, and the soak thread pinned to --cpu; the\n"
      "report says whether each pinning held. On a loaded machine add --realtime (SCHED_FIFO + mlockall, as a\n"
      "controller runs): without it the soak thread shares its core fairly with other work, and the interleaved\n"
      "loop (~1.5 ms of work per 2.5 ms tick here) falls behind and stays behind.\n\n"
      "Exit status: 0; 1 when any allocation was counted inside push()/reset() or the loop fell 10 s behind its\n"
      "schedule (it then stops and reports what it has); 2 for a usage error.\n\n"
      "Examples:\n"
      "  bench_soak                                   10 minutes, every kind, other core busy\n"
      "  bench_soak --minutes 0.05                    a few seconds (the smoke run)\n"
      "  bench_soak --minutes 1 --json soak.json --kinds cnn-lstm,knn\n"
      "  bench_soak --sequential --minutes 2 --realtime"};
  double minutes = 10, rate = 400;
  bool sequential = false, busy = true, realtime = false, quiet = false;
  int cpu = -1, busy_nice = 19, bilstm_window = 8;
  std::string busy_kind = "spin", data = "eflesh", json_path, kinds_arg, precision = "fp32";
  uint64_t seed = 1;
  app.add_option("--minutes", minutes, "replay length in minutes (fractional: 0.05 is 3 s); per kind with --sequential")
      ->capture_default_str()->check(CLI::Number)->check(CLI::Range(0.0, 1e6));
  app.add_option("--rate", rate, "readings per second")->capture_default_str()->check(CLI::Number)->check(CLI::Range(1.0, 100000.0));
  app.add_flag("--sequential", sequential, "each kind alone for --minutes, one after another (default: interleaved)");
  app.add_flag("--busy,!--no-busy", busy, "keep another core busy with a pinned spinner (default on)");
  app.add_option("--busy-kind", busy_kind, "spin: an arithmetic loop; memory: streams over 64 MiB (loads the shared cache and memory)")
      ->capture_default_str()->check(CLI::IsMember({"spin", "memory"}));
  app.add_option("--busy-nice", busy_nice, "nice value of the spinner (19: it yields to anything else on that core)")
      ->capture_default_str()->check(CLI::Range(-20, 19));
  app.add_option("--cpu", cpu, "core of the soak thread (default: the first allowed core); the spinner takes another");
  app.add_flag("--realtime", realtime, "SCHED_FIFO 80 and mlockall for the soak thread (reported if refused)");
  app.add_option("--data", data, "eflesh (the real recordings, board 1), sim (simulated gray towel), or a plies dataset FILE.h5")
      ->capture_default_str();
  app.add_option("--kinds", kinds_arg, "comma-separated subset, e.g. cnn-lstm,knn (default: all eleven)");
  app.add_option("--precision", precision, "deep weights: fp32, bf16 or int8")->capture_default_str()
      ->check(CLI::IsMember({"fp32", "bf16", "int8"}));
  app.add_option("--bilstm-window", bilstm_window, "bilstm's trailing window (the reference size is 64; see above)")
      ->capture_default_str()->check(CLI::Range(2, 4096));
  app.add_option("--seed", seed, "random weights and simulation seed")->capture_default_str();
  app.add_option("--json", json_path, "also write every figure to this JSON file");
  app.add_flag("--quiet", quiet, "no progress line");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    const int rc = app.exit(e);  // prints the message (or the help)
    return rc == 0 ? 0 : 2;     // 2 for a usage error, as --help says (CLI11's own codes were 105, 109, ...)
  }

  try {
    std::signal(SIGINT, on_signal);
    std::signal(SIGTERM, on_signal);
    const auto cpus = allowed_cpus();
    if (cpu < 0) cpu = cpus.empty() ? 0 : cpus.front();
    int busy_cpu = -1;
    for (int c : cpus)
      if (c != cpu) {
        busy_cpu = c;
        break;
      }
    stream::Precision prec;
    stream::parse_precision(precision.c_str(), prec);

    const std::vector<std::string> all = {"knn", "svm", "logreg", "forest", "mlp", "cnn",
                                          "lstm", "bilstm", "gru", "cnn-lstm", "cnn-gru"};
    std::vector<std::string> chosen;
    if (kinds_arg.empty()) {
      chosen = all;
    } else {
      std::string cur;
      for (char ch : kinds_arg + ",") {
        if (ch == ',') {
          if (!cur.empty()) {
            if (std::find(all.begin(), all.end(), cur) == all.end())
              throw UsageError("--kinds: unknown kind '" + cur + "' (known: knn svm logreg forest mlp cnn lstm bilstm gru cnn-lstm cnn-gru)");
            chosen.push_back(cur);
          }
          cur.clear();
        } else {
          cur += ch;
        }
      }
      if (chosen.empty()) throw UsageError("--kinds: no kind given");
    }

    // ---- setup (allocates freely) ----
    const auto t_setup = std::chrono::steady_clock::now();
    say("bench_soak: loading the replay (%s) ...\n", data.c_str());
    const Replay r = load_replay(data, seed);
    say("bench_soak: %zu readings, %zu episodes, %zu channels, %zu classes; %s\n", r.N, r.episodes, r.C, r.K,
        r.source.c_str());
    const Scaler scaler = fit_scaler(r.labX.data(), r.laby.size(), r.C);

    const fs::path dir = fs::temp_directory_path() / ("plies_bench_soak_" + std::to_string(::getpid()));
    fs::create_directories(dir);
    struct Cleanup {
      fs::path d;
      ~Cleanup() {
        std::error_code ec;
        fs::remove_all(d, ec);
      }
    } cleanup{dir};

    std::vector<Kind> ks;
    EngineOptions eo;
    eo.precision = prec;
    for (const auto& name : chosen) {
      Kind k;
      k.name = name;
      DeepKind dk;
      if (parse_deep_kind(name, dk)) {
        const DeepArch a = reference_arch(dk, int(r.C), int(r.K), bilstm_window);
        k.deep = true;
        k.spec = spec_of(a);
        k.note = "random weights";
        if (a.bidirectional() && a.window != 64) k.note += ", window " + std::to_string(a.window) + " (reference 64)";
        k.path = (dir / (name + ".plies")).string();
        save_deep_model(random_deep_model(a, r, scaler, seed * 1000 + uint64_t(ks.size())), k.path);
      } else {
        static const std::pair<const char*, const char*> specs[] = {{"knn", "knn:k=10,weights=distance"},
                                                                    {"svm", "svm:C=1,gamma=scale"},
                                                                    {"logreg", "logreg:C=1"},
                                                                    {"forest", "forest:trees=100"}};
        for (const auto& [n, s] : specs)
          if (name == n) k.spec = s;
        const std::size_t cap = (name == "svm" || name == "forest") ? 5000 : 18838;
        std::vector<float> X, Z;
        std::vector<int32_t> y;
        subsample(r, cap, X, y);
        k.train_readings = y.size();
        ClassicalModel cm;
        cm.spec = k.spec;
        cm.classes = r.classes;
        cm.channels = r.channels;
        cm.scaler = fit_scaler(X.data(), y.size(), r.C);
        Z.resize(X.size());
        apply_scaler(cm.scaler, X.data(), y.size(), Z.data());
        say("bench_soak: fitting %s on %zu readings ...\n", k.spec.c_str(), y.size());
        cm.predictor = fit_classical(ModelSpec::parse(k.spec), Z.data(), y.data(), y.size(), r.C, r.K, seed, 2);
        k.note = "fitted on " + std::to_string(y.size()) + " readings of the replay";
        k.path = (dir / (name + ".plies")).string();
        save_classical_model(cm, k.path);
      }
      k.file_bytes = std::size_t(fs::file_size(k.path));
      EngineOptions keo = eo;  // --precision is for the deep kinds; a classical one runs exactly
      if (!k.deep) keo.precision = stream::Precision::F32;
      k.eng = std::make_unique<Engine>(Engine::open(k.path, keo));  // the controller's path: the file
      if (k.eng->channels() != r.C) throw Error(k.path + ": channel count differs from the replay's");
      k.weight_bytes = k.deep ? k.eng->model().weight_bytes() : 0;
      k.streaming_window = k.eng->streaming_window();
      ks.push_back(std::move(k));
    }
    const double setup_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t_setup).count();

    // Phases and preallocated, touched buffers.
    const uint64_t ticks_per_phase = uint64_t(std::llround(minutes * 60.0 * rate));
    std::vector<Phase> phases;
    if (sequential) {
      for (std::size_t i = 0; i < ks.size(); ++i) {
        Phase p;
        p.name = ks[i].name;
        p.kinds = {i};
        phases.push_back(std::move(p));
      }
    } else {
      Phase p;
      p.name = "interleaved";
      for (std::size_t i = 0; i < ks.size(); ++i) p.kinds.push_back(i);
      phases.push_back(std::move(p));
    }
    for (auto& p : phases) {
      p.planned_ticks = ticks_per_phase;
      p.work.assign(ticks_per_phase, 0);
      p.response.assign(ticks_per_phase, 0);
    }
    for (auto& k : ks) k.lat.assign(ticks_per_phase, 0);
    const double planned_s = double(ticks_per_phase) / rate * double(phases.size());
    std::vector<RssSample> rss;
    const std::size_t rss_cap = std::size_t(planned_s * 1.5) + 64;
    rss.reserve(rss_cap);

    // Pinning and the busy core.
    Busy spinner;
    std::string pin_report, rt_report = "not asked";
    const bool soak_pinned = pin_this_thread(cpu);
    if (busy) {
      if (busy_cpu >= 0) spinner.start(busy_cpu, busy_nice, busy_kind == "memory");
      else pin_report = "no other core allowed: no spinner; ";
      while (busy_cpu >= 0 && spinner.pinned.load() < 0) std::this_thread::sleep_for(std::chrono::milliseconds(1));
    }
    if (realtime) {
      const std::string f = realtime_setup(true, 80, cpu);
      rt_report = f.empty() ? "SCHED_FIFO 80 + mlockall granted" : "refused: " + f;
    }
    const int soak_on = sched_getcpu();
    pin_report += std::string("soak thread pinned to CPU ") + std::to_string(cpu) + (soak_pinned ? " (ok" : " (FAILED") +
                  ", running on " + std::to_string(soak_on) + ")";
    if (busy && busy_cpu >= 0)
      pin_report += std::string("; spinner (") + busy_kind + ", nice " + std::to_string(busy_nice) +
                    (spinner.nice_ok.load() == 1 ? "" : " REFUSED") + ") pinned to CPU " + std::to_string(busy_cpu) +
                    (spinner.pinned.load() == 1 ? " (ok" : " (FAILED") + ", running on " +
                    std::to_string(spinner.on_cpu.load()) + ")";
    if (!busy) pin_report += "; no spinner (--no-busy)";
    say("bench_soak: %zu kinds, setup %.1f s; %s; realtime: %s\n", ks.size(), setup_s, pin_report.c_str(),
        rt_report.c_str());
    say("bench_soak: %s, %.3g min at %.0f Hz = %llu ticks%s; deep weights are RANDOM\n",
        sequential ? "sequential" : "interleaved", minutes, rate, (unsigned long long)ticks_per_phase,
        sequential ? " per kind" : "");

    // ---- the soak (no allocation from here until the report) ----
    Progress prog;
    prog.tty = isatty(2) && !quiet;
    prog.every_s = quiet ? 0.0 : (prog.tty ? 1.0 : 30.0);
    const long rss_before = rss_kib();
    const int64_t t_origin = monotonic_ns();
    rss.push_back({0.0, rss_before});
    uint64_t replay_pos = 0;
    double done_s = 0;
    for (auto& p : phases) {
      for (std::size_t ki : p.kinds) ks[ki].n = 0;
      run_phase(p, ks, r, rate, replay_pos, rss, rss_cap, t_origin, prog, planned_s, done_s);
      done_s += p.wall_s;
      if (p.interrupted || p.fell_behind) break;
    }
    const int64_t t_end = monotonic_ns();
    if (rss.size() < rss_cap) rss.push_back({double(t_end - t_origin) * 1e-9, rss_kib()});
    spinner.finish();

    // ---- the report ----
    long rss_max = 0;
    for (const auto& s : rss) rss_max = std::max(rss_max, s.kib);
    const double slope = slope_kib_per_min(rss);
    // Slope over the second half alone (a warm-up step at the start does not hide a leak later).
    std::vector<RssSample> late_half;
    for (const auto& s : rss)
      if (s.t_s >= rss.back().t_s / 2) late_half.push_back(s);
    const double slope2 = slope_kib_per_min(late_half);

    long allocs_timed = 0;
    for (const auto& k : ks) allocs_timed += k.allocs_push + k.allocs_reset;
    bool incomplete = false;
    for (const auto& p : phases) incomplete |= p.ticks < p.planned_ticks;

    std::printf("\nbench_soak  %s  %s\n", sequential ? "sequential" : "interleaved", incomplete ? "(INCOMPLETE)" : "");
    std::printf("replay: %s; %zu readings in %zu episodes, cycled; reset() at each episode start and grasp onset\n",
                r.source.c_str(), r.N, r.episodes);
    std::printf("rate %.0f Hz (period %.0f us), %.4g min%s; %s; realtime: %s; machine: %s, %zu CPUs allowed\n", rate,
                1e6 / rate, minutes, sequential ? " per kind" : "", pin_report.c_str(), rt_report.c_str(),
                cpu_model().c_str(), cpus.size());
    std::printf("deep models: reference sizes, RANDOM weights (seed %llu), %s\n\n", (unsigned long long)seed,
                precision.c_str());
    std::printf("%-9s %9s %7s %9s %9s %9s %10s %9s %9s %8s %9s  %s\n", "kind", "pushes", "allocs", "p50 us", "p99 us",
                "p99.9 us", "max us", "mean us", "misses*", "stalls*", ">period", "model");
    json jk = json::array();
    for (const auto& k : ks) {
      const Pct p = percentiles(std::vector<uint32_t>(k.lat.begin(), k.lat.begin() + long(k.n)));
      std::printf("%-9s %9zu %7ld %9.1f %9.1f %9.1f %10.1f %9.1f %9llu %8llu %9llu  %s, %s\n", k.name.c_str(), k.n,
                  k.allocs_push + k.allocs_reset, p.p50, p.p99, p.p999, p.max, p.mean,
                  (unsigned long long)k.misses_alone, (unsigned long long)k.miss_events_alone,
                  (unsigned long long)k.over_period, k.spec.c_str(), k.note.c_str());
      json j = {{"kind", k.name},
                {"spec", k.spec},
                {"note", k.note},
                {"deep", k.deep},
                {"random_weights", k.deep},
                {"file_bytes", k.file_bytes},
                {"weight_bytes", k.weight_bytes},
                {"streaming_window", k.streaming_window},
                {"pushes", k.n},
                {"resets", k.resets},
                {"invalid_predictions", k.invalid},
                {"allocations_in_push", k.allocs_push},
                {"allocations_in_reset", k.allocs_reset},
                {"latency", pct_json(p)},
                {"reset_max_us", double(k.reset_max_ns) * 1e-3},
                {"misses_alone", k.misses_alone},
                {"miss_events_alone", k.miss_events_alone},
                {"pushes_over_period", k.over_period}};
      if (!k.deep) j["train_readings"] = k.train_readings;
      jk.push_back(j);
    }
    std::printf("  allocs: heap allocations inside push() and reset() after open, on the soak thread (must be 0)\n");
    std::printf("  misses*, stalls*: deadline misses (and runs of them) of a loop running this kind alone, replayed from\n"
                "           the measured push times and the kernel's wake-up lateness (the same as the tick's in --sequential);\n"
                "  >period: one push longer than the whole period\n\n");

    json jp = json::array();
    for (const auto& p : phases) {
      if (p.ticks == 0 && &p != &phases.front()) continue;
      const Pct w = percentiles(std::vector<uint32_t>(p.work.begin(), p.work.begin() + long(p.ticks)));
      const Pct rs = percentiles(std::vector<uint32_t>(p.response.begin(), p.response.begin() + long(p.ticks)));
      const long minflt = p.ru1.ru_minflt - p.ru0.ru_minflt, majflt = p.ru1.ru_majflt - p.ru0.ru_majflt;
      const long nvcsw = p.ru1.ru_nvcsw - p.ru0.ru_nvcsw, nivcsw = p.ru1.ru_nivcsw - p.ru0.ru_nivcsw;
      std::printf("tick [%s]: %llu of %llu ticks in %.1f s; deadline misses %llu (%.3f %%) in %llu stalls; %llu ticks started late on a backlog%s%s\n",
                  p.name.c_str(), (unsigned long long)p.ticks, (unsigned long long)p.planned_ticks, p.wall_s,
                  (unsigned long long)p.misses, p.ticks ? 100.0 * double(p.misses) / double(p.ticks) : 0.0,
                  (unsigned long long)p.miss_events, (unsigned long long)p.backlog_ticks, p.fell_behind ? "; STOPPED: fell 10 s behind schedule" : "",
                  p.interrupted ? "; interrupted" : "");
      std::printf("  work (all pushes of a tick) p50 %.1f  p99 %.1f  p99.9 %.1f  max %.1f us; response (release to done) p50 %.1f  p99 %.1f  p99.9 %.1f  max %.1f us\n",
                  w.p50, w.p99, w.p999, w.max, rs.p50, rs.p99, rs.p999, rs.max);
      std::printf("  loop: %ld allocations process-wide (%ld on the soak thread, bookkeeping included); %ld minor / %ld major page faults; %ld voluntary / %ld involuntary context switches; load average %.2f -> %.2f\n",
                  p.allocs_process, p.allocs_thread, minflt, majflt, nvcsw, nivcsw, p.load0, p.load1);
      jp.push_back({{"name", p.name},
                    {"planned_ticks", p.planned_ticks},
                    {"ticks", p.ticks},
                    {"wall_s", p.wall_s},
                    {"misses", p.misses},
                    {"miss_events", p.miss_events},
                    {"backlog_ticks", p.backlog_ticks},
                    {"fell_behind", p.fell_behind},
                    {"interrupted", p.interrupted},
                    {"work", pct_json(w)},
                    {"response", pct_json(rs)},
                    {"allocations_process_loop", p.allocs_process},
                    {"allocations_thread_loop", p.allocs_thread},
                    {"minor_faults", minflt},
                    {"major_faults", majflt},
                    {"voluntary_ctx_switches", nvcsw},
                    {"involuntary_ctx_switches", nivcsw},
                    {"loadavg_start", p.load0},
                    {"loadavg_end", p.load1}});
    }
    const long rss_first = rss.front().kib, rss_last = rss.back().kib;
    std::printf("\nresident memory: %zu samples over %.1f s: first %ld KiB, last %ld KiB, max %ld KiB; slope %+.2f KiB/min (second half %+.2f KiB/min)\n",
                rss.size(), rss.back().t_s, rss_first, rss_last, rss_max, slope, slope2);
    std::printf("allocations in push/reset after open, all kinds: %ld%s\n", allocs_timed, allocs_timed ? "  <-- NOT ZERO" : "");
    std::printf("spinner: %s\n", busy ? (std::to_string(spinner.loops.load()) + " passes").c_str() : "off");

    if (!json_path.empty()) {
      json js;
      js["tool"] = "bench_soak";
      js["mode"] = sequential ? "sequential" : "interleaved";
      js["minutes"] = minutes;
      js["rate_hz"] = rate;
      js["planned_ticks_per_phase"] = ticks_per_phase;
      js["replay"] = {{"source", r.source}, {"real", r.real}, {"readings", r.N}, {"episodes", r.episodes},
                      {"channels", r.C}, {"classes", r.K}, {"resets_per_pass", r.resets_per_pass}};
      js["deep_weights"] = "random (seeded), reference sizes";
      js["precision"] = precision;
      js["bilstm_window"] = bilstm_window;
      js["seed"] = seed;
      js["pinning"] = pin_report;
      js["soak_pinned"] = soak_pinned;
      js["busy"] = {{"on", busy}, {"kind", busy_kind}, {"nice", busy_nice}, {"cpu", busy_cpu},
                    {"pinned", spinner.pinned.load() == 1}, {"passes", spinner.loops.load()}};
      js["realtime"] = rt_report;
      js["machine"] = {{"cpu_model", cpu_model()}, {"cpus_allowed", cpus.size()}};
      js["setup_s"] = setup_s;
      js["kinds"] = jk;
      js["phases"] = jp;
      json samples = json::array();
      for (const auto& s : rss) samples.push_back({s.t_s, s.kib});
      js["rss"] = {{"first_kib", rss_first},      {"last_kib", rss_last}, {"max_kib", rss_max},
                   {"slope_kib_per_min", slope},  {"slope_second_half_kib_per_min", slope2},
                   {"samples_t_s_kib", samples}};
      js["allocations_in_push_reset"] = allocs_timed;
      js["complete"] = !incomplete;
      std::ofstream out(json_path);
      out << js.dump(1) << "\n";
      if (!out) throw Error(json_path + ": cannot write");
    }
    for (const auto& p : phases)
      if (p.fell_behind) return 1;
    return allocs_timed == 0 ? 0 : 1;
  } catch (const UsageError& e) {
    std::fprintf(stderr, "bench_soak: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "bench_soak: %s\n", e.what());
    return 1;
  }
}
