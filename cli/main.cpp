// plies: training stack and real-time engine for tactile cloth-layer sensing.
// Exit codes: 0 ok, 1 runtime failure (bad file, bad data), 2 usage error.
//
// Two binaries come from this file. LibTorch's static initialisers take 0.5-4 s
// on every start, so `plies` itself links no LibTorch: it runs the commands
// that never train or export a deep model (import, info, simulate, plot, run,
// trials of the tactile methods) and hands every other command, unchanged
// (trials with --image-model included), to `plies-torch` beside it
// (PLIES_CLI_WITH_TORCH=1: every command). A user only ever types `plies`.
#include <unistd.h>

#include <cerrno>
#include <climits>
#include <cstdio>
#include <cstring>
#include <exception>
#include <string>
#include <string_view>
#include <utility>

#include "cli/commands.hpp"
#include "infer/engine.hpp"
#include "infer/plies_infer.h"
#include "src/dead_temporaries.hpp"
#include "src/error.hpp"

namespace {

#if !PLIES_CLI_WITH_TORCH
// The subcommands this binary runs itself; anything else goes to plies-torch.
// `trials` with an image model runs the ResNet-18 (LibTorch): plies-torch too.
bool runs_without_torch(int argc, char** argv) {
  const std::string_view arg = argv[1];
  if (arg == "trials") {
    for (int i = 2; i < argc; ++i)
      if (std::string_view(argv[i]).rfind("--image-model", 0) == 0) return false;
    return true;
  }
  for (std::string_view c : {"import", "info", "simulate", "plot", "run", "emulate", "record", "--version"})
    if (arg == c) return true;
  return false;
}

// Replaces this process with plies-torch from this binary's folder, same
// arguments (so `mpirun ... plies sweep` ranks become plies-torch ranks).
int hand_off_to_torch_build(char** argv) {
  char self[PATH_MAX];
  const ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
  if (n <= 0) {
    std::fprintf(stderr, "plies: error: cannot find this binary's folder (/proc/self/exe: %s)\n", std::strerror(errno));
    return 1;
  }
  std::string path(self, std::size_t(n));
  path = path.substr(0, path.rfind('/') + 1) + "plies-torch";
  // LibTorch's OpenMP workers spin while they wait for work by default. On
  // a 2-core machine with anything else running (another job, the policy
  // loop's renderer) the spin took 56 % of a ResNet-18 epoch's cycles: 58 s
  // an epoch at 56 x 56 against 24 s with passive waiting (docs/image-baseline.md).
  // libgomp reads this once, when it loads, so it is set here, before the
  // exec; a user's own setting wins.
  setenv("OMP_WAIT_POLICY", "PASSIVE", 0);
  execv(path.c_str(), argv);
  // A copy of plies outside its build folder: the plies-torch that was built with it.
  if (errno == ENOENT && path != PLIES_TORCH_BUILT_AT) {
    path = PLIES_TORCH_BUILT_AT;
    execv(path.c_str(), argv);
  }
  std::fprintf(stderr, "plies: error: cannot run %s, which '%s' needs: %s\n", path.c_str(), argv[1] ? argv[1] : "--help",
               std::strerror(errno));
  return 1;
}
#endif

}  // namespace

int main(int argc, char** argv) {
#if !PLIES_CLI_WITH_TORCH
  if (argc < 2 || !runs_without_torch(argc, argv)) return hand_off_to_torch_build(argv);
#endif
  try {
    plies::require_cpu_features();  // a binary built for another CPU: one line, not SIGILL
  } catch (const plies::Error& e) {
    std::fprintf(stderr, "plies: error: %s\n", e.what());
    return 1;
  }
  plies::remove_temporaries_on_interrupt();  // Ctrl-C leaves no ".NAME.tmp.PID" behind
  CLI::App app{
      "plies: learn what a robot's fingertip feels.\n"
      "Training stack and real-time inference engine for tactile (ReSkin) cloth-layer classification.\n"
      "Run 'plies SUBCOMMAND --help' for each subcommand's options.",
      "plies"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("plies ") + plies_version());  // the library's (infer/plies_infer.h)
  plies::cli::add_import(app);
  plies::cli::add_info(app);
  plies::cli::add_simulate(app);
  plies::cli::add_plot(app);
#if PLIES_CLI_WITH_TORCH
  plies::cli::add_cv(app);
  plies::cli::add_train(app);
  plies::cli::add_evaluate(app);
  plies::cli::add_predict(app);
  plies::cli::add_export(app);
#endif
  plies::cli::add_run(app);
  plies::cli::add_emulate(app);
  plies::cli::add_record(app);
#if PLIES_CLI_WITH_TORCH
  plies::cli::add_sweep(app);
#endif
  plies::cli::add_trials(app);
#if PLIES_CLI_WITH_TORCH
  plies::cli::add_reproduce(app);
#endif
  // CLI11 reports a misspelt subcommand as "a subcommand is required"; name
  // it instead, at the top and one level down (`plies import foo`).
  const CLI::App* level = &app;
  std::string path = "plies";
  for (int i = 1; i < argc && argv[i][0] != '-' && !std::as_const(*level).get_subcommands({}).empty(); ++i) {
    std::string known;
    const CLI::App* next = nullptr;
    for (const auto* sub : std::as_const(*level).get_subcommands({})) {
      known += (known.empty() ? "" : ", ") + sub->get_name();
      if (sub->get_name() == argv[i]) next = sub;
    }
    if (!next) {
      std::fprintf(stderr, "%s: unknown subcommand '%s' (known: %s)\n", path.c_str(), argv[i], known.c_str());
      return 2;
    }
    path += std::string(" ") + argv[i];
    level = next;
  }
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "plies: %s (try --help)\n", e.what());
    return 2;
  } catch (const plies::UsageError& e) {
    std::fprintf(stderr, "plies: %s\n", e.what());
    return 2;
  } catch (const plies::Error& e) {
    std::fprintf(stderr, "plies: error: %s\n", e.what());
    return 1;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "plies: error: %s\n", e.what());
    return 1;
  }
  return 0;
}
