// plies record --port DEV -o data.h5 --label NAME: the board's readings into
// a dataset, one episode per grasp (sensor/recorder.hpp: crash-safe, a
// kill -9 loses at most the last second). Grasps start and end by a line on
// stdin (typed, or a controller's: "start [LABEL]", "end", "discard",
// "label NAME", "quit"; an empty line toggles) or, with --auto, by contact
// against the no-contact baseline. A live view on a terminal.
#include <atomic>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <deque>

#include "cli/commands.hpp"
#include "cli/stdin_commands.hpp"
#include "sensor/contact.hpp"
#include "sensor/recorder.hpp"
#include "sensor/serial_reader.hpp"
#include "src/error.hpp"

namespace plies::cli {

namespace {

std::atomic<bool> g_stop{false};  // lock-free: set from a signal handler, read by other threads
void on_signal(int) { g_stop = true; }

struct RecordOptions {
  std::string port, output, label, variant = "binary";
  int chips = 5;
  double rate = 400, flush = 1.0, duration = 0, threshold = 25;
  bool automatic = false, quiet = false;
};

void record(const RecordOptions& o) {
  sensor::StreamFormat fmt;
  if (!sensor::parse_variant(o.variant, fmt.variant))
    throw UsageError("--variant: '" + o.variant + "' is not one of binary, ascii");
  fmt.chips = o.chips;
  if (o.label.empty()) throw UsageError("--label: give the class of the grasps to record (e.g. '2 layers')");
  // The port first: a missing board leaves no file behind.
  sensor::SerialReader reader(o.port, fmt);
  sensor::RecorderOptions ro;
  ro.path = o.output;
  ro.format = fmt;
  ro.rate_hz = o.rate;
  ro.flush_s = o.flush;
  ro.source = "recorded: plies record --port " + o.port;
  sensor::Recorder rec(ro);
  sensor::ContactDetector contact(fmt.chips, sensor::ContactOptions::at(o.rate, o.threshold));
  const bool view = !o.quiet && ::isatty(1);
  reader.set_on_status([&](const std::string& m) {
    std::printf("%s%s: %s\n", view ? "\r\033[K" : "", o.port.c_str(), m.c_str());
    std::fflush(stdout);
    contact.reset();
  });
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  std::printf("plies record: %s -> %s (%zu episodes there already), class '%s'. %s\n", o.port.c_str(),
              o.output.c_str(), rec.episodes(), o.label.c_str(),
              o.automatic ? "Grasps start at contact and end at release (--auto)."
                          : "'start [LABEL]' or Enter starts a grasp, 'end' or Enter ends it, 'discard', 'quit'.");
  std::fflush(stdout);

  std::string label = o.label, line;
  Commands commands;
  sensor::Sample s;
  std::array<float, 3 * sensor::kMaxChips> x{};
  std::deque<double> last_second;  // arrival times, for the rate shown
  double next_view = 0, grasp_t0 = 0;
  const double t_end = o.duration > 0 ? sensor::monotonic_s() + o.duration : 1e300;
  const auto begin = [&] {
    rec.begin(label);
    grasp_t0 = sensor::monotonic_s();
  };
  const auto end = [&] {
    if (!rec.recording()) return;
    const std::size_t n = rec.open_readings();
    rec.end();
    std::printf("%sepisode %zu: '%s', %zu readings, %.2f s, saved\n", view ? "\r\033[K" : "", rec.episodes() - 1,
                rec.label().c_str(), n, sensor::monotonic_s() - grasp_t0);
    std::fflush(stdout);
  };
  while (!g_stop && sensor::monotonic_s() < t_end) {
    while (commands.next(line)) {
      if (line.empty()) {
        if (rec.recording()) end();
        else begin();
      } else if (line == "start" || line.rfind("start ", 0) == 0) {
        if (line.size() > 6) label = line.substr(6);
        end();
        begin();
      } else if (line == "end") {
        end();
      } else if (line == "discard") {
        if (rec.recording()) std::printf("discarded the open episode (%zu readings)\n", rec.open_readings());
        std::fflush(stdout);  // a controller reading stdout sees it now, as it sees "saved"
        rec.discard();
      } else if (line.rfind("label ", 0) == 0 && line.size() > 6) {  // the open grasp and the next ones
        label = line.substr(6);
        if (rec.recording() && label != rec.label()) {
          std::printf("%sthe open episode is '%s' now (was '%s')\n", view ? "\r\033[K" : "", label.c_str(),
                      rec.label().c_str());
          std::fflush(stdout);
        }
        rec.relabel(label);
      } else if (line == "quit") {
        g_stop = true;
      } else {
        std::fprintf(stderr, "plies record: unknown command '%s' (start [LABEL], end, discard, label NAME, quit)\n",
                     line.c_str());
      }
    }
    if (g_stop) break;
    rec.tick();
    if (!reader.next(s, 20)) continue;
    s.packet.field(x.data());
    const auto ev = contact.update(x.data());
    if (o.automatic && ev == sensor::ContactDetector::Event::Contact) begin();
    rec.add(s);
    if (o.automatic && ev == sensor::ContactDetector::Event::Release) end();
    last_second.push_back(s.time_s);
    while (!last_second.empty() && last_second.front() < s.time_s - 1.0) last_second.pop_front();
    if (view && s.time_s >= next_view) {
      next_view = s.time_s + 0.2;
      const sensor::ReaderCounters c = reader.counters();
      std::printf("\r\033[K%s %3zu ep | %.0f Hz | dB uT", rec.recording() ? "REC" : "   ", rec.episodes(),
                  double(last_second.size()));
      for (int k = 0; k < fmt.chips; ++k) std::printf(" %5.1f", double(contact.chip_change(k)));
      std::printf(" | dropped %llu B in %llu resyncs | %s", (unsigned long long)c.parser.bytes_dropped,
                  (unsigned long long)c.parser.resyncs,
                  rec.recording() ? (std::to_string(rec.open_readings()) + " readings of '" + rec.label() + "'").c_str()
                                  : (contact.ready() ? "ready" : "baseline..."));
      std::fflush(stdout);
    }
  }
  if (rec.recording())
    std::printf("%sthe open episode (%zu readings) is kept as incomplete (complete = 0)\n", view ? "\r\033[K" : "",
                rec.open_readings());
  rec.tick();
  rec.sync();
  const sensor::ReaderCounters c = reader.counters();
  std::printf("%s%s: %zu complete episodes; link: %llu packets, %llu bytes dropped in %llu resyncs, %llu disconnects\n",
              view ? "\r\033[K" : "", o.output.c_str(), rec.episodes(), (unsigned long long)c.parser.packets,
              (unsigned long long)c.parser.bytes_dropped, (unsigned long long)c.parser.resyncs,
              (unsigned long long)c.disconnects);
}

}  // namespace

void add_record(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "record",
      "Record the ReSkin board into a dataset, one episode per grasp (docs/sensor.md). The file is rewritten whole "
      "at every episode's end and every --flush seconds while one is open, always by rename, so it is a valid "
      "dataset at every instant: a crash or kill -9 loses at most the last --flush seconds. An existing recording "
      "is appended to.\n"
      "Grasps: 'start [LABEL]' (or Enter) and 'end' (or Enter) on stdin, typed or from a controller; 'discard' drops "
      "the open one; 'label NAME' changes the class of the open grasp and the next ones; 'quit'. With --auto, contact starts a grasp and release ends it.\n"
      "Examples:\n"
      "  plies record --port /dev/ttyACM0 -o towel.h5 --label '2 layers'\n"
      "  plies record --port /dev/ttyACM0 -o towel.h5 --label '1 layer' --auto");
  auto o = std::make_shared<RecordOptions>();
  sub->add_option("--port", o->port, "The board's serial port (e.g. /dev/ttyACM0, or plies emulate's --link)")->required();
  sub->add_option("-o,--output", o->output, "Dataset file to write or append to (.h5)")->required()->check(dataset_path());
  sub->add_option("--label", o->label, "Class of the grasps (a new name becomes a new class)")->required();
  sub->add_option("--variant", o->variant, "Stream variant: binary (82-byte packets) or ascii")->capture_default_str();
  sub->add_option("--chips", o->chips, "Chips on the board")->capture_default_str()->check(whole_number(1, sensor::kMaxChips));
  sub->add_option("--rate", o->rate, "Nominal rate stored in the file, Hz")->capture_default_str()->check(finite_number(0, true));
  sub->add_option("--flush", o->flush, "Seconds between writes while a grasp is open (the most a crash loses)")
      ->capture_default_str()->check(finite_number(0, true));
  sub->add_flag("--auto", o->automatic, "Start a grasp at contact and end it at release");
  sub->add_option("--contact-threshold", o->threshold, "--auto: field change of a chip that means contact, uT")
      ->capture_default_str()->check(finite_number(0, true));
  sub->add_option("--duration", o->duration, "Stop after this many seconds (0 = at 'quit' or Ctrl-C)")
      ->capture_default_str()->check(finite_number(0));
  sub->add_flag("-q,--quiet", o->quiet, "No live view");
  sub->callback([o] { record(*o); });
}

}  // namespace plies::cli
