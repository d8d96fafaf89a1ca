// The C API (infer/plies_infer.h) over plies::Engine. No exception crosses it.
#include "infer/plies_infer.h"

#include <exception>
#include <limits>
#include <string>

#include "infer/engine.hpp"
#include "infer/vote.hpp"

struct plies_engine {
  plies::Engine engine;
  plies::Prediction p;
};

struct plies_vote {
  plies::Vote vote;
};

static_assert(PLIES_RULE_MODE == int(plies::EpisodeRule::Mode) && PLIES_RULE_LOG_PROBA == int(plies::EpisodeRule::LogProba) &&
              PLIES_RULE_MEAN_PROBA == int(plies::EpisodeRule::MeanProba) && PLIES_RULE_LAST == int(plies::EpisodeRule::Last));

namespace {
thread_local std::string g_error;

template <class F>
auto guarded(F f) -> decltype(f()) {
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

plies_engine* plies_open(const char* path) { return plies_open_options(path, nullptr, 1); }

plies_engine* plies_open_precision(const char* path, const char* precision) {
  return plies_open_options(path, precision, 1);
}

plies_engine* plies_open_options(const char* path, const char* precision, int classical_proba) {
  return guarded([&]() -> plies_engine* {
    if (!path) throw std::invalid_argument("plies_open: path is NULL");
    plies::EngineOptions opt;
    opt.classical_proba = classical_proba != 0;
    if (precision && !plies::stream::parse_precision(precision, opt.precision))
      throw std::invalid_argument(std::string("plies_open: unknown precision '") + precision +
                                  "' (known: fp32, bf16, int8)");
    return new plies_engine{plies::Engine::open(path, opt), {}};  // refuses bf16 and int8 for a classical model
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
const char* plies_channel_name(const plies_engine* e, int c) {
  if (!e || c < 0 || std::size_t(c) >= e->engine.channels()) return nullptr;
  return e->engine.model().channels[std::size_t(c)].c_str();
}
const char* plies_kind(const plies_engine* e) { return e ? e->engine.kind().c_str() : nullptr; }
int plies_window(const plies_engine* e) { return e ? int(e->engine.streaming_window()) : 0; }

void plies_reset(plies_engine* e) PLIES_NONBLOCKING {
  if (e) e->engine.reset();
}

int plies_push(plies_engine* e, const float* reading, int n, float* proba, int proba_cap) PLIES_NONBLOCKING {
  if (!e || !reading) return PLIES_BAD_ARG;
  const int K = int(e->engine.classes());
  if (proba && proba_cap < K) return PLIES_BAD_ARG;
  const bool width_ok = n >= 0 && std::size_t(n) == e->engine.channels();
  const bool ok = width_ok && e->engine.push(reading, std::size_t(n), e->p);
  if (proba)  // NaN when refused or invalid, as the C++ and Python engines give
    for (int k = 0; k < K; ++k) proba[k] = ok ? e->p.proba[std::size_t(k)] : std::numeric_limits<float>::quiet_NaN();
  if (!width_ok) return PLIES_BAD_WIDTH;
  return ok ? e->p.label : PLIES_INVALID;
}

plies_vote* plies_vote_new(int window, int classes) {
  return guarded([&]() -> plies_vote* {
    if (window < 1 || std::size_t(window) > plies::kMaxVoteWindow || classes < 1 || classes > PLIES_MAX_CLASSES)
      throw std::invalid_argument("plies_vote_new: window must be in [1, " + std::to_string(plies::kMaxVoteWindow) +
                                  "] and classes in [1, " + std::to_string(PLIES_MAX_CLASSES) + "], not " +
                                  std::to_string(window) + " and " + std::to_string(classes));
    return new plies_vote{plies::Vote(std::size_t(window), std::size_t(classes))};
  });
}
void plies_vote_free(plies_vote* v) { delete v; }
void plies_vote_reset(plies_vote* v) PLIES_NONBLOCKING {
  if (v) v->vote.reset();
}
int plies_vote_add(plies_vote* v, int label, const float* proba, int n) PLIES_NONBLOCKING {
  if (!v || !proba || n < 0 || std::size_t(n) != v->vote.classes()) return 0;
  return v->vote.add(label, proba) ? 1 : 0;
}
int plies_vote_decide(const plies_vote* v, int rule) PLIES_NONBLOCKING {
  if (!v || rule < 0 || rule >= int(plies::kEpisodeRules)) return -1;
  return v->vote.decide(plies::EpisodeRule(rule));
}
int plies_rule_from_name(const char* name) {
  plies::EpisodeRule r;
  return name && plies::parse_episode_rule(name, r) ? int(r) : -1;
}

const char* plies_last_error(void) { return g_error.c_str(); }

const char* plies_version(void) { return PLIES_VERSION; }

}  // extern "C"
