// The C API (infer/plies_infer.h) over plies::Engine. No exception crosses it.
#include "infer/plies_infer.h"

#include <exception>
#include <string>

#include "infer/engine.hpp"

struct plies_engine {
  plies::Engine engine;
  plies::Prediction p;
};

namespace {
thread_local std::string g_error;

template <class F>
plies_engine* guarded(F f) {
  try {
    g_error.clear();
    return f();
  } catch (const std::exception& e) {
    g_error = e.what();
  } catch (...) {
    g_error = "unknown error";
  }
  return nullptr;
}
}  // namespace

extern "C" {

plies_engine* plies_open(const char* path) { return plies_open_precision(path, nullptr); }

plies_engine* plies_open_precision(const char* path, const char* precision) {
  return guarded([&]() -> plies_engine* {
    if (!path) throw std::invalid_argument("plies_open: path is NULL");
    plies::EngineOptions opt;
    if (precision && !plies::stream::parse_precision(precision, opt.precision))
      throw std::invalid_argument(std::string("plies_open: unknown precision '") + precision +
                                  "' (known: fp32, bf16, int8)");
    return new plies_engine{plies::Engine::open(path, opt), {}};
  });
}

plies_engine* plies_open_shared(const plies_engine* e) {
  return guarded([&]() -> plies_engine* {
    if (!e) throw std::invalid_argument("plies_open_shared: engine is NULL");
    return new plies_engine{plies::Engine(e->engine.shared_model()), {}};
  });
}

void plies_close(plies_engine* e) { delete e; }

int plies_channels(const plies_engine* e) { return e ? int(e->engine.channels()) : 0; }
int plies_classes(const plies_engine* e) { return e ? int(e->engine.classes()) : 0; }
const char* plies_class_name(const plies_engine* e, int k) {
  if (!e || k < 0 || std::size_t(k) >= e->engine.classes()) return nullptr;
  return e->engine.class_names()[std::size_t(k)].c_str();
}
const char* plies_kind(const plies_engine* e) { return e ? e->engine.kind().c_str() : nullptr; }
int plies_window(const plies_engine* e) { return e ? int(e->engine.streaming_window()) : 0; }

void plies_reset(plies_engine* e) {
  if (e) e->engine.reset();
}

int plies_push(plies_engine* e, const float* reading, int n, float* proba, int proba_cap) {
  if (!e || !reading) return PLIES_BAD_ARG;
  const int K = int(e->engine.classes());
  if (proba && proba_cap < K) return PLIES_BAD_ARG;
  if (n < 0 || std::size_t(n) != e->engine.channels()) return PLIES_BAD_WIDTH;
  if (!e->engine.push(reading, std::size_t(n), e->p)) return PLIES_INVALID;
  if (proba)
    for (int k = 0; k < K; ++k) proba[k] = e->p.proba[std::size_t(k)];
  return e->p.label;
}

const char* plies_last_error(void) { return g_error.c_str(); }

}  // extern "C"
