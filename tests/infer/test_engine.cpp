// The engine without LibTorch: fast kernels equal their references, the
// streaming contract (reset, bad readings, wrong width, shared weights),
// reduced precision stays close, the vote helper, the C API, and classical
// engines predict exactly what the train-side models predict.
#include <gtest/gtest.h>
#include <pthread.h>
#include <unistd.h>

#include <cmath>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>

#include "infer/engine.hpp"
#include "infer/plies_infer.h"
#include "infer/vote.hpp"
#include "models/classical.hpp"
#include "models/scaler.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "tests/cli/cli_test_util.hpp"
#include "tests/infer/engine_test_util.hpp"
#include "tests/test_util.hpp"

namespace fs = std::filesystem;
using namespace plies;
namespace st = plies::stream;

namespace {

fs::path tmp(const std::string& name) { return test::temp_file("plies_engine", name); }

const Dataset& data() {
  static const Dataset ds = test::engine_synthetic(4, 80, 3);
  return ds;
}

using test::max_abs_diff;

std::vector<float> run_logits(Engine& eng, const float* raw, std::size_t T) {
  std::vector<float> out(T * eng.classes());
  Prediction p;
  for (std::size_t t = 0; t < T; ++t) {
    eng.push(raw + t * eng.channels(), p);
    std::copy_n(eng.logits(), eng.classes(), out.data() + t * eng.classes());
  }
  return out;
}

}  // namespace

// ---- RealtimeSanitizer (-DPLIES_SANITIZE=realtime): the check is live ----------------
// In that build every test below runs push, reset and the vote helper inside the
// sanitizer's real-time context; this one shows that an allocation there aborts,
// so their passing means something.
#if defined(__has_feature)
#if __has_feature(realtime_sanitizer)
namespace {
std::size_t allocates(std::size_t n) PLIES_NONBLOCKING { return std::vector<float>(n).size(); }
}  // namespace
TEST(Realtime, AnAllocationInsideANonblockingFunctionAborts) {
  EXPECT_DEATH(allocates(15), "RealtimeSanitizer: unsafe-library-call");
}
#endif
#endif

// ---- kernels: fast == reference -------------------------------------------------

TEST(EngineKernels, GemvMatchesReferenceAllPrecisions) {
  Rng rng(1);
  for (auto [M, N] : {std::pair<std::size_t, std::size_t>{1, 1}, {3, 15}, {8, 16}, {37, 75}, {1024, 512}, {4, 256}}) {
    std::vector<float> W(M * N), b(M), x(st::round_up(N, st::kLanes) + st::kLanes, 0.0f);
    for (auto& v : W) v = float(rng.uniform(-1, 1));
    for (auto& v : b) v = float(rng.uniform(-1, 1));
    for (std::size_t i = 0; i < N; ++i) x[i] = float(rng.uniform(-2, 2));
    for (auto p : {st::Precision::F32, st::Precision::BF16, st::Precision::I8}) {
      const auto A = st::PackedMatrix::pack(W.data(), M, N, N, b.data(), p);
      std::vector<float> y(M), yr(M);
      st::gemv(A, x.data(), y.data());
      st::gemv_ref(A, x.data(), yr.data());
      EXPECT_LT(max_abs_diff(y.data(), yr.data(), M), 2e-5f * std::sqrt(float(N))) << M << "x" << N << " " << st::precision_name(p);
      if (p == st::Precision::F32) {
        for (std::size_t m = 0; m < M; ++m) ASSERT_EQ(A.at(m, N - 1), W[m * N + N - 1]);
      }
    }
  }
}

// gemm_cols is n gemv calls in one pass (the panel layout holds the
// packed matrix's rounded weights), gemv_acc adds to y: every precision,
// every remainder of the 12-input groups and of the 32-row blocks, input
// rows of any stride (ldx > N, unaligned) and output rows (ldy > M: nothing
// written beyond M).
TEST(EngineKernels, GemmColsAndGemvAccMatchGemv) {
  Rng rng(3);
  for (auto [M, N] : {std::pair<std::size_t, std::size_t>{1, 1}, {3, 15}, {37, 75}, {148, 74}, {1024, 512}}) {
    std::vector<float> W(M * N), b(M);
    for (auto& v : W) v = float(rng.uniform(-1, 1));
    for (auto& v : b) v = float(rng.uniform(-1, 1));
    const std::size_t ldx = N + 3, ldy = M + 3;
    for (auto p : {st::Precision::F32, st::Precision::BF16, st::Precision::I8}) {
      const auto A = st::PackedMatrix::pack(W.data(), M, N, N, b.data(), p);
      const auto P = st::PanelMatrix::from(A);
      for (std::size_t n : {1u, 2u, 5u, 11u, 12u, 13u, 25u, 64u}) {
        std::vector<float> X(n * ldx + st::kLanes, 0.0f), Y(n * ldy, -7.0f), y(M), acc(M);
        for (std::size_t t = 0; t < n; ++t)
          for (std::size_t i = 0; i < N; ++i) X[t * ldx + i] = float(rng.uniform(-2, 2));
        st::gemm_cols(P, X.data(), ldx, n, Y.data(), ldy);
        for (std::size_t t = 0; t < n; ++t) {
          std::vector<float> x(st::round_up(N, st::kLanes) + st::kLanes, 0.0f);
          std::copy_n(X.data() + t * ldx, N, x.data());
          st::gemv(A, x.data(), y.data());
          ASSERT_LT(max_abs_diff(Y.data() + t * ldy, y.data(), M), 2e-5f * std::sqrt(float(N)))
              << M << "x" << N << " n=" << n << " t=" << t << " " << st::precision_name(p);
          for (std::size_t i = M; i < ldy; ++i) ASSERT_EQ(Y[t * ldy + i], -7.0f) << "wrote past row " << M;
          for (std::size_t i = 0; i < M; ++i) acc[i] = float(i) - 3.0f;
          st::gemv_acc(A, x.data(), acc.data());
          for (std::size_t i = 0; i < M; ++i) ASSERT_NEAR(acc[i], y[i] + float(i) - 3.0f, 1e-4f * std::sqrt(float(N)));
        }
      }
    }
  }
}

// Int8 matrices quantise their inputs in blocks of 64 columns (W8A8). The
// kernel's integer sums are exact, so it equals the reference up to float
// order; the blocks' own scales keep it close to fp32 inputs even when one
// block's inputs are 100x another's (a packed [x | h]), and inputs of N..Np
// are ignored (here they hold a huge value that must not set a scale).
TEST(EngineKernels, Int8QuantisesInputsPerBlock) {
  Rng rng(5);
  for (auto [M, N] : {std::pair<std::size_t, std::size_t>{1, 1}, {5, 17}, {9, 64}, {37, 75}, {64, 200},
                      {1024, 512}, {4, 1280}}) {
    std::vector<float> W(M * N), b(M);
    for (auto& v : W) v = float(rng.uniform(-1, 1));
    for (auto& v : b) v = float(rng.uniform(-1, 1));
    // Odd rows do not read the first block (the one with 100x inputs): their
    // error bound is the small blocks' alone, which one scale would break.
    for (std::size_t m = 1; m < M; m += 2)
      for (std::size_t k = 0; k < std::min<std::size_t>(N, st::kQBlock); ++k) W[m * N + k] = 0;
    const auto A = st::PackedMatrix::pack(W.data(), M, N, N, b.data(), st::Precision::I8);
    ASSERT_TRUE(st::quantises_inputs(A));
    std::vector<float> x(A.Np + st::kLanes, 1e30f);
    for (std::size_t i = 0; i < N; ++i) x[i] = float(rng.uniform(-1, 1)) * (i < 64 ? 100.0f : 1.0f);
    x[N / 2] = 0.5f;  // exactly between two steps of some block: rounds half to even in both
    for (int how : {0, 1, 2}) {  // gemv, gemv_acc forward, gemv_acc backward (panel pairs last to first)
      const bool acc = how > 0;
      std::vector<float> y(M, 2.0f), yr(M);
      if (acc) {
        st::gemv_acc(A, x.data(), y.data(), how == 2);
      } else {
        st::gemv(A, x.data(), y.data());
      }
      st::gemv_ref(A, x.data(), yr.data());
      std::vector<double> step((N + st::kQBlock - 1) / st::kQBlock, 0.0);  // each block's max|x| / 127
      for (std::size_t k = 0; k < N; ++k) step[k / st::kQBlock] = std::max(step[k / st::kQBlock], std::fabs(double(x[k])) / 127);
      double worst = 0, scale = 0;
      for (std::size_t m = 0; m < M; ++m) {
        if (acc) yr[m] += 2.0f;
        double v = A.bias[m], mag = 0, bound = 0;
        for (std::size_t k = 0; k < N; ++k) {
          v += double(A.at(m, k)) * x[k];
          mag += std::fabs(double(A.at(m, k)) * x[k]);
          bound += std::fabs(double(A.at(m, k))) * step[k / st::kQBlock] / 2;
        }
        const double err = std::fabs(double(yr[m]) - (acc ? 2.0 : 0.0) - v);
        // At most half its block's step per input: one scale for all the
        // inputs breaks this in the odd rows (checked by mutating the quantiser).
        ASSERT_LE(err, bound * 1.0001 + 1e-5) << M << "x" << N << " row " << m;
        worst = std::max(worst, err);
        scale = std::max(scale, mag);
      }
      ASSERT_LT(max_abs_diff(y.data(), yr.data(), M), 1e-5f * float(scale) + 1e-6f) << M << "x" << N;
      if (N >= 64) {
        EXPECT_GT(worst, 0.0) << "the inputs were not quantised";
      }
    }
  }
}

TEST(EngineKernels, ActivationsAndCellsMatchReference) {
  Rng rng(2);
  for (std::size_t n : {1u, 15u, 16u, 17u, 100u, 1024u}) {
    std::vector<float> v(n), a, b;
    for (auto& x : v) x = float(rng.uniform(-30, 30));
    v[0] = 100.0f;  // saturation
    a = b = v;
    st::sigmoid(a.data(), n);
    st::sigmoid_ref(b.data(), n);
    EXPECT_LT(max_abs_diff(a.data(), b.data(), n), 1e-6f);
    a = b = v;
    st::tanh(a.data(), n);
    st::tanh_ref(b.data(), n);
    EXPECT_LT(max_abs_diff(a.data(), b.data(), n), 1e-6f);
  }
  const std::size_t H = 37;
  std::vector<float> g(4 * H), c(H), h(H);
  for (auto& x : g) x = float(rng.uniform(-4, 4));
  for (auto& x : c) x = float(rng.uniform(-1, 1));
  auto g2 = g, c2 = c, h2 = h;
  st::lstm_cell(g.data(), c.data(), h.data(), H);
  st::lstm_cell_ref(g2.data(), c2.data(), h2.data(), H);
  EXPECT_LT(max_abs_diff(h.data(), h2.data(), H), 1e-6f);
  EXPECT_LT(max_abs_diff(c.data(), c2.data(), H), 1e-6f);
  std::vector<float> gi(3 * H), gh(3 * H);
  for (auto& x : gi) x = float(rng.uniform(-4, 4));
  for (auto& x : gh) x = float(rng.uniform(-4, 4));
  for (auto& x : h) x = float(rng.uniform(-1, 1));
  auto gi2 = gi, gh2 = gh;
  h2 = h;
  st::gru_cell(gi.data(), gh.data(), h.data(), H);
  st::gru_cell_ref(gi2.data(), gh2.data(), h2.data(), H);
  EXPECT_LT(max_abs_diff(h.data(), h2.data(), H), 1e-6f);
}

// ---- the streaming contract, every deep kind ------------------------------------

class EngineDeep : public ::testing::TestWithParam<DeepKind> {};

TEST_P(EngineDeep, ResetBadReadingsWidthAndSharing) {
  const auto arch = test::make_arch(GetParam(), 6, 3, 20, 2, 2, 3, 12);
  const auto m = test::random_deep_model(arch, 3);
  const auto path = tmp(arch.name() + ".plies").string();
  save_deep_model(m, path);
  Engine eng = Engine::open(path);
  ASSERT_EQ(eng.channels(), 6u);
  ASSERT_EQ(eng.classes(), 3u);
  EXPECT_EQ(eng.streaming_window(), arch.bidirectional() ? 12u : 0u);
  const std::size_t T = 40;
  const float* raw = data().reading(5);
  const auto first = run_logits(eng, raw, T);

  // reset() gives a fresh engine's output again.
  eng.reset();
  EXPECT_EQ(run_logits(eng, raw, T), first);

  // NaN / Inf readings: invalid, state untouched (the rest of the stream is unchanged).
  eng.reset();
  Prediction p, last;
  std::vector<float> got(T * 3);
  std::vector<float> bad(6, 1000.0f);
  for (std::size_t t = 0; t < T; ++t) {
    if (t == 7 || t == 20) {
      bad[t % 6] = t == 7 ? std::numeric_limits<float>::quiet_NaN() : std::numeric_limits<float>::infinity();
      EXPECT_FALSE(eng.push(bad.data(), p));
      std::vector<float> huge(raw + t * 6, raw + t * 6 + 6);
      huge[2] = 3e38f;  // finite, but would overflow the state
      EXPECT_FALSE(eng.push(huge.data(), p));
      EXPECT_FALSE(p.valid);
      EXPECT_EQ(p.label, -1);
      // NaN, not the previous reading's probabilities, for a caller that skips `valid`.
      for (int k = 0; k < 3; ++k) EXPECT_TRUE(std::isnan(p.proba[std::size_t(k)])) << k;
      Prediction q = last;  // the previous reading's answer, valid
      EXPECT_FALSE(eng.push(raw, 5, q)) << "wrong width is refused";
      EXPECT_FALSE(q.valid);
      for (int k = 0; k < 3; ++k) EXPECT_TRUE(std::isnan(q.proba[std::size_t(k)])) << k;
    }
    ASSERT_TRUE(eng.push(raw + t * 6, 6, p));
    EXPECT_TRUE(p.valid);
    last = p;
    EXPECT_EQ(p.step, t + 1);
    std::copy_n(eng.logits(), 3, got.data() + t * 3);
    float s = 0;
    for (int k = 0; k < 3; ++k) s += p.proba[std::size_t(k)];
    EXPECT_NEAR(s, 1.0f, 1e-5f);
    EXPECT_EQ(p.label, int(std::max_element(p.proba.begin(), p.proba.begin() + 3) - p.proba.begin()));
  }
  EXPECT_EQ(got, first);

  // Engines sharing one model: own state, same outputs.
  Engine a(eng.shared_model()), b(eng.shared_model());
  std::vector<float> la, lb;
  for (std::size_t t = 0; t < T; ++t) {  // interleaved
    a.push(raw + t * 6, p);
    la.insert(la.end(), a.logits(), a.logits() + 3);
    b.push(raw + (T - 1 - t) * 6, p);
    lb.insert(lb.end(), b.logits(), b.logits() + 3);
  }
  EXPECT_EQ(la, first);
  EXPECT_EQ(&a.model(), &b.model());

  // Reduced precision stays close to fp32.
  for (auto prec : {st::Precision::BF16, st::Precision::I8}) {
    Engine r = Engine::open(path, {prec});
    const auto lr = run_logits(r, raw, T);
    EXPECT_LT(max_abs_diff(lr.data(), first.data(), T * 3), prec == st::Precision::BF16 ? 0.05f : 0.1f)
        << st::precision_name(prec);
    EXPECT_LT(r.model().weight_bytes(), eng.model().weight_bytes());
  }
}

INSTANTIATE_TEST_SUITE_P(Kinds, EngineDeep, ::testing::ValuesIn(test::all_deep_kinds()), [](const auto& info) {
  DeepArch a;
  a.kind = info.param;
  std::string n = a.name();
  for (auto& c : n)
    if (c == '-') c = '_';
  return n;
});

// docs/engine.md promises a push allocates nothing and keeps its scratch (the
// int8 quantised input) on the caller's stack, small enough for a 64 KB
// real-time task stack. Here every reference-size kind and precision pushes on
// a thread whose stack we own: painted before, its high-water mark read after,
// and the outputs must equal the main thread's. The sanitizers' instrumented
// frames are larger and their shadow memory forbids reading a dead stack, so
// there the thread gets 1 MB and only the outputs are compared.
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kMeasureStack = false;
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(realtime_sanitizer)
constexpr bool kMeasureStack = false;
#else
constexpr bool kMeasureStack = true;
#endif
#else
constexpr bool kMeasureStack = true;
#endif

TEST_P(EngineDeep, PushesFitASmallRealtimeStack) {
  const auto arch = test::make_arch(GetParam(), 15, 3, 256, 2, 4, 5, 64);  // the reference size
  const auto path = tmp(arch.name() + "_stack.plies").string();
  save_deep_model(test::random_deep_model(arch, 5), path);
  const std::size_t T = kMeasureStack ? 80 : 8, C = 15;  // sanitized pushes are 10-50x slower
  std::vector<float> readings(T * C);
  for (std::size_t i = 0; i < readings.size(); ++i) readings[i] = std::sin(0.37f * float(i)) * float(1 + i % 5);
  constexpr std::size_t kBound = 48 * 1024, kStack = kMeasureStack ? 256 * 1024 : 1024 * 1024;
  constexpr unsigned char kPaint = 0xA5;
  for (auto prec : {st::Precision::F32, st::Precision::BF16, st::Precision::I8}) {
    Engine eng = Engine::open(path, {prec});
    const auto here = run_logits(eng, readings.data(), T);
    eng.reset();
    struct Job {
      Engine* eng;
      const float* x;
      std::size_t T;
      std::vector<float> out;
    } job{&eng, readings.data(), T, {}};
    job.out.reserve(T * 3);  // the thread only copies into it
    std::vector<unsigned char> stack(kStack + 4096);
    auto* base = reinterpret_cast<unsigned char*>((reinterpret_cast<std::uintptr_t>(stack.data()) + 4095) & ~std::uintptr_t(4095));
    std::fill(base, base + kStack, kPaint);
    pthread_attr_t attr;
    ASSERT_EQ(pthread_attr_init(&attr), 0);
    ASSERT_EQ(pthread_attr_setstack(&attr, base, kStack), 0);
    pthread_t th;
    ASSERT_EQ(pthread_create(
                  &th, &attr,
                  [](void* a) -> void* {
                    auto& j = *static_cast<Job*>(a);
                    Prediction p;
                    for (std::size_t t = 0; t < j.T; ++t) {
                      j.eng->push(j.x + t * j.eng->channels(), p);
                      j.out.insert(j.out.end(), j.eng->logits(), j.eng->logits() + j.eng->classes());
                    }
                    return nullptr;
                  },
                  &job),
              0);
    ASSERT_EQ(pthread_join(th, nullptr), 0);
    pthread_attr_destroy(&attr);
    EXPECT_EQ(job.out, here) << st::precision_name(prec);
    if (kMeasureStack) {
      std::size_t untouched = 0;
      while (untouched < kStack && base[untouched] == kPaint) ++untouched;
      const std::size_t used = kStack - untouched;
      EXPECT_LT(used, kBound) << arch.name() << " " << st::precision_name(prec) << ": " << used << " bytes of stack";
      EXPECT_GT(used, 1024u) << "the paint was not overwritten: the thread did not run on this stack";
    }
  }
}

TEST(Engine, RefusesBadFilesNamingThem) {
  const auto bad = tmp("garbage.plies").string();
  std::ofstream(bad) << "garbage";
  try {
    Engine::open(bad);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(bad), std::string::npos) << e.what();
  }
  EXPECT_THROW(Engine::open(tmp("missing.plies").string()), Error);
}

// ---- vote -------------------------------------------------------------------

TEST(Vote, ModeAndMeanOverTheLastM) {
  Vote v(3, 4);
  EXPECT_EQ(v.mode(), -1);
  auto pred = [](int k) {
    Prediction p;
    p.valid = true;
    p.label = k;
    p.classes = 4;
    p.proba[std::size_t(k)] = 1.0f;
    return p;
  };
  v.add(pred(2));
  v.add(pred(1));
  EXPECT_EQ(v.mode(), 1);  // tie -> smallest class
  v.add(pred(2));
  EXPECT_EQ(v.mode(), 2);
  Prediction invalid;
  EXPECT_FALSE(v.add(invalid));
  Prediction other = pred(0);  // from an engine of 3 classes: skipped, as plies_vote_add skips a wrong n
  other.classes = 3;
  EXPECT_FALSE(v.add(other));
  EXPECT_EQ(v.size(), 3u);
  v.add(pred(1));  // window now 1, 2, 1
  v.add(pred(1));  // 2, 1, 1
  EXPECT_EQ(v.mode(), 1);
  EXPECT_EQ(v.count(1), 2u);
  float mean[4];
  v.mean_proba(mean);
  EXPECT_NEAR(mean[1], 2.0f / 3.0f, 1e-6f);
  EXPECT_NEAR(mean[2], 1.0f / 3.0f, 1e-6f);
  v.reset();
  EXPECT_EQ(v.mode(), -1);
  EXPECT_EQ(v.size(), 0u);
}

// Each rule by its own measure. Sequence 1: three unsure readings for class
// 0, a confident one for class 1 (with a kNN-style exact zero for class 0),
// a last one for class 2. Sequence 2: two fairly sure readings for class 0
// and one that all but rules class 0 out.
TEST(Vote, EveryRuleDecidesByItsOwnMeasure) {
  Vote v(8, 3);
  const float unsure0[3] = {0.4f, 0.3f, 0.3f};
  const float sure1[3] = {0.0f, 0.97f, 0.03f};
  const float last2[3] = {0.2f, 0.3f, 0.5f};
  for (int i = 0; i < 3; ++i) v.add(0, unsure0);
  v.add(1, sure1);
  v.add(2, last2);
  EXPECT_EQ(v.decide(EpisodeRule::Mode), 0);  // 3 of 5 labels
  EXPECT_EQ(v.decide(EpisodeRule::Last), 2);
  // mean: class 0 1.4 / 5, class 1 2.17 / 5, class 2 1.43 / 5.
  EXPECT_EQ(v.decide(EpisodeRule::MeanProba), 1);
  EXPECT_EQ(v.decide(EpisodeRule::LogProba), 1);
  float lp[3];
  v.mean_log_proba(lp);
  // class 0: 3 log 0.4 + log(1e-4) (the floor, not -inf) + log 0.2.
  EXPECT_NEAR(lp[0], (3 * std::log(0.4f) + std::log(kLogProbaFloor) + std::log(0.2f)) / 5, 1e-5);
  const float fair0[3] = {0.9f, 0.05f, 0.05f}, not0[3] = {0.001f, 0.5f, 0.499f};
  Vote u(8, 3);
  u.add(0, fair0);
  u.add(0, fair0);
  u.add(1, not0);
  // mean: class 0 0.6; log: class 0 2 log 0.9 + log 0.001 = -7.12 < class 1 2 log 0.05 + log 0.5 = -6.68.
  EXPECT_EQ(u.decide(EpisodeRule::MeanProba), 0);
  EXPECT_EQ(u.decide(EpisodeRule::LogProba), 1);
  // The window: M = 8 keeps all; a Vote of 2 sees only the last two readings.
  Vote w(2, 3);
  for (int i = 0; i < 3; ++i) w.add(0, unsure0);
  w.add(1, sure1);
  w.add(2, last2);
  EXPECT_EQ(w.size(), 2u);
  EXPECT_EQ(w.decide(EpisodeRule::Mode), 1);  // 1 and 2 tie: the smallest class
  EXPECT_EQ(w.decide(EpisodeRule::Last), 2);
  w.reset();
  for (EpisodeRule r : kAllEpisodeRules) EXPECT_EQ(w.decide(r), -1) << episode_rule_name(r);
  // Names round-trip; unknown ones are refused.
  for (EpisodeRule r : kAllEpisodeRules) {
    EpisodeRule back = EpisodeRule::Mode;
    EXPECT_TRUE(parse_episode_rule(episode_rule_name(r), back));
    EXPECT_EQ(back, r);
  }
  EpisodeRule x;
  EXPECT_FALSE(parse_episode_rule("majority", x));
}

TEST(Vote, CApiGivesTheSameDecisions) {
  EXPECT_EQ(plies_vote_new(0, 3), nullptr);
  EXPECT_STREQ(plies_last_error(), "plies_vote_new: window must be in [1, 16777216] and classes in [1, 32], not 0 and 3");
  EXPECT_EQ(plies_vote_new(4, PLIES_MAX_CLASSES + 1), nullptr);
  EXPECT_EQ(plies_vote_new(1 << 30, 3), nullptr) << "a window past 2^24 is refused, not a failed allocation";
  EXPECT_NE(std::string(plies_last_error()).find("not 1073741824 and 3"), std::string::npos) << plies_last_error();
  plies_vote* v = plies_vote_new(8, 3);
  ASSERT_NE(v, nullptr);
  Vote ref(8, 3);
  const float a[3] = {0.4f, 0.3f, 0.3f}, b[3] = {0.0f, 0.97f, 0.03f}, c[3] = {0.2f, 0.3f, 0.5f};
  for (const auto& [k, p] : {std::pair{0, a}, std::pair{0, a}, std::pair{0, a}, std::pair{1, b}, std::pair{2, c}}) {
    EXPECT_EQ(plies_vote_add(v, k, p, 3), 1);
    ref.add(k, p);
  }
  EXPECT_EQ(plies_vote_add(v, 3, a, 3), 0);  // label out of range
  EXPECT_EQ(plies_vote_add(v, 0, a, 2), 0);  // wrong width
  EXPECT_EQ(plies_vote_add(v, 0, nullptr, 3), 0);
  // A probability that is NaN, Inf or negative is refused: held, one NaN would decide mean-proba.
  const float nan = std::numeric_limits<float>::quiet_NaN(), inf = std::numeric_limits<float>::infinity();
  for (const float bad : {nan, inf, -0.1f}) {
    const float p[3] = {bad, 0.5f, 0.5f};
    EXPECT_EQ(plies_vote_add(v, 0, p, 3), 0) << bad;
  }
  for (EpisodeRule r : kAllEpisodeRules) {
    EXPECT_EQ(plies_vote_decide(v, int(r)), ref.decide(r)) << episode_rule_name(r);
    EXPECT_EQ(plies_rule_from_name(episode_rule_name(r)), int(r));
  }
  EXPECT_EQ(plies_vote_decide(v, PLIES_RULE_LOG_PROBA), 1);
  EXPECT_EQ(plies_vote_decide(v, 9), -1);
  EXPECT_EQ(plies_rule_from_name("majority"), -1);
  EXPECT_EQ(plies_rule_from_name(nullptr), -1);
  plies_vote_reset(v);
  EXPECT_EQ(plies_vote_decide(v, PLIES_RULE_MODE), -1);
  plies_vote_free(v);
  plies_vote_free(nullptr);
}

// ---- C API ------------------------------------------------------------------

// The library's version is the one plies --version prints. A PliesRun case:
// it runs the CLI, which the thread and realtime sanitizer builds do not build.
TEST(PliesRun, VersionIsTheLibrarys) {
  EXPECT_EQ(test::run(test::plies_bin() + " --version").output, "plies " + std::string(plies_version()) + "\n");
}

TEST(EngineCApi, OpenPushResetClose) {
  const auto arch = test::make_arch(DeepKind::CnnLstm, 6, 3, 16, 1, 2, 3);
  const auto m = test::random_deep_model(arch, 4);
  const auto path = tmp("capi.plies").string();
  save_deep_model(m, path);
  EXPECT_EQ(plies_open(tmp("missing.plies").c_str()), nullptr);
  EXPECT_NE(std::string(plies_last_error()).find("missing.plies"), std::string::npos) << plies_last_error();
  EXPECT_EQ(plies_open_precision(path.c_str(), "fp8"), nullptr);
  plies_engine* e = plies_open(path.c_str());
  ASSERT_NE(e, nullptr) << plies_last_error();
  EXPECT_EQ(plies_channels(e), 6);
  EXPECT_EQ(plies_classes(e), 3);
  EXPECT_STREQ(plies_kind(e), "cnn-lstm");
  EXPECT_STREQ(plies_class_name(e, 2), "class2");
  EXPECT_EQ(plies_class_name(e, 3), nullptr);
  Engine ref = Engine::open(path);
  ASSERT_EQ(ref.model().channels.size(), 6u);
  for (int c = 0; c < 6; ++c) EXPECT_STREQ(plies_channel_name(e, c), ref.model().channels[std::size_t(c)].c_str());
  EXPECT_EQ(plies_channel_name(e, 6), nullptr);
  EXPECT_EQ(plies_channel_name(e, -1), nullptr);
  EXPECT_EQ(plies_channel_name(nullptr, 0), nullptr);
  Prediction p;
  float proba[PLIES_MAX_CLASSES];
  const float nan_reading[6] = {1, 2, std::numeric_limits<float>::quiet_NaN(), 4, 5, 6};
  for (std::size_t t = 0; t < 30; ++t) {
    const float* r = data().reading(t);
    // A refused or invalid reading writes NaN probabilities; a bad argument writes nothing.
    proba[0] = 0.5f;
    EXPECT_EQ(plies_push(e, r, 5, proba, 32), PLIES_BAD_WIDTH);
    EXPECT_TRUE(std::isnan(proba[0]) && std::isnan(proba[2]));
    proba[0] = 0.5f;
    EXPECT_EQ(plies_push(e, nan_reading, 6, proba, 32), PLIES_INVALID);
    EXPECT_TRUE(std::isnan(proba[0]) && std::isnan(proba[2]));
    proba[0] = 0.5f;
    EXPECT_EQ(plies_push(e, r, 6, proba, 2), PLIES_BAD_ARG);
    EXPECT_EQ(proba[0], 0.5f);
    const int k = plies_push(e, r, 6, proba, 32);
    ref.push(r, p);
    ASSERT_EQ(k, p.label);
    for (int c = 0; c < 3; ++c) EXPECT_EQ(proba[c], p.proba[std::size_t(c)]);
  }
  plies_engine* s = plies_open_shared(e);
  ASSERT_NE(s, nullptr);
  plies_reset(e);
  EXPECT_EQ(plies_push(e, data().reading(0), 6, nullptr, 0), plies_push(s, data().reading(0), 6, nullptr, 0));
  plies_close(s);
  plies_close(e);
  plies_close(nullptr);
}

// ---- classical: engine == the train-side model ----------------------------------

class EngineClassical : public ::testing::TestWithParam<const char*> {};

TEST_P(EngineClassical, PredictsExactlyWhatTheModelPredicts) {
  const Dataset& ds = data();
  const std::size_t C = ds.num_channels(), K = ds.num_classes();
  // Train on the labelled readings of the even episodes, standardised.
  std::vector<float> X;
  std::vector<int32_t> y;
  for (std::size_t e = 0; e < ds.num_episodes(); e += 2)
    for (auto i = std::size_t(ds.episode_offsets[e]); i < std::size_t(ds.episode_offsets[e + 1]); ++i)
      if (ds.reading_label(i, e) >= 0) {
        X.insert(X.end(), ds.reading(i), ds.reading(i) + C);
        y.push_back(ds.reading_label(i, e));
      }
  const std::size_t n = y.size();
  ClassicalModel cm;
  cm.spec = GetParam();
  cm.classes = ds.classes;
  cm.channels = ds.channels;
  cm.scaler = fit_scaler(X.data(), n, C);
  std::vector<float> Z(X.size());
  for (std::size_t i = 0; i < n; ++i) cm.scaler.apply(X.data() + i * C, Z.data() + i * C);
  cm.predictor = fit_classical(ModelSpec::parse(GetParam()), Z.data(), y.data(), n, C, K, 1, 1);
  const auto path = tmp(std::string(cm.predictor->kind()) + ".plies").string();
  save_classical_model(cm, path);

  const ClassicalModel back = load_classical_model(path);
  Engine eng = Engine::open(path);
  EXPECT_EQ(eng.kind(), cm.predictor->kind());
  Prediction p;
  std::vector<float> z(C), proba(K);
  for (std::size_t e = 1; e < ds.num_episodes(); e += 2)  // the held-out episodes, every reading
    for (auto i = std::size_t(ds.episode_offsets[e]); i < std::size_t(ds.episode_offsets[e + 1]); ++i) {
      ASSERT_TRUE(eng.push(ds.reading(i), C, p));
      back.scaler.apply(ds.reading(i), z.data());
      ASSERT_EQ(p.label, back.predictor->predict(z.data())) << "reading " << i;
      back.predictor->predict_proba(z.data(), proba.data());
      for (std::size_t k = 0; k < K; ++k) ASSERT_EQ(p.proba[k], proba[k]);
    }
  // Label only: the same labels, in C++ and through the C API.
  EngineOptions lo;
  lo.classical_proba = false;
  Engine fast = Engine::open(path, lo);
  plies_engine* cfast = plies_open_options(path.c_str(), "fp32", 0);
  ASSERT_NE(cfast, nullptr) << plies_last_error();
  std::vector<float> cproba(K);
  for (std::size_t i = 0; i < ds.num_readings(); i += 7) {
    ASSERT_TRUE(fast.push(ds.reading(i), C, p));
    back.scaler.apply(ds.reading(i), z.data());
    ASSERT_EQ(p.label, back.predictor->predict(z.data()));
    ASSERT_EQ(p.proba[std::size_t(p.label)], 1.0f);
    ASSERT_EQ(plies_push(cfast, ds.reading(i), int(C), cproba.data(), int(K)), p.label);
    ASSERT_EQ(cproba[std::size_t(p.label)], 1.0f);
  }
  plies_close(cfast);
  // Reduced precision is for deep weights: refused for a classical model, not ignored.
  EXPECT_EQ(plies_open_precision(path.c_str(), "int8"), nullptr);
  EXPECT_NE(std::string(plies_last_error()).find("model, which runs exactly; bf16 and int8 are for deep weights"),
            std::string::npos)
      << plies_last_error();
  plies_engine* exact = plies_open_precision(path.c_str(), "fp32");
  EXPECT_NE(exact, nullptr) << plies_last_error();
  plies_close(exact);
}

INSTANTIATE_TEST_SUITE_P(Models, EngineClassical,
                         ::testing::Values("knn", "knn:k=10,weights=distance", "svm", "logreg", "forest:trees=10"),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (auto& c : n)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return n;
                         });

// ---- plies run: the 400 Hz loop on a replayed dataset ----------------------------

TEST(PliesRun, ReplaysAndReportsLatencyAndEpisodes) {
  const std::string plies = std::string(PLIES_BINARY_DIR) + "/plies";
  if (!fs::exists(plies)) GTEST_SKIP() << "plies binary not built";
  const auto h5 = tmp("replay.h5").string();
  Dataset ds = test::engine_synthetic(2, 60, 9);
  write_dataset(ds, h5);
  const auto arch = test::make_arch(DeepKind::CnnLstm, 6, 3, 16, 1, 2, 3);
  auto m = test::random_deep_model(arch, 4);
  m.classes = ds.classes;
  m.channels = ds.channels;
  const auto model = tmp("run_model.plies").string();
  save_deep_model(m, model);
  const auto json = tmp("run.json").string();
  auto r = test::run(plies + " run --model " + model + " --replay " + h5 + " --rate 4000 --json " + json);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("p99.9"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("deadline misses"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("episodes: 6"), std::string::npos) << r.output;
  std::ifstream jf(json);
  const auto j = nlohmann::json::parse(jf);
  EXPECT_EQ(j["readings"].get<int>(), 360);
  EXPECT_EQ(j["episodes"].get<int>(), 6);
  // --duration wraps around the dataset.
  r = test::run(plies + " run --model " + model + " --replay " + h5 + " --rate 4000 --duration 0.2 --spin-us 50 --json " +
                json);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream jf2(json);
  EXPECT_EQ(nlohmann::json::parse(jf2)["readings"].get<int>(), 800);
  // Without --rate, the dataset's own rate (100 Hz here; it was always 400).
  r = test::run(plies + " run --model " + model + " --replay " + h5 + " --duration 0.05 --json " + json);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("readings at 100 Hz"), std::string::npos) << r.output;
  std::ifstream jf3(json);
  const auto j3 = nlohmann::json::parse(jf3);
  EXPECT_EQ(j3["rate_hz"].get<double>(), 100.0);
  EXPECT_EQ(j3["readings"].get<int>(), 5);
  // Usage errors exit 2, a model that does not fit the data exits 1 naming the file.
  EXPECT_EQ(test::run(plies + " run --model " + model + " --replay " + h5 + " --precision fp8").exit_code, 2);
  EXPECT_EQ(test::run(plies + " run --model " + model + " --replay " + h5 + " --rate 400 --spin-us 3000").exit_code, 2);
  // A CPU it may not run on was a note and an unpinned run (exit 0).
  r = test::run(plies + " run --model " + model + " --replay " + h5 + " --cpu 1023");
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_NE(r.output.find("--cpu 1023: not a CPU this process may run on ("), std::string::npos) << r.output;
  const auto arch7 = test::make_arch(DeepKind::Gru, 7, 3, 8, 1);
  const auto model7 = tmp("run_model7.plies").string();
  save_deep_model(test::random_deep_model(arch7, 1), model7);
  r = test::run(plies + " run --model " + model7 + " --replay " + h5);
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_NE(r.output.find("replay.h5"), std::string::npos) << r.output;
}
