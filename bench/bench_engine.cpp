// Engine latency per reading (one push at batch 1) for every model at the
// reference sizes, against LibTorch's TorchScript step() on the same model
// and weights, measured in the same run, and against the floor.
//
//   bench_engine [--benchmark_filter=cnn_lstm] [--benchmark_repetitions=3]
//
// Deep models: conv 4 (kernel 5), hidden 256, 2 recurrent layers, 15 channels,
// 4 classes, random weights (latency does not depend on their values).
//   BM_LibTorchStep/<model>  torch::jit::load of export_torchscript's file,
//                            step(reading, state) per reading, 1 intra-op thread
//   BM_EnginePush/<model>/<precision>   plies::Engine::push
// Counters: us_per_reading (wall-clock mean), best_us (best mean over chunks of 32
// readings: these shared machines give the core away; ratios use best_us on
// both sides, as the floor's bandwidth is a best-of); on the engine rows weight_MB (bytes one push
// streams), bw_GBps (read bandwidth measured here over a buffer of that
// size), floor_us = weight bytes / bw, x_floor = time / floor (1 = at the
// floor), libtorch_us and x_vs_libtorch (> 1: the engine is faster).
// Classical: kNN (k=10, distance weights) over 18,838 and 1,000,000
// simulated readings, logistic regression and a 100-tree forest; the kNN floor
// is the brute force's bytes per query / bw.
#if defined(__GNUC__) && !defined(__clang__)
// GCC 12's AVX-512 intrinsics make "undefined" vectors as `__m512 __Y = __Y;`,
// which -Wmaybe-uninitialized then reports in every function using them.
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#pragma GCC diagnostic ignored "-Wuninitialized"
// The counting operator new below is malloc-backed, so free() is its delete.
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
#endif
#include <benchmark/benchmark.h>
#include <torch/script.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <new>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <immintrin.h>
#include <cstdlib>
#include <map>

#include "bench/bench_util.hpp"
#include "datasets/simulator.hpp"
#include "infer/engine.hpp"
#include "models/classical.hpp"
#include "models/deep_spec.hpp"
#include "models/scaler.hpp"
#include "src/hdf5_store.hpp"
#include "src/rng.hpp"
#include "train/cv.hpp"
#include "train/deep_trainer.hpp"
#include "train/torchscript_export.hpp"

// Counts operator new calls, so the engine rows can show `heap_allocs` = 0
// inside the timed loop (tests/infer/test_engine_alloc.cpp also counts malloc).
static std::atomic<long> g_news{0};
void* operator new(std::size_t n) {
  g_news.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }

using namespace plies;
namespace fs = std::filesystem;

namespace {

constexpr int kC = 15, kK = 4;

fs::path tmpdir() {
  auto d = fs::temp_directory_path() / ("plies_bench_engine_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

DeepArch reference_arch(DeepKind kind) {
  DeepArch a;
  a.kind = kind;
  a.channels = kC;
  a.classes = kK;
  a.conv = 4;
  a.kernel = 5;
  a.hidden = 256;
  a.layers = 2;
  a.window = 64;
  a.dropout = 0;
  return a;
}

DeepModel random_model(const DeepArch& a) {
  DeepModel m;
  m.arch = a;
  m.spec = a.name();
  // The simulator's class names, so a model kept by PLIES_BENCH_SAVE_DIR
  // replays simulated data (`plies run --replay`); "1 layers" was refused.
  for (int k = 0; k < a.classes; ++k) m.classes.push_back(std::to_string(k) + (k == 1 ? " layer" : " layers"));
  for (int c = 0; c < a.channels; ++c) m.channels.push_back("m" + std::to_string(c / 3) + "_" + "xyz"[c % 3]);
  m.scaler.mean.assign(std::size_t(a.channels), 1000.0f);
  m.scaler.scale.assign(std::size_t(a.channels), 30.0f);
  Rng rng(1);
  for (const auto& [name, shape] : a.weight_shapes()) {
    std::size_t n = 1;
    for (auto s : shape) n *= std::size_t(s);
    const double r = 1.0 / std::sqrt(double(shape.size() >= 2 ? n / std::size_t(shape[0]) : 256));
    auto& w = m.weights[name];
    w.resize(n);
    for (auto& v : w) v = float(rng.uniform(-r, r));
  }
  return m;
}

std::vector<float> raw_readings(std::size_t n) {
  Rng rng(2);
  std::vector<float> v(n * kC);
  for (auto& x : v) x = float(rng.normal(1000.0, 30.0));
  return v;
}

// Read bandwidth (bytes/s) over a buffer of `bytes`, best of several passes:
// the rate at which one core can stream that working set (cache or DRAM).
double read_bandwidth(std::size_t bytes) {
  const std::size_t n = stream::round_up(std::max<std::size_t>(bytes / 4, 1024), 64);
  stream::Aligned<float> buf(n);
  for (std::size_t i = 0; i < n; ++i) buf[i] = float(i % 7);
  double best = 0;
  for (int rep = 0; rep < 200; ++rep) {
    const auto t0 = std::chrono::steady_clock::now();
    __m512 a0 = _mm512_setzero_ps(), a1 = a0, a2 = a0, a3 = a0;
    for (std::size_t i = 0; i < n; i += 64) {
      a0 = _mm512_add_ps(a0, _mm512_load_ps(buf.data() + i));
      a1 = _mm512_add_ps(a1, _mm512_load_ps(buf.data() + i + 16));
      a2 = _mm512_add_ps(a2, _mm512_load_ps(buf.data() + i + 32));
      a3 = _mm512_add_ps(a3, _mm512_load_ps(buf.data() + i + 48));
    }
    float s = _mm512_reduce_add_ps(_mm512_add_ps(_mm512_add_ps(a0, a1), _mm512_add_ps(a2, a3)));
    benchmark::DoNotOptimize(s);
    const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    best = std::max(best, double(n * 4) / dt);
  }
  return best;
}

std::map<std::string, double> g_libtorch_us;  // model name -> best us per step, this run

// Per-iteration time as the best mean over chunks of 32 iterations: on these
// shared 2-core machines the mean includes time the core was given to
// others; the best chunk is the kernel's own speed (the floor is a best-of too).
class BestChunk {
 public:
  void tick() {
    if (++n_ % 32 == 0) {
      const auto now = std::chrono::steady_clock::now();
      best_ = std::min(best_, std::chrono::duration<double, std::micro>(now - t0_).count() / 32.0);
      t0_ = now;
    }
  }
  // Fewer than 32 iterations (a slow model, a short --benchmark_min_time)
  // leave no whole chunk: the mean of those so far (best_us had read 1e300).
  double best_us() const {
    if (n_ >= 32 || n_ == 0) return n_ ? best_ : 0.0;
    return std::chrono::duration<double, std::micro>(std::chrono::steady_clock::now() - t0_).count() / double(n_);
  }

 private:
  std::size_t n_ = 0;
  std::chrono::steady_clock::time_point t0_ = std::chrono::steady_clock::now();
  double best_ = 1e300;
};  // model name -> us per step, this run

// Readings per second and wall-clock us per reading of the loop begun at t0.
void per_reading(benchmark::State& state, std::chrono::steady_clock::time_point t0) {
  bench::us_per_reading(state, t0);
  state.SetItemsProcessed(int64_t(state.iterations()));
}

void BM_LibTorchStep(benchmark::State& state, DeepKind kind) {
  set_torch_threads(1);
  const auto a = reference_arch(kind);
  const auto m = random_model(a);
  const auto pt = (tmpdir() / (a.name() + ".pt")).string();
  export_torchscript(m, pt);
  auto mod = torch::jit::load(pt);
  torch::NoGradGuard ng;
  auto step = mod.get_method("step");
  const auto raw = raw_readings(512);
  auto X = torch::from_blob(const_cast<float*>(raw.data()), {512, kC}).clone();
  std::vector<torch::Tensor> rows;
  for (int64_t i = 0; i < 512; ++i) rows.push_back(X[i].contiguous());
  c10::IValue st = mod.get_method("init_state")({});
  std::size_t i = 0;
  BestChunk best;
  const auto t0 = std::chrono::steady_clock::now();
  for (auto _ : state) {
    auto out = step({rows[i++ % rows.size()], st}).toTuple();
    st = out->elements()[1];
    benchmark::DoNotOptimize(out);
    best.tick();
  }
  g_libtorch_us[a.name()] = best.best_us();
  per_reading(state, t0);
  state.counters["best_us"] = best.best_us();
}

void BM_EnginePush(benchmark::State& state, DeepKind kind, stream::Precision p) {
  const auto a = reference_arch(kind);
  const auto path = (tmpdir() / (a.name() + ".plies")).string();
  save_deep_model(random_model(a), path);
  if (const char* dir = std::getenv("PLIES_BENCH_SAVE_DIR")) {  // keep the model, e.g. for plies run
    std::error_code ec;
    fs::copy_file(path, fs::path(dir) / (a.name() + "_random.plies"), fs::copy_options::overwrite_existing, ec);
    if (ec) bench::usage_error(std::string("PLIES_BENCH_SAVE_DIR: cannot write ") + dir + "/" + a.name() +
                               "_random.plies (" + ec.message() + ")");
  }
  Engine eng = Engine::open(path, {p});
  const auto raw = raw_readings(512);
  Prediction pr;
  std::size_t i = 0;
  for (int w = 0; w < 200; ++w) eng.push(raw.data() + (i++ % 512) * kC, pr);  // warm caches
  const double bytes = double(eng.model().weight_bytes());
  const double bw = read_bandwidth(std::size_t(bytes));
  BestChunk best;
  const long news0 = g_news.load();
  const auto t0 = std::chrono::steady_clock::now();
  for (auto _ : state) {
    eng.push(raw.data() + (i++ % 512) * kC, pr);
    benchmark::DoNotOptimize(pr);
    best.tick();
  }
  state.counters["heap_allocs"] = double(g_news.load() - news0);
  const double us = best.best_us();
  // bilstm reads each direction's W_ih once a push (the window's input
  // projections in one pass) and its W_hh once per reading of the trailing
  // window (the last layer's reverse direction once).
  double streamed = bytes;
  if (a.bidirectional()) {
    const auto& mm = eng.model();
    const double W = double(a.window);
    streamed = double(mm.head.weight_bytes());
    for (std::size_t l = 0; l < mm.rnn.size(); ++l) {
      const auto& r = mm.rnn[l];
      streamed += double(r.ih_window.weight_bytes() + r.rev_ih_window.weight_bytes()) + double(r.hh.weight_bytes()) * W +
                  double(r.rev_hh.weight_bytes()) * (l + 1 == mm.rnn.size() ? 1.0 : W);
    }
  }
  const double floor_us = streamed / bw * 1e6;
  per_reading(state, t0);
  state.counters["weight_MB"] = bytes / 1e6;
  state.counters["bw_GBps"] = bw / 1e9;
  state.counters["floor_us"] = floor_us;
  state.counters["best_us"] = us;
  state.counters["x_floor"] = us / floor_us;
  // The peer's time comes from BM_LibTorchStep of this model earlier in the
  // same process; without it (a filter, random interleaving) the label says so.
  const auto it = g_libtorch_us.find(a.name());
  if (it != g_libtorch_us.end()) {
    state.counters["libtorch_us"] = it->second;
    state.counters["x_vs_libtorch"] = it->second / us;
  }
  state.SetLabel(std::string(stream::precision_name(p)) + (stream::have_avx512() ? " avx512" : " portable") +
                 (it == g_libtorch_us.end() ? ", no x_vs_libtorch: BM_LibTorchStep/" + a.name() + " did not run before" : ""));
}

// ---- classical ------------------------------------------------------------------

struct Classical {
  std::vector<float> X, Q;  // training readings (raw) [n, C], queries (raw) [m, C]
  std::vector<int32_t> y;
  std::size_t n = 0, m = 0;
};

const Classical& simulated(std::size_t n) {
  static std::map<std::size_t, std::unique_ptr<Classical>> cache;
  auto& f = cache[n];
  if (f) return *f;
  f = std::make_unique<Classical>();
  auto gather = [](uint64_t seed, int epc) {
    SimOptions opt;
    opt.seed = seed;
    opt.episodes_per_class = epc;
    opt.progress = false;
    const Dataset ds = simulate_dataset(load_sim_config(), opt);
    std::vector<std::size_t> all(ds.num_episodes());
    for (std::size_t e = 0; e < all.size(); ++e) all[e] = e;
    return gather_readings(ds, all);
  };
  ReadingSet tr = gather(1, n > 100000 ? int(n / 350 / 4 + 8) : 0), te = gather(2, 0);
  f->n = std::min(n, tr.size());
  f->m = 2000;
  for (std::size_t i = 0; i < f->m; ++i) {
    const std::size_t r = i * (te.size() / f->m);
    f->Q.insert(f->Q.end(), te.X.begin() + long(r * kC), te.X.begin() + long((r + 1) * kC));
  }
  f->X.resize(f->n * kC);
  f->y.resize(f->n);
  for (std::size_t i = 0; i < f->n; ++i) {
    const std::size_t r = std::size_t(double(i) * double(tr.size()) / double(f->n));
    std::copy_n(tr.X.begin() + long(r * kC), kC, f->X.begin() + long(i * kC));
    f->y[i] = tr.y[r];
  }
  return *f;
}

void BM_EngineClassical(benchmark::State& state, const char* spec, bool proba = true) {
  const Classical& f = simulated(std::size_t(state.range(0)));
  ClassicalModel cm;
  cm.spec = spec;
  for (int k = 0; k < kK; ++k) cm.classes.push_back(std::to_string(k) + " layers");
  for (int c = 0; c < kC; ++c) cm.channels.push_back("m" + std::to_string(c / 3) + "_" + "xyz"[c % 3]);
  cm.scaler = fit_scaler(f.X.data(), f.n, kC);
  std::vector<float> Z(f.X.size());
  apply_scaler(cm.scaler, f.X.data(), f.n, Z.data());
  cm.predictor = fit_classical(ModelSpec::parse(spec), Z.data(), f.y.data(), f.n, kC, kK, 1, 2);
  const auto path = (tmpdir() / (cm.predictor->kind() + "_" + std::to_string(f.n) + ".plies")).string();
  save_classical_model(cm, path);
  EngineOptions eo;
  eo.classical_proba = proba;
  Engine eng = Engine::open(path, eo);
  Prediction pr;
  std::size_t i = 0;
  const long news0 = g_news.load();
  const auto t0 = std::chrono::steady_clock::now();
  for (auto _ : state) {
    eng.push(f.Q.data() + (i++ % f.m) * kC, pr);
    benchmark::DoNotOptimize(pr);
  }
  state.counters["heap_allocs"] = double(g_news.load() - news0);
  per_reading(state, t0);
  if (std::string(spec).rfind("knn", 0) == 0) {
    const double bytes = double(f.n * kC * 4);
    state.counters["floor_us"] = bytes / read_bandwidth(std::size_t(bytes)) * 1e6;
  }
  state.counters["train_readings"] = double(f.n);
}

#define PLIES_DEEP(name, kind)                                                                                    \
  BENCHMARK_CAPTURE(BM_LibTorchStep, name, kind)->Unit(benchmark::kMicrosecond)->MinTime(1.0);                    \
  BENCHMARK_CAPTURE(BM_EnginePush, name##_fp32, kind, stream::Precision::F32)->Unit(benchmark::kMicrosecond);     \
  BENCHMARK_CAPTURE(BM_EnginePush, name##_bf16, kind, stream::Precision::BF16)->Unit(benchmark::kMicrosecond);    \
  BENCHMARK_CAPTURE(BM_EnginePush, name##_int8, kind, stream::Precision::I8)->Unit(benchmark::kMicrosecond);

PLIES_DEEP(cnn_lstm, DeepKind::CnnLstm)
PLIES_DEEP(cnn_gru, DeepKind::CnnGru)
PLIES_DEEP(lstm, DeepKind::Lstm)
PLIES_DEEP(gru, DeepKind::Gru)
PLIES_DEEP(cnn, DeepKind::Cnn)
PLIES_DEEP(mlp, DeepKind::Mlp)
PLIES_DEEP(bilstm, DeepKind::BiLstm)

BENCHMARK_CAPTURE(BM_EngineClassical, knn, "knn:k=10,weights=distance")
    ->Arg(18838)->Arg(1000000)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_EngineClassical, knn_label_only, "knn:k=10,weights=distance", false)
    ->Arg(18838)->Arg(1000000)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_EngineClassical, logreg, "logreg")->Arg(18838)->Unit(benchmark::kMicrosecond);
BENCHMARK_CAPTURE(BM_EngineClassical, forest, "forest:trees=100")->Arg(18838)->Unit(benchmark::kMicrosecond);


// ---- reduced precision: accuracy change on simulated data ------------------------

// Trains a cnn-lstm (PLIES_BENCH_ACC_SPEC, default conv 4, hidden 64, 2 layers;
// PLIES_BENCH_ACC_EPOCHS, default 6) on 4 of every 5 episodes of a simulated
// dataset, then streams the held-out episodes from grasp onset through the
// fp32, bf16 and int8 engines. Counters: reading-level accuracy per precision,
// agreement of each reduced precision's labels with fp32's, max |logit diff|.
// PLIES_BENCH_ACC_DATA=FILE.h5 uses those recordings instead (real data: the
// same split, 4 of every 5 episodes to train; e.g. the Japanese vowels, see
// bench/README.md);
// PLIES_BENCH_MODEL_OUT=FILE keeps the trained model (for plies run);
// PLIES_BENCH_SAVE_DIR=DIR keeps the random reference-size models as DIR/<arch>_random.plies.
void BM_PrecisionAccuracy(benchmark::State& state) {
  const char* spec_env = std::getenv("PLIES_BENCH_ACC_SPEC");
  const std::string spec_text = spec_env ? spec_env : "cnn-lstm:conv=4,hidden=64,rnn=2";
  const char* data_env = std::getenv("PLIES_BENCH_ACC_DATA");
  SimOptions so;
  so.seed = 3;
  so.progress = false;
  const Dataset ds = data_env ? read_dataset(data_env) : simulate_dataset(load_sim_config(), so);
  std::vector<std::size_t> train, test;
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) (e % 5 == 4 ? test : train).push_back(e);
  const auto spec = ModelSpec::parse(spec_text);
  const auto arch = deep_arch_from_spec(spec, int(ds.num_channels()), int(ds.num_classes()));
  DeepTrainOptions o;
  o.epochs = int(bench::env_whole("PLIES_BENCH_ACC_EPOCHS", 6, 1, 100000));
  o.threads = 2;
  o.progress = false;
  o.seed = 1;
  const DeepModel m = train_deep(ds, train, arch, o, spec.str());
  const auto path = (tmpdir() / "acc_model.plies").string();
  save_deep_model(m, path);
  if (const char* out = std::getenv("PLIES_BENCH_MODEL_OUT")) save_deep_model(m, out);
  const stream::Precision precs[] = {stream::Precision::F32, stream::Precision::BF16, stream::Precision::I8};
  std::vector<int> fp32_labels;
  std::vector<float> fp32_logits;
  for (auto _ : state) {
    for (auto p : precs) {
      Engine eng = Engine::open(path, {p});
      Prediction pr;
      std::size_t n = 0, correct = 0, agree = 0, j = 0;
      float max_diff = 0;
      for (std::size_t e : test) {
        const auto hi = std::size_t(ds.episode_offsets[e + 1]);
        const std::size_t onset = ds.labelled_range(e).first;
        eng.reset();
        for (std::size_t i = onset; i < hi; ++i) {
          eng.push(ds.reading(i), pr);
          if (ds.reading_label(i, e) < 0) continue;
          ++n;
          correct += pr.label == ds.reading_label(i, e);
          if (p == stream::Precision::F32) {
            fp32_labels.push_back(pr.label);
            fp32_logits.insert(fp32_logits.end(), eng.logits(), eng.logits() + eng.classes());
          } else {
            agree += pr.label == fp32_labels[j];
            for (std::size_t k = 0; k < eng.classes(); ++k)
              max_diff = std::max(max_diff, std::fabs(eng.logits()[k] - fp32_logits[j * eng.classes() + k]));
          }
          ++j;
        }
      }
      const std::string name = stream::precision_name(p);
      state.counters["acc_" + name] = double(correct) / double(n);
      if (p != stream::Precision::F32) {
        state.counters["agree_" + name] = double(agree) / double(n);
        state.counters["maxdiff_" + name] = max_diff;
      }
      state.counters["test_readings"] = double(n);
    }
  }
  state.SetLabel(spec.str() + ", " + std::to_string(o.epochs) + " epochs, " + std::to_string(train.size()) +
                 " train / " + std::to_string(test.size()) + " test episodes of " +
                 (data_env ? std::string(data_env) + " (real)" : std::string("simulated data")));
}
BENCHMARK(BM_PrecisionAccuracy)->Iterations(1)->Unit(benchmark::kSecond);

}  // namespace

int main(int argc, char** argv) {
  plies::bench::help_if_asked(argc, argv,
      "bench_engine: engine latency per reading (one push, batch 1) of every model at the reference sizes,\n"
      "against LibTorch's TorchScript step() on the same weights, and the floor. Ratios: x_vs_libtorch\n"
      "(BM_LibTorchStep/<model> must run earlier in the same run), x_floor.\n"
      "Settings (environment): PLIES_BENCH_ACC_DATA, PLIES_BENCH_ACC_SPEC, PLIES_BENCH_ACC_EPOCHS (6): the\n"
      "precision benchmark's training; PLIES_BENCH_SAVE_DIR: write the models there; PLIES_BENCH_MODEL_OUT.");
  std::error_code ec;
  if (const char* dir = std::getenv("PLIES_BENCH_SAVE_DIR"); dir && !fs::is_directory(dir, ec))
    bench::usage_error(std::string("PLIES_BENCH_SAVE_DIR: ") + dir + " is not a folder");
  bench::env_whole("PLIES_BENCH_ACC_EPOCHS", 6, 1, 100000);
  return bench::run_main(argc, argv, [] {
    std::error_code ec;
    fs::remove_all(fs::temp_directory_path() / ("plies_bench_engine_" + std::to_string(::getpid())), ec);
  });
}
