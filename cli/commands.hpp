// The `plies` subcommands: one file each, registered from main.cpp. Each
// add_* function declares its options and sets a callback that parses
// nothing by hand and calls the libraries. Errors are thrown (plies::Error,
// plies::UsageError) and turned into exit codes by main.
#pragma once

#include <CLI/CLI.hpp>

namespace plies::cli {

void add_import(CLI::App& app);
void add_info(CLI::App& app);

}  // namespace plies::cli
