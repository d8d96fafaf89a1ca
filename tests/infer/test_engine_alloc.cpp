// push() and reset() make no heap allocation after open(), for every model
// kind: this binary replaces operator new and malloc with counting versions.
#include <gtest/gtest.h>
#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <new>

#include "infer/engine.hpp"
#include "infer/plies_infer.h"
#include "infer/vote.hpp"
#include "models/classical.hpp"
#include "models/scaler.hpp"
#include "tests/infer/engine_test_util.hpp"
#include "tests/test_util.hpp"

// ---- counting allocator -------------------------------------------------------
namespace {
std::atomic<long> g_allocs{0};
}  // namespace

extern "C" {
void* __libc_malloc(std::size_t);
void* __libc_calloc(std::size_t, std::size_t);
void* __libc_realloc(void*, std::size_t);
void* __libc_memalign(std::size_t, std::size_t);
void __libc_free(void*);

void* malloc(std::size_t n) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_malloc(n);
}
void* calloc(std::size_t a, std::size_t b) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_calloc(a, b);
}
void* realloc(void* p, std::size_t n) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_realloc(p, n);
}
void free(void* p) { __libc_free(p); }
int posix_memalign(void** out, std::size_t align, std::size_t n) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  *out = __libc_memalign(align, n);
  return *out ? 0 : 12;
}
void* aligned_alloc(std::size_t align, std::size_t n) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  return __libc_memalign(align, n);
}
}

void* operator new(std::size_t n) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  if (void* p = __libc_malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void* operator new(std::size_t n, std::align_val_t a) {
  g_allocs.fetch_add(1, std::memory_order_relaxed);
  if (void* p = __libc_memalign(std::size_t(a), n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n, std::align_val_t a) { return operator new(n, a); }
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

namespace {

fs::path tmp(const std::string& name) { return test::temp_file("plies_engine_alloc", name); }

const Dataset& data() {
  static const Dataset ds = test::engine_synthetic(3, 120, 5);
  return ds;
}

// Allocations made by 300 pushes (with bad readings and resets) and episode
// decisions under every rule through the
// C++ API, then 300 through the C API.
long allocations_while_streaming(const std::string& path, const char* precision = "fp32") {
  EngineOptions opt;
  EXPECT_TRUE(stream::parse_precision(precision, opt.precision));
  Engine eng = Engine::open(path, opt);
  plies_engine* ce = plies_open_precision(path.c_str(), precision);
  EXPECT_NE(ce, nullptr) << plies_last_error();
  Vote vote(160, eng.classes());
  plies_vote* cv = plies_vote_new(160, int(eng.classes()));
  Prediction p;
  float proba[PLIES_MAX_CLASSES];
  int decided = 0;
  const std::size_t C = eng.channels();
  std::vector<float> bad(C, std::numeric_limits<float>::quiet_NaN());
  eng.push(data().reading(0), p);  // first touch outside the count
  const long before = g_allocs.load();
  for (std::size_t t = 0; t < 300; ++t) {
    if (t % 97 == 0) {
      eng.reset();
      vote.reset();
      plies_reset(ce);
    }
    eng.push(data().reading(t), C, p);
    vote.add(p);
    for (EpisodeRule r : kAllEpisodeRules) decided += vote.decide(r);
    eng.push(bad.data(), C, p);
    eng.push(data().reading(t), C - 1, p);
    const int k = plies_push(ce, data().reading(t), int(C), proba, PLIES_MAX_CLASSES);
    if (k >= 0) plies_vote_add(cv, k, proba, int(eng.classes()));
    decided += plies_vote_decide(cv, PLIES_RULE_LOG_PROBA);
    plies_push(ce, bad.data(), int(C), proba, PLIES_MAX_CLASSES);
  }
  float mean[kMaxClasses];
  vote.mean_proba(mean);
  const long n = g_allocs.load() - before;
  EXPECT_GE(vote.mode(), 0);
  EXPECT_GT(decided, -300 * 5);  // used, so the decisions are not optimised away
  plies_vote_free(cv);
  plies_close(ce);
  return n;
}

}  // namespace

TEST(EngineAlloc, CounterSeesAllocations) {
  const long before = g_allocs.load();
  auto* v = new std::vector<int>(100);
  void* m = std::malloc(10);
  EXPECT_GE(g_allocs.load() - before, 3);
  std::free(m);
  delete v;
}

class EngineAllocDeep : public ::testing::TestWithParam<DeepKind> {};

TEST_P(EngineAllocDeep, PushAllocatesNothingAfterOpen) {
  const auto arch = test::make_arch(GetParam(), 6, 3, 24, 2, 2, 3, 16);
  for (auto prec : {"fp32", "bf16", "int8"}) {
    const auto path = tmp(arch.name() + ".plies").string();
    save_deep_model(test::random_deep_model(arch, 2), path);
    EXPECT_EQ(allocations_while_streaming(path, prec), 0) << arch.name() << " " << prec;
  }
}

INSTANTIATE_TEST_SUITE_P(Kinds, EngineAllocDeep, ::testing::ValuesIn(test::all_deep_kinds()), [](const auto& info) {
  DeepArch a;
  a.kind = info.param;
  std::string n = a.name();
  for (auto& c : n)
    if (c == '-') c = '_';
  return n;
});

class EngineAllocClassical : public ::testing::TestWithParam<const char*> {};

TEST_P(EngineAllocClassical, PushAllocatesNothingAfterOpen) {
  const Dataset& ds = data();
  const std::size_t C = ds.num_channels(), n = ds.num_readings();
  std::vector<int32_t> y(n);
  for (std::size_t e = 0; e < ds.num_episodes(); ++e)
    for (auto i = std::size_t(ds.episode_offsets[e]); i < std::size_t(ds.episode_offsets[e + 1]); ++i) y[i] = ds.labels[e];
  ClassicalModel cm;
  cm.spec = GetParam();
  cm.classes = ds.classes;
  cm.channels = ds.channels;
  cm.scaler = fit_scaler(ds.readings.data(), n, C);
  std::vector<float> Z(n * C);
  apply_scaler(cm.scaler, ds.readings.data(), n, Z.data());
  cm.predictor = fit_classical(ModelSpec::parse(GetParam()), Z.data(), y.data(), n, C, ds.num_classes(), 1, 1);
  const auto path = tmp(cm.predictor->kind() + ".plies").string();
  save_classical_model(cm, path);
  EXPECT_EQ(allocations_while_streaming(path), 0) << GetParam();
}

INSTANTIATE_TEST_SUITE_P(Models, EngineAllocClassical,
                         ::testing::Values("knn", "knn:k=10,weights=distance", "svm", "logreg", "forest:trees=10"),
                         [](const auto& info) {
                           std::string s = info.param;
                           for (auto& c : s)
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           return s;
                         });
