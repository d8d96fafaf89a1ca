// plies emulate --replay data.h5 --link /tmp/reskin: a ReSkin board on a
// pseudo-terminal, sending a dataset's readings as the firmware's byte stream
// at the board's rate, with faults on request (sensor/board_emulator.hpp).
#include <atomic>
#include <csignal>
#include <algorithm>
#include <cstdio>
#include <vector>

#include "cli/commands.hpp"
#include "sensor/board_emulator.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/number_text.hpp"

namespace plies::cli {

namespace {

std::atomic<bool> g_stop{false};  // lock-free: set from a signal handler, read by other threads
void on_signal(int) { g_stop = true; }

struct EmulateOptions {
  std::string replay, link, faults = "none", variant = "binary";
  double rate = 400, duration = 0, temperature = 30, wait_reader = 0;
  bool loop = false;
  uint64_t seed = 1;
  int chips = 0;
};

void emulate(const EmulateOptions& o) {
  sensor::EmulatorOptions eo;
  if (!sensor::parse_variant(o.variant, eo.format.variant))
    throw UsageError("--variant: '" + o.variant + "' is not one of binary, ascii");
  eo.faults = sensor::EmulatorFaults::parse(o.faults);
  const Dataset ds = read_dataset(o.replay);
  const std::size_t C = ds.num_channels();
  eo.format.chips = o.chips ? o.chips : int(C / 3);
  const std::size_t sent = std::size_t(3 * eo.format.chips);
  if (o.chips == 0 && (C % 3 != 0 || C == 0))
    throw Error(o.replay + ": " + std::to_string(C) + " channels per reading; a board sends 3 per chip (Bx, By, Bz)");
  if (sent > C)
    throw UsageError("--chips " + std::to_string(o.chips) + ": a board of " + std::to_string(o.chips) + " chips sends " +
                     std::to_string(sent) + " fluxes, " + o.replay + " has " + std::to_string(C) + " channels");
  if (sent > std::size_t(3 * sensor::kMaxChips))
    throw Error(o.replay + ": more channels than a board of " + std::to_string(sensor::kMaxChips) + " chips sends");
  if (ds.num_readings() == 0) throw Error(o.replay + ": no readings to send");
  // The first 3 * chips channels of each reading (all of them unless --chips says fewer).
  std::vector<float> fluxes(ds.num_readings() * sent);
  for (std::size_t i = 0; i < ds.num_readings(); ++i)
    std::copy(ds.reading(i), ds.reading(i) + sent, fluxes.begin() + std::ptrdiff_t(i * sent));
  eo.rate_hz = o.rate;
  eo.duration_s = o.duration;
  eo.loop = o.loop;
  eo.seed = o.seed;
  eo.link = o.link;
  eo.temperature_c = o.temperature;
  if (o.wait_reader > 0) eo.wait_reader_s = o.wait_reader;
  sensor::BoardEmulator em(fluxes.data(), ds.num_readings(), eo);
  std::printf("plies emulate: a %d-chip board (%s variant) on %s, linked at %s: %zu readings at %g Hz%s\n",
              eo.format.chips, o.variant.c_str(), em.device().c_str(), o.link.c_str(), ds.num_readings(), o.rate,
              o.loop ? ", looping" : "");
  if (o.wait_reader > 0)
    std::printf("waiting up to %g s for a reader to open %s (Ctrl-C stops)\n", o.wait_reader, o.link.c_str());
  else
    std::printf("waiting for a reader to open %s (Ctrl-C stops)\n", o.link.c_str());
  std::fflush(stdout);
  em.set_on_status([](const std::string& m) {
    std::printf("plies emulate: %s\n", m.c_str());
    std::fflush(stdout);
  });
  std::signal(SIGINT, on_signal);
  std::signal(SIGTERM, on_signal);
  const bool finished = em.run(&g_stop);
  const auto& c = em.counters();
  std::printf("sent %llu packets whole, %llu bytes; faults: %llu garbage bursts (%llu bytes), %llu splits, %llu merges, "
              "%llu CR LF inside floats, %llu stalls, %llu disconnects (%llu bytes cut)\n",
              (unsigned long long)c.packets, (unsigned long long)c.bytes, (unsigned long long)c.garbage_bursts,
              (unsigned long long)c.garbage_bytes, (unsigned long long)c.splits, (unsigned long long)c.merges,
              (unsigned long long)c.crlf, (unsigned long long)c.stalls, (unsigned long long)c.disconnects,
              (unsigned long long)c.cut_bytes);
  // Given up on a reader (not stopped by a signal): a scripted run that
  // waits on this process learns that its reader never came.
  if (!finished && !g_stop)
    throw Error("no reader had " + o.link + " open for " + number_text(o.wait_reader) +
                " s (--wait-reader); the board stopped");
}

}  // namespace

void add_emulate(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "emulate",
      "A ReSkin board on a pseudo-terminal: sends a dataset's readings (3 fluxes per chip) as the firmware's byte "
      "stream at the board's rate, behind a symlink that stays put when the board is \"replugged\". Temperatures, "
      "which datasets do not keep, are made up (a slow course around --temperature). Streaming starts when a reader "
      "opens the link and pauses while none has it open; --duration counts the seconds streamed, not the pauses, "
      "so a board left with no reader waits for the next one (Ctrl-C or SIGTERM stops it; --wait-reader S gives up "
      "after S seconds without one, exit 1).\n"
      "Faults (--faults, rates per second): garbage (random bytes between packets), split (one packet in several "
      "writes), merge (several packets in one write), crlf (CR LF bytes inside a float), stall (the board stops for "
      "stall-s seconds, then sends the backlog), disconnect=T1;T2 (unplugged at those seconds for disconnect-s; "
      "quote it in a shell, ';' ends a command), or 'all' (garbage, split, merge, crlf at 0.5/s and stall at 0.1/s; "
      "no disconnect, whose times are yours to give).\n"
      "Examples:\n"
      "  plies emulate --replay gray.h5 --link /tmp/reskin --loop &\n"
      "  plies run --model cnn_lstm.plies --port /tmp/reskin\n"
      "  plies emulate --replay gray.h5 --link /tmp/reskin --faults garbage=2,split=5,disconnect=10 --duration 30");
  auto o = std::make_shared<EmulateOptions>();
  sub->add_option("--replay", o->replay, "Dataset whose readings the board sends (.h5)")->required();
  sub->add_option("--link", o->link, "Symlink to create for the board's port (e.g. /tmp/reskin)")
      ->required()->check(non_empty_path());
  sub->add_option("--rate", o->rate, "Packets per second")->capture_default_str()->check(finite_number(0, true));
  sub->add_option("--duration", o->duration, "Seconds to stream (0 = one pass over the readings)")
      ->capture_default_str()->check(finite_number(0));
  sub->add_option("--wait-reader", o->wait_reader,
                  "Give up, exit 1, when no reader has the link open for this many seconds, at the start or after a "
                  "reader closed it (0 = wait for ever)")
      ->capture_default_str()->check(finite_number(0));
  sub->add_flag("--loop", o->loop, "Wrap around the readings until --duration or Ctrl-C");
  sub->add_option("--faults", o->faults, "Faults to inject, e.g. 'garbage=2,split=5,merge=5,crlf=5,stall=0.5,disconnect=20;40' (quoted: ';'), or all")
      ->capture_default_str();
  sub->add_option("--variant", o->variant, "Stream variant: binary (82-byte packets) or ascii (text lines)")
      ->capture_default_str();
  sub->add_option("--chips", o->chips, "Chips on the board (0 = the dataset's channels / 3; fewer sends the first 3 per chip)")
      ->capture_default_str()->check(whole_number(0, sensor::kMaxChips));
  sub->add_option("--temperature", o->temperature, "Board temperature, deg C")->capture_default_str();
  sub->add_option("--seed", o->seed, "Seed of the faults and made-up temperatures")->capture_default_str()->check(whole_number(0));
  sub->callback([o] { emulate(*o); });
}

}  // namespace plies::cli
