// The `plies` subcommands: one file each, registered from main.cpp. Each
// add_* function declares its options and sets a callback that parses
// nothing by hand and calls the libraries. Errors are thrown (plies::Error,
// plies::UsageError) and turned into exit codes by main.
#pragma once

#include <CLI/CLI.hpp>

namespace plies::cli {

// A count option that must be at least 1 (CLI::PositiveNumber's message prints
// the whole double range).
inline CLI::Validator at_least_one() {
  return CLI::Validator(
      [](std::string& v) {
        try {
          std::size_t used = 0;
          if (std::stoll(v, &used) >= 1 && used == v.size()) return std::string();
        } catch (const std::exception&) {
        }
        return "must be a whole number of at least 1, not '" + v + "'";
      },
      "N >= 1");
}

void add_import(CLI::App& app);
void add_info(CLI::App& app);
void add_simulate(CLI::App& app);  // cmd_simulate.cpp
void add_plot(CLI::App& app);      // cmd_plot.cpp
void add_cv(CLI::App& app);
void add_train(CLI::App& app);
void add_evaluate(CLI::App& app);
void add_predict(CLI::App& app);
void add_export(CLI::App& app);    // cmd_export.cpp (deep: torchscript; any: native)
void add_run(CLI::App& app);       // cmd_run.cpp (the 400 Hz engine loop)
void add_sweep(CLI::App& app);     // cmd_sweep.cpp (issue 7)
void add_trials(CLI::App& app);    // cmd_trials.cpp (grasp-policy trials, issue 8)
void add_reproduce(CLI::App& app); // cmd_reproduce.cpp (the main job: every table of the reference work)

}  // namespace plies::cli
