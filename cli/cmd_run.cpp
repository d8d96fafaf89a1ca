// plies run --model FILE (--replay data.h5 | --port DEV): the 400 Hz loop.
// --replay feeds a dataset's readings one per period on absolute deadlines
// (infer/realtime_loop.hpp), resets at each episode's start and again at
// grasp onset (its first labelled reading), and prints the latency
// histogram, deadline misses and each episode's predictions.
// --port reads the ReSkin board (sensor/serial_reader.hpp): each reading is
// classified as it arrives; grasps start and end on "start" / "end" lines on
// stdin (a controller, or a person at the terminal).
// Both call the same Grasp (engine push + vote over the last --vote
// predictions, as the grasp policy decides): one code path from reading to
// decision.
#include <poll.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <csignal>
#include <cstdio>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "cli/commands.hpp"
#include "cli/stdin_commands.hpp"
#include "src/atomic_file.hpp"
#include "infer/engine.hpp"
#include "infer/latency_json.hpp"
#include "infer/realtime_loop.hpp"
#include "infer/vote.hpp"
#include "src/error.hpp"
#include "src/number_text.hpp"
#include "src/hdf5_store.hpp"
#include "sensor/drift.hpp"
#include "sensor/serial_reader.hpp"

namespace plies::cli {

namespace {

std::atomic<bool> g_stop{false};  // lock-free: set from a signal handler, read by other threads
void on_sigint(int) { g_stop = true; }

struct RunOptions {
  std::string model, replay, port, json, precision = "fp32", variant = "binary";
  int chips = 0;
  bool each_reading = false, rebaseline = false;
  double contact_threshold = 25;
  double rate = 0;  // --replay: readings per second; 0 = the dataset's rate (400 Hz if it has none)
  double duration = 0;  // seconds; 0 = one pass over the dataset
  bool loop = false;
  int vote = 160;
  EpisodeRule rule = EpisodeRule::Mode;  // the reference policy's rule
  int cpu = -1;
  bool realtime = false;
  int episodes_shown = 40;
  double spin_us = 0;
};

// One grasp: the engine's state and the vote over its predictions.
class Grasp {
 public:
  Grasp(Engine& eng, std::size_t vote, EpisodeRule rule) : eng_(eng), vote_(vote, eng.classes()), rule_(rule) {}
  void start() noexcept {
    eng_.reset();
    vote_.reset();
    readings_ = 0;
  }
  // Pushes one reading; `votes` says whether its prediction joins the vote.
  const Prediction& push(const float* x, std::size_t C, bool votes) noexcept {
    if (!eng_.push(x, C, p_)) ++invalid_;
    if (votes && p_.valid) vote_.add(p_);
    ++readings_;
    return p_;
  }
  int decide() const noexcept { return vote_.decide(rule_); }
  std::size_t voted() const noexcept { return vote_.size(); }
  std::size_t readings() const noexcept { return readings_; }
  std::size_t invalid() const noexcept { return invalid_; }

 private:
  Engine& eng_;
  Vote vote_;
  EpisodeRule rule_;
  Prediction p_;
  std::size_t readings_ = 0, invalid_ = 0;
};

// The drift check (and with --rebaseline the correction) over the model's
// training baseline; null when the readings are not 3 fluxes per chip.
std::unique_ptr<sensor::Rebaseliner> make_rebaseliner(const RunOptions& o, const Engine& eng, double rate_hz) {
  const std::size_t C = eng.channels();
  const TrainingBaseline& b = eng.model().baseline;
  if (C % 3 != 0 || C / 3 > std::size_t(sensor::kMaxChips)) {
    if (o.rebaseline) throw UsageError("--rebaseline: the model's " + std::to_string(C) + " channels are not 3 fluxes per chip");
    return nullptr;
  }
  if (o.rebaseline && b.empty())
    throw Error(o.model + ": the file holds no training baseline (trained before plies 0.1's drift check); "
                "retrain it with plies train to use --rebaseline");
  return std::make_unique<sensor::Rebaseliner>(int(C / 3), sensor::ContactOptions::at(rate_hz, o.contact_threshold), b.lo,
                                               b.hi, b.centre, o.rebaseline);
}

std::string drift_message(const sensor::Rebaseliner& rb, const Engine& eng) {
  const int c = rb.worst_channel();
  char m[256];
  std::snprintf(m, sizeof m,
                "drift: the no-contact field of %s is %.1f uT, %.1f uT past the training range %.1f .. %.1f (and its "
                "margin)%s",
                eng.model().channels[std::size_t(c)].c_str(), double(rb.baseline(c)), double(rb.excess_ut()),
                double(rb.lo(c)), double(rb.hi(c)), rb.has_range() ? "; --rebaseline corrects for it" : "");
  return m;
}

struct EpisodeResult {
  int label = -1, vote = -1;
  std::size_t labelled = 0, correct = 0;
};

void print_histogram(const char* name, const LatencyHistogram& h) {
  if (h.count() == 0) {  // nothing classified (a port with no grasp): not a latency of 0 us
    std::printf("  %-9s none (no reading classified)\n", name);
    return;
  }
  std::printf("  %-9s p50 %8.1f us  p99 %8.1f us  p99.9 %8.1f us  max %8.1f us  mean %8.1f us\n", name,
              double(h.percentile(0.5)) / 1e3, double(h.percentile(0.99)) / 1e3, double(h.percentile(0.999)) / 1e3,
              double(h.max()) / 1e3, h.mean() / 1e3);
}

// --rate: the replay's pace, or the board's nominal rate with --port.
void check_rate(double hz) {
  if (!(hz >= 1 && hz <= 100000)) throw UsageError("--rate: must be in [1, 100000] Hz");
}

void run_replay(const RunOptions& given, Engine& eng) {
  const Dataset ds = read_dataset(given.replay);
  // The recording's own rate unless told otherwise (a 100 Hz recording was
  // replayed at 400 Hz, where "the real rate" was promised).
  RunOptions o = given;
  if (o.rate == 0) o.rate = ds.rate_hz > 0 ? ds.rate_hz : 400.0;
  check_rate(o.rate);
  if (o.spin_us < 0 || o.spin_us * 1e-6 * o.rate >= 1)
    throw UsageError("--spin-us: must be >= 0 and below the period (" + number_text(1e6 / o.rate) + " us at " +
                     number_text(o.rate) + " Hz), not " + number_text(o.spin_us));
  if (ds.num_channels() != eng.channels())
    throw Error(o.replay + ": " + std::to_string(ds.num_channels()) + " channels per reading, the model " + o.model +
                " expects " + std::to_string(eng.channels()));
  // Refused as evaluate and predict refuse it (it was a warning here): the
  // model reads channels by position, and other names mean other sensors.
  check_channel_names(eng.model().channels, ds, o.model, o.replay);
  // The vote is the model's class, the label the data's: they must be one list
  // (other classes indexed the data's confusion matrix past its end).
  check_class_names(eng.class_names(), ds, o.model, o.replay);
  const std::size_t N = ds.num_readings(), E = ds.num_episodes(), C = ds.num_channels();
  if (N == 0) throw Error(o.replay + ": no readings to replay");
  // Episode of each reading's start and grasp onset (first labelled reading; start if none).
  std::vector<std::size_t> onset(E);
  for (std::size_t e = 0; e < E; ++e) onset[e] = ds.labelled_range(e).first;
  const uint64_t ticks = o.duration > 0 ? uint64_t(o.duration * o.rate) : (o.loop ? UINT64_MAX : N);
  const bool wrap = o.loop || o.duration > 0;

  std::printf("plies run: %s (%s, %s weights%s) on %s: %zu episodes, %zu readings at %g Hz%s\n", o.model.c_str(),
              eng.kind().c_str(), stream::precision_name(eng.model().precision),
              eng.streaming_window() ? (", trailing window " + std::to_string(eng.streaming_window())).c_str() : "",
              o.replay.c_str(), E, N, o.rate,
              o.duration > 0 ? (", " + CLI::detail::to_string(o.duration) + " s").c_str() : (o.loop ? ", looping" : ""));
  std::fflush(stdout);  // the header now, not at exit: a supervisor or pipe sees the replay has begun
  const std::string rt = realtime_setup(o.realtime, 80, o.cpu);
  if (!rt.empty()) std::fprintf(stderr, "plies run: could not set up: %s(running without)\n", rt.c_str());
  std::signal(SIGINT, on_sigint);
  std::signal(SIGTERM, on_sigint);  // a supervisor's stop (systemd) ends a replay with its summary, as Ctrl-C does

  // Per-episode results of the first pass (sized now: the loop does not allocate).
  std::vector<EpisodeResult> first_pass(E);
  std::vector<uint64_t> confusion(ds.num_classes() * ds.num_classes(), 0);  // [true, vote] over every pass
  Grasp grasp(eng, std::size_t(o.vote), o.rule);
  const auto rb = make_rebaseliner(o, eng, ds.rate_hz > 0 ? ds.rate_hz : o.rate);
  uint64_t drifted = 0;
  std::string first_drift;
  std::size_t r = 0, e = 0, pass = 0, labelled = 0, correct = 0, invalid = 0, episodes_done = 0, episodes_right = 0;
  EpisodeResult cur;

  const LoopStats st = run_periodic(
      o.rate, ticks,
      [&](uint64_t) {
        if (r == std::size_t(ds.episode_offsets[e]) || r == onset[e]) grasp.start();
        const int32_t y = ds.reading_label(r, e);
        const float* x = ds.reading(r);
        if (rb) {
          x = rb->apply(x, y >= 0 ? 1 : 0);  // labelled readings are the grasp; the rest, the open gripper
          if (rb->drifted() && drifted++ == 0) first_drift = drift_message(*rb, eng);  // once: allocates
        }
        const Prediction& p = grasp.push(x, C, y >= 0);
        if (y >= 0 && p.valid) {
          ++cur.labelled;
          cur.correct += p.label == y;
        }
        if (++r == std::size_t(ds.episode_offsets[e + 1])) {  // episode end
          cur.label = ds.labels[e];
          cur.vote = grasp.decide();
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
  invalid = grasp.invalid();
  if (rb && !eng.model().baseline.empty())
    std::printf("baseline: %s%s\n", drifted ? (std::to_string(drifted) + " readings past the training range; first " + first_drift).c_str()
                                            : "within the training range throughout",
                o.rebaseline ? " (re-baselined)" : "");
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
    j["precision"] = stream::precision_name(eng.model().precision);  // classical models: always fp32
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
    // [true][vote] rows of episode counts, as evaluate's and cv's confusion_counts.
    nlohmann::json rows = nlohmann::json::array();
    for (std::size_t t = 0, K = ds.num_classes(); t < K; ++t)
      rows.push_back(std::vector<uint64_t>(confusion.begin() + long(t * K), confusion.begin() + long((t + 1) * K)));
    j["confusion_true_by_vote"] = rows;
    j["realtime_setup_failed"] = rt;
    write_text_atomic(o.json, j.dump(2) + "\n");
  }
  if (eng.model().deep) note_rate_mismatch("run", eng.model().baseline, ds.rate_hz, o.model, o.replay);
}

void run_port(const RunOptions& o, Engine& eng) {
  sensor::StreamFormat fmt;
  if (!sensor::parse_variant(o.variant, fmt.variant))
    throw UsageError("--variant: '" + o.variant + "' is not one of binary, ascii");
  if (o.rate != 0) check_rate(o.rate);
  fmt.chips = o.chips ? o.chips : int(eng.channels() / 3);
  if (fmt.channels() != eng.channels())
    throw Error(o.model + ": the model expects " + std::to_string(eng.channels()) + " channels per reading; a board of " +
                std::to_string(fmt.chips) + " chips sends " + std::to_string(fmt.channels()) + " (3 per chip)");
  sensor::SerialReader reader(o.port, fmt);
  const bool jsonl = o.json == "-";
  if (jsonl) std::setvbuf(stdout, nullptr, _IOLBF, 0);  // one event, one write: a controller reads it at once
  reader.set_on_status([&](const std::string& msg) {
    if (jsonl) std::printf("{\"event\":\"link\",\"message\":%s}\n", nlohmann::json(msg).dump().c_str());
    std::fprintf(stderr, "plies run: %s: %s\n", o.port.c_str(), msg.c_str());
  });
  std::signal(SIGINT, on_sigint);
  std::signal(SIGTERM, on_sigint);
  const std::size_t C = fmt.channels(), K = std::size_t(eng.classes());
  const auto& classes = eng.model().classes;
  if (jsonl)
    std::printf("{\"event\":\"ready\",\"port\":%s,\"model\":%s,\"kind\":\"%s\",\"channels\":%zu,\"classes\":%s}\n",
                nlohmann::json(o.port).dump().c_str(), nlohmann::json(o.model).dump().c_str(), eng.kind().c_str(), C,
                nlohmann::json(classes).dump().c_str());
  else
    std::printf("plies run: %s (%s) on %s (%s variant, %d chips). Type 'start' when the gripper closes, 'end' when it "
                "has, 'quit' to stop.\n",
                o.model.c_str(), eng.kind().c_str(), o.port.c_str(), o.variant.c_str(), fmt.chips);
  std::fflush(stdout);

  Grasp grasp(eng, std::size_t(o.vote), o.rule);
  // The baseline's time constants are in readings: a 100 Hz board at 400's
  // would follow drift 4 times slower than it says.
  const auto rb = make_rebaseliner(o, eng, o.rate > 0 ? o.rate : 400.0);
  bool was_drifted = false;
  double last_drift_note = -1e300;
  uint64_t drifted = 0;
  Commands commands;
  LatencyHistogram compute, response;
  sensor::Sample s;
  std::array<float, 3 * sensor::kMaxChips> x{};
  bool collecting = false;
  std::size_t grasps = 0;
  uint64_t readings = 0;
  double grasp_t0 = 0;
  const double t_end = o.duration > 0 ? sensor::monotonic_s() + o.duration : 1e300;
  std::string line;
  char out[64 + 16 * kMaxClasses];
  while (!g_stop && sensor::monotonic_s() < t_end) {
    while (commands.next(line)) {
      if (line == "start") {
        // A second 'start' (a controller that retried, a person who typed it
        // twice) restarts the open grasp; said, so its readings are not lost unseen.
        const std::size_t discarded = collecting ? grasp.readings() : 0;
        if (collecting)
          std::fprintf(stderr, "plies run: 'start' during grasp %zu: restarted it, %zu readings discarded\n", grasps,
                       discarded);
        if (jsonl)
          std::printf("{\"event\":\"start\",\"grasp\":%zu,\"restarted\":%s,\"discarded\":%zu}\n", grasps,
                      collecting ? "true" : "false", discarded);
        grasp.start();
        collecting = true;
        grasp_t0 = sensor::monotonic_s();
      } else if (line == "end") {
        if (!collecting) {
          std::fprintf(stderr, "plies run: 'end' without 'start': ignored\n");
          continue;
        }
        collecting = false;
        const int d = grasp.decide();
        const double secs = sensor::monotonic_s() - grasp_t0;
        if (jsonl)
          std::printf("{\"event\":\"decision\",\"grasp\":%zu,\"label\":%d,\"class\":%s,\"rule\":\"%s\","
                      "\"voted\":%zu,\"readings\":%zu,\"seconds\":%.3f}\n",
                      grasps, d, nlohmann::json(d >= 0 ? classes[std::size_t(d)] : "").dump().c_str(),
                      episode_rule_name(o.rule), grasp.voted(), grasp.readings(), secs);
        else
          std::printf("grasp %zu: %s (%s of the last %zu of %zu readings, %.2f s)\n", grasps,
                      d >= 0 ? classes[std::size_t(d)].c_str() : "(no valid reading)", episode_rule_name(o.rule),
                      grasp.voted(), grasp.readings(), secs);
        ++grasps;
      } else if (line == "quit") {
        g_stop = true;
      } else if (!line.empty()) {
        std::fprintf(stderr, "plies run: unknown command '%s' (start, end, quit)\n", line.c_str());
      }
    }
    if (g_stop) break;
    if (!reader.next(s, 5)) continue;
    ++readings;
    s.packet.field(x.data());
    const float* in = x.data();
    if (rb) {  // every reading, grasp or not: the baseline follows the field between grasps
      in = rb->apply(in, collecting ? 1 : -1);  // a grasp touches; between grasps, the detector decides
      drifted += rb->drifted();
      if (rb->drifted() && !was_drifted && s.time_s - last_drift_note > 10.0) {
        last_drift_note = s.time_s;
        const std::string m = drift_message(*rb, eng);
        if (jsonl) std::printf("{\"event\":\"drift\",\"message\":%s}\n", nlohmann::json(m).dump().c_str());
        std::fprintf(stderr, "plies run: %s\n", m.c_str());
      }
      was_drifted = rb->drifted();
    }
    if (!collecting) continue;
    const double t_in = sensor::monotonic_s();
    const Prediction& p = grasp.push(in, C, true);
    const double t_done = sensor::monotonic_s();
    compute.add(int64_t((t_done - t_in) * 1e9));
    response.add(int64_t((t_done - s.time_s) * 1e9));
    if (o.each_reading) {
      if (jsonl) {
        int n = std::snprintf(out, sizeof out, "{\"event\":\"reading\",\"seq\":%llu,\"label\":%d,\"done_s\":%.6f,\"proba\":[",
                              (unsigned long long)s.seq, p.label, t_done);
        for (std::size_t k = 0; k < K; ++k) n += std::snprintf(out + n, sizeof out - std::size_t(n), k ? ",%.6g" : "%.6g", double(p.proba[k]));
        std::snprintf(out + n, sizeof out - std::size_t(n), "]}\n");
        std::fputs(out, stdout);
      } else {
        std::printf("  %llu %s\n", (unsigned long long)s.seq, p.valid ? classes[std::size_t(p.label)].c_str() : "(invalid)");
      }
    }
  }
  const sensor::ReaderCounters c = reader.counters();
  nlohmann::json j;
  j["model"] = o.model;
  j["kind"] = eng.kind();
  j["port"] = o.port;
  j["readings"] = readings;
  j["grasps"] = grasps;
  j["compute"] = latency_json(compute);
  j["response"] = latency_json(response);
  j["invalid"] = grasp.invalid();
  j["drifted_readings"] = drifted;
  j["link"] = {{"packets", c.parser.packets}, {"bytes", c.parser.bytes}, {"bytes_dropped", c.parser.bytes_dropped},
               {"resyncs", c.parser.resyncs}, {"implausible", c.parser.implausible},
               {"truncated_bytes", c.parser.truncated_bytes}, {"crlf_inside", c.parser.crlf_inside},
               {"disconnects", c.disconnects},
               {"reconnects", c.reconnects}};
  if (jsonl) {
    j["event"] = "summary";
    std::printf("%s\n", j.dump().c_str());
  } else {
    std::printf("\n%llu readings, %zu grasps; latency per classified reading (compute = engine push; response = arrival "
                "to prediction):\n", (unsigned long long)readings, grasps);
    print_histogram("compute", compute);
    print_histogram("response", response);
    std::printf("link: %llu packets, %llu bytes, %llu dropped in %llu resyncs, %llu implausible, %llu cut by a "
                "disconnect, %llu packets with CR LF inside, %llu disconnects, %llu reconnects\n",
                (unsigned long long)c.parser.packets, (unsigned long long)c.parser.bytes,
                (unsigned long long)c.parser.bytes_dropped, (unsigned long long)c.parser.resyncs,
                (unsigned long long)c.parser.implausible, (unsigned long long)c.parser.truncated_bytes,
                (unsigned long long)c.parser.crlf_inside, (unsigned long long)c.disconnects,
                (unsigned long long)c.reconnects);
  }
  if (!jsonl && !o.json.empty()) write_text_atomic(o.json, j.dump(2) + "\n");
  if (eng.model().deep) note_rate_mismatch("run", eng.model().baseline, o.rate, o.model, o.port + " (--rate)");
}

void run(const RunOptions& o) {
  EngineOptions eo;
  if (!stream::parse_precision(o.precision.c_str(), eo.precision))
    throw UsageError("--precision: '" + o.precision + "' is not one of fp32, bf16, int8");
  if (o.duration < 0) throw UsageError("--duration: must be >= 0 seconds");
  if (o.vote < 1 || std::size_t(o.vote) > kMaxVoteWindow)
    throw UsageError("--vote: must be 1.." + std::to_string(kMaxVoteWindow) + " predictions, not " +
                     std::to_string(o.vote));
  if (o.replay.empty() == o.port.empty()) throw UsageError("give one of --replay FILE and --port DEV");
  if (o.cpu >= 0) {  // a CPU this process may not run on was a note ("could not set up"), then an unpinned run
    const std::vector<int> may = allowed_cpus();
    if (!may.empty() && std::find(may.begin(), may.end(), o.cpu) == may.end()) {
      std::string list;  // as ranges: 0-63,128-191
      for (std::size_t i = 0; i < may.size(); ++i) {
        std::size_t j = i;
        while (j + 1 < may.size() && may[j + 1] == may[j] + 1) ++j;
        list += (list.empty() ? "" : ",") + std::to_string(may[i]) + (j > i ? "-" + std::to_string(may[j]) : "");
        i = j;
      }
      throw UsageError("--cpu " + std::to_string(o.cpu) + ": not a CPU this process may run on (" + list + ")");
    }
  }
  if (o.json == "-" && !o.replay.empty()) throw UsageError("--json -: JSON lines are for --port; give a file with --replay");
  check_outputs_spare_inputs({{"--json", o.json == "-" ? "" : o.json}}, {o.model, o.replay});
  Engine eng = Engine::open(o.model, eo);  // refuses bf16 and int8 for a classical model
  if (!o.port.empty()) return run_port(o, eng);
  run_replay(o, eng);
}

}  // namespace

void add_run(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "run", "The real-time loop. --replay: a dataset's readings at the real rate through the engine, with the latency "
             "histogram (p50, p99, p99.9, max), deadline misses and predictions per episode. --port: the live ReSkin "
             "board (docs/sensor.md); each reading is classified as it arrives, and a grasp is decided between a "
             "'start' and an 'end' line on stdin (typed, or sent by a controller; 'quit' stops).\n"
             "Examples:\n"
             "  plies run --model knn.plies --replay gray.h5 --duration 10\n"
             "  plies run --model cnn_lstm.plies --replay gray.h5 --rate 400 --json latency.json\n"
             "  plies run --model cnn_lstm.plies --port /dev/ttyACM0\n"
             "  controller | plies run --model cnn_lstm.plies --port /dev/ttyACM0 --json - --each-reading");
  auto o = std::make_shared<RunOptions>();
  sub->add_option("--model", o->model, "Native model file (deep or classical)")->required();
  auto* replay = sub->add_option("--replay", o->replay, "Dataset to replay (.h5)");
  auto* port = sub->add_option("--port", o->port, "The board's serial port (e.g. /dev/ttyACM0, or plies emulate's --link)");
  replay->excludes(port);
  auto* variant = sub->add_option("--variant", o->variant, "--port: stream variant, binary (82-byte packets) or ascii")
                      ->capture_default_str();
  auto* chips = sub->add_option("--chips", o->chips, "--port: chips on the board (0 = the model's channels / 3)")
                    ->capture_default_str()
                    ->check(whole_number(0, sensor::kMaxChips));
  auto* each = sub->add_flag("--each-reading", o->each_reading, "--port: print every reading's prediction while a grasp is on");
  sub->add_flag("--rebaseline", o->rebaseline,
                "Follow the no-contact field and give the model x - (baseline - training centre), so drift does not "
                "reach it (docs/sensor.md); without it the drift is only reported");
  sub->add_option("--contact-threshold", o->contact_threshold, "Field change of a chip that means contact, uT (baseline tracking)")
      ->capture_default_str()->check(finite_number(0, true));
  sub->add_option("--rate", o->rate,
                  "--replay: readings per second (default: the dataset's rate, 400 if it stores none); "
                  "--port: the board's nominal rate, for the drift check's time constants (default 400, "
                  "the ReSkin firmware's; the board sets its own pace)")
      ->check(finite_number(0, true));
  sub->add_option("--duration", o->duration,
                  "Seconds to run: --replay wraps around the dataset (0 = one pass); --port stops (0 = until 'quit')")
      ->capture_default_str()->check(finite_number(0));
  auto* loop = sub->add_flag("--loop", o->loop, "--replay: wrap around the dataset until --duration ends or Ctrl-C");
  sub->add_option("--precision", o->precision, "Deep weights: fp32, bf16 or int8")->capture_default_str();
  sub->add_option("--vote", o->vote, "Predictions per vote (the policy's mode window)")->capture_default_str();
  add_rule_option(sub, o->rule)->description(std::string("Episode decision over the last --vote predictions: ") +
                                             kEpisodeRuleNames + " (default mode, the grasp policy's rule)");
  auto* cpu = sub->add_option("--cpu", o->cpu, "--replay: pin the loop to this CPU (-1 = no pinning)")
                  ->capture_default_str()
                  ->check(whole_number(-1));
  auto* realtime =
      sub->add_flag("--realtime", o->realtime, "--replay: SCHED_FIFO priority 80 and mlockall (needs privileges)");
  auto* spin = sub->add_option("--spin-us", o->spin_us,
                               "--replay: wake this many us before each release and busy-wait to it (hides kernel "
                               "wake-up latency)")
                   ->capture_default_str()
                   ->check(finite_number(0));
  auto* shown = sub->add_option("--episodes-shown", o->episodes_shown, "--replay: episodes listed in the per-episode table")
                    ->capture_default_str()
                    ->check(whole_number(0));
  sub->add_option("--json", o->json, "Also write the results as JSON to this file; with --port, '-' prints JSON lines "
                                     "on stdout instead (events ready, start, reading, decision, link, summary)")
      ->check(non_empty_path());
  // An option of the other mode did nothing, without a word (--replay took
  // --chips and ignored it); with neither mode given, run() says to give one.
  const std::vector<CLI::Option*> port_only = {variant, chips, each}, replay_only = {loop, cpu, realtime, spin, shown};
  sub->callback([=] {
    if (replay->count() != port->count())
      for (CLI::Option* x : replay->count() ? port_only : replay_only)
        if (x->count())
          throw UsageError(x->get_name() + " is for " + (replay->count() ? "--port" : "--replay") + ", not " +
                           (replay->count() ? "--replay" : "--port"));
    run(*o);
  });
}

}  // namespace plies::cli
