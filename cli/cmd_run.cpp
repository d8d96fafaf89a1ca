// plies run --model FILE --replay data.h5 [--rate 400] [--duration S] [--loop]:
// the 400 Hz loop on recorded (or simulated) readings. Feeds the dataset's
// readings one per period on absolute deadlines (infer/realtime_loop.hpp),
// pushes each into the engine, resets the engine at each episode's start and
// again at grasp onset (its first labelled reading), and prints the latency
// histogram, deadline misses and each episode's predictions (the vote over
// the last --vote labelled predictions, as the grasp policy decides).
#include <csignal>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "src/atomic_file.hpp"
#include "infer/engine.hpp"
#include "infer/latency_json.hpp"
#include "infer/realtime_loop.hpp"
#include "infer/vote.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"

namespace plies::cli {

namespace {

volatile bool g_stop = false;
void on_sigint(int) { g_stop = true; }

struct RunOptions {
  std::string model, replay, json, precision = "fp32";
  double rate = 400.0;
  double duration = 0;  // seconds; 0 = one pass over the dataset
  bool loop = false;
  int vote = 160;
  EpisodeRule rule = EpisodeRule::Mode;  // the reference policy's rule
  int cpu = -1;
  bool realtime = false;
  int episodes_shown = 40;
  double spin_us = 0;
};

struct EpisodeResult {
  int label = -1, vote = -1;
  std::size_t labelled = 0, correct = 0;
};

void print_histogram(const char* name, const LatencyHistogram& h) {
  std::printf("  %-9s p50 %8.1f us  p99 %8.1f us  p99.9 %8.1f us  max %8.1f us  mean %8.1f us\n", name,
              double(h.percentile(0.5)) / 1e3, double(h.percentile(0.99)) / 1e3, double(h.percentile(0.999)) / 1e3,
              double(h.max()) / 1e3, h.mean() / 1e3);
}

void run(const RunOptions& o) {
  EngineOptions eo;
  if (!stream::parse_precision(o.precision.c_str(), eo.precision))
    throw UsageError("--precision: '" + o.precision + "' is not one of fp32, bf16, int8");
  if (!(o.rate >= 1 && o.rate <= 100000)) throw UsageError("--rate: must be in [1, 100000] Hz");
  if (o.duration < 0) throw UsageError("--duration: must be >= 0 seconds");
  if (o.vote < 1) throw UsageError("--vote: must be >= 1");
  if (o.spin_us < 0 || o.spin_us * 1e-6 * o.rate >= 1) throw UsageError("--spin-us: must be >= 0 and below the period");
  check_outputs_spare_inputs({{"--json", o.json}}, {o.model, o.replay});
  const Dataset ds = read_dataset(o.replay);
  Engine eng = Engine::open(o.model, eo);
  if (ds.num_channels() != eng.channels())
    throw Error(o.replay + ": " + std::to_string(ds.num_channels()) + " channels per reading, the model " + o.model +
                " expects " + std::to_string(eng.channels()));
  if (ds.channels != eng.model().channels)
    std::fprintf(stderr, "plies run: warning: the dataset's channel names differ from the model's\n");
  const std::size_t N = ds.num_readings(), E = ds.num_episodes(), C = ds.num_channels();
  if (N == 0) throw Error(o.replay + ": no readings to replay");
  // Episode of each reading's start and grasp onset (first labelled reading; start if none).
  std::vector<std::size_t> onset(E);
  for (std::size_t e = 0; e < E; ++e) {
    onset[e] = std::size_t(ds.episode_offsets[e]);
    for (auto i = std::size_t(ds.episode_offsets[e]); i < std::size_t(ds.episode_offsets[e + 1]); ++i)
      if (ds.reading_label(i, e) >= 0) {
        onset[e] = i;
        break;
      }
  }
  const uint64_t ticks = o.duration > 0 ? uint64_t(o.duration * o.rate) : (o.loop ? UINT64_MAX : N);
  const bool wrap = o.loop || o.duration > 0;

  std::printf("plies run: %s (%s, %s weights%s) on %s: %zu episodes, %zu readings at %g Hz%s\n", o.model.c_str(),
              eng.kind().c_str(), o.precision.c_str(),
              eng.streaming_window() ? (", trailing window " + std::to_string(eng.streaming_window())).c_str() : "",
              o.replay.c_str(), E, N, o.rate,
              o.duration > 0 ? (", " + std::to_string(o.duration) + " s").c_str() : (o.loop ? ", looping" : ""));
  const std::string rt = realtime_setup(o.realtime, 80, o.cpu);
  if (!rt.empty()) std::fprintf(stderr, "plies run: could not set up: %s(running without)\n", rt.c_str());
  std::signal(SIGINT, on_sigint);

  // Per-episode results of the first pass (sized now: the loop does not allocate).
  std::vector<EpisodeResult> first_pass(E);
  std::vector<uint64_t> confusion(ds.num_classes() * ds.num_classes(), 0);  // [true, vote] over every pass
  Vote vote(std::size_t(o.vote), eng.classes());
  Prediction p;
  std::size_t r = 0, e = 0, pass = 0, labelled = 0, correct = 0, invalid = 0, episodes_done = 0, episodes_right = 0;
  EpisodeResult cur;

  const LoopStats st = run_periodic(
      o.rate, ticks,
      [&](uint64_t) {
        if (r == std::size_t(ds.episode_offsets[e]) || r == onset[e]) {
          eng.reset();
          vote.reset();
        }
        if (!eng.push(ds.reading(r), C, p)) ++invalid;
        const int32_t y = ds.reading_label(r, e);
        if (y >= 0 && p.valid) {
          vote.add(p);
          ++cur.labelled;
          cur.correct += p.label == y;
        }
        if (++r == std::size_t(ds.episode_offsets[e + 1])) {  // episode end
          cur.label = ds.labels[e];
          cur.vote = vote.decide(o.rule);
          if (pass == 0) first_pass[e] = cur;
          labelled += cur.labelled;
          correct += cur.correct;
          ++episodes_done;
          episodes_right += cur.vote == cur.label;
          if (cur.vote >= 0) ++confusion[std::size_t(cur.label) * ds.num_classes() + std::size_t(cur.vote)];
          cur = EpisodeResult();
          if (++e == E) {
            e = 0;
            r = 0;
            ++pass;
            if (!wrap) g_stop = true;
          }
        }
      },
      &g_stop, int64_t(o.spin_us * 1e3));

  std::printf("\n%llu readings in %.1f s (%.1f passes), period %.1f us\n", (unsigned long long)st.ticks, st.wall_s,
              double(st.ticks) / double(N), 1e6 / o.rate);
  std::printf("latency per reading (compute = engine push; response = release to done, incl. wake-up):\n");
  print_histogram("compute", st.compute);
  print_histogram("response", st.response);
  std::printf("deadline misses: %llu of %llu (%.4f%%) in %llu stalls; longest response at reading %llu (%.3f s)\n",
              (unsigned long long)st.misses, (unsigned long long)st.ticks,
              st.ticks ? 100.0 * double(st.misses) / double(st.ticks) : 0.0, (unsigned long long)st.miss_events,
              (unsigned long long)st.worst_tick, double(st.worst_tick) / o.rate);
  if (invalid) std::printf("invalid readings (NaN/Inf): %zu\n", invalid);
  std::printf("\nper episode (first pass; vote = %s of the last %d labelled predictions):\n", episode_rule_name(o.rule), o.vote);
  std::printf("  %7s %-14s %-14s %9s\n", "episode", "true", "vote", "readings");
  int shown = 0;
  for (std::size_t k = 0; k < E && (pass > 0 || k < e); ++k) {
    if (shown++ == o.episodes_shown) {
      std::printf("  ... (%zu more; --episodes-shown N)\n", E - k);
      break;
    }
    const auto& x = first_pass[k];
    std::printf("  %7zu %-14s %-14s %5zu/%-5zu\n", k, ds.classes[std::size_t(x.label)].c_str(),
                x.vote >= 0 ? ds.classes[std::size_t(x.vote)].c_str() : "(none)", x.correct, x.labelled);
  }
  std::printf("\nepisodes: %zu, vote correct %zu (%.1f%%); labelled readings: %zu, correct %zu (%.2f%%)\n",
              episodes_done, episodes_right, episodes_done ? 100.0 * double(episodes_right) / double(episodes_done) : 0.0,
              labelled, correct, labelled ? 100.0 * double(correct) / double(labelled) : 0.0);

  if (!o.json.empty()) {
    nlohmann::json j;
    j["model"] = o.model;
    j["kind"] = eng.kind();
    j["precision"] = o.precision;
    j["replay"] = o.replay;
    j["rate_hz"] = o.rate;
    j["readings"] = st.ticks;
    j["wall_s"] = st.wall_s;
    j["deadline_misses"] = st.misses;
    j["miss_events"] = st.miss_events;
    j["compute"] = latency_json(st.compute);
    j["response"] = latency_json(st.response);
    j["episodes"] = episodes_done;
    j["episode_vote_accuracy"] = episodes_done ? double(episodes_right) / double(episodes_done) : 0.0;
    j["reading_accuracy"] = labelled ? double(correct) / double(labelled) : 0.0;
    j["confusion_true_by_vote"] = confusion;
    j["realtime_setup_failed"] = rt;
    std::ofstream f(o.json);
    if (!(f << j.dump(2) << "\n")) throw Error(o.json + ": cannot write");
  }
}

}  // namespace

void add_run(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "run", "The real-time loop: replay a dataset's readings at the real rate through the engine and print the "
             "latency histogram (p50, p99, p99.9, max), deadline misses and predictions per episode.\n"
             "Examples:\n"
             "  plies run --model knn.plies --replay gray.h5 --duration 10\n"
             "  plies run --model cnn_lstm.plies --replay gray.h5 --rate 400 --json latency.json");
  auto o = std::make_shared<RunOptions>();
  sub->add_option("--model", o->model, "Native model file (deep or classical)")->required();
  sub->add_option("--replay", o->replay, "Dataset to replay (.h5)")->required();
  sub->add_option("--rate", o->rate, "Readings per second")->capture_default_str()->check(finite_number(0, true));
  sub->add_option("--duration", o->duration, "Replay for this many seconds, wrapping around the dataset (0 = one pass)")
      ->capture_default_str()->check(finite_number(0));
  sub->add_flag("--loop", o->loop, "Wrap around the dataset until --duration ends or Ctrl-C");
  sub->add_option("--precision", o->precision, "Deep weights: fp32, bf16 or int8")->capture_default_str();
  sub->add_option("--vote", o->vote, "Predictions per vote (the policy's mode window)")->capture_default_str();
  add_rule_option(sub, o->rule)->description(std::string("Episode decision over the last --vote predictions: ") +
                                             kEpisodeRuleNames + " (default mode, the grasp policy's rule)");
  sub->add_option("--cpu", o->cpu, "Pin the loop to this CPU (-1 = no pinning)")->capture_default_str()->check(whole_number(-1));
  sub->add_flag("--realtime", o->realtime, "SCHED_FIFO priority 80 and mlockall (needs privileges)");
  sub->add_option("--spin-us", o->spin_us,
                  "Wake this many us before each release and busy-wait to it (hides kernel wake-up latency)")
      ->capture_default_str()->check(finite_number(0));
  sub->add_option("--episodes-shown", o->episodes_shown, "Episodes listed in the per-episode table")
      ->capture_default_str()->check(whole_number(0));
  sub->add_option("--json", o->json, "Also write the results as JSON to this file")->check(non_empty_path());
  sub->callback([o] { run(*o); });
}

}  // namespace plies::cli
