// plies: training stack and real-time engine for tactile cloth-layer sensing.
// Exit codes: 0 ok, 1 runtime failure (bad file, bad data), 2 usage error.
#include <cstdio>
#include <exception>
#include <string>
#include <utility>

#include "cli/commands.hpp"
#include "src/error.hpp"

int main(int argc, char** argv) {
  CLI::App app{
      "plies: learn what a robot's fingertip feels.\n"
      "Training stack and real-time inference engine for tactile (ReSkin) cloth-layer classification.\n"
      "Run 'plies SUBCOMMAND --help' for each subcommand's options.",
      "plies"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "plies 0.1.0");
  plies::cli::add_import(app);
  plies::cli::add_info(app);
  plies::cli::add_simulate(app);
  plies::cli::add_plot(app);
  plies::cli::add_cv(app);
  plies::cli::add_train(app);
  plies::cli::add_evaluate(app);
  plies::cli::add_predict(app);
  plies::cli::add_export(app);
  plies::cli::add_run(app);
  plies::cli::add_sweep(app);
  plies::cli::add_trials(app);
  plies::cli::add_reproduce(app);
  // CLI11 reports a misspelt subcommand as "a subcommand is required"; name it instead.
  if (argc > 1 && argv[1][0] != '-') {
    std::string known;
    bool found = false;
    for (const auto* sub : std::as_const(app).get_subcommands({})) {
      known += (known.empty() ? "" : ", ") + sub->get_name();
      found |= sub->get_name() == argv[1];
    }
    if (!found) {
      std::fprintf(stderr, "plies: unknown subcommand '%s' (known: %s)\n", argv[1], known.c_str());
      return 2;
    }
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
