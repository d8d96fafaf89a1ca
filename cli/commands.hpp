// The `plies` subcommands: one file each, registered from main.cpp. Each
// add_* function declares its options and sets a callback that parses
// nothing by hand and calls the libraries. Errors are thrown (plies::Error,
// plies::UsageError) and turned into exit codes by main.
#pragma once

#include <strings.h>

#include <CLI/CLI.hpp>
#include <climits>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <stdexcept>
#include <string>

#include "infer/training_baseline.hpp"
#include "infer/vote.hpp"
#include "src/error.hpp"
#include "src/splits.hpp"

namespace plies::cli {

// An output path given on the command line may not be empty (`--json ''`
// would otherwise silently mean "no output").
inline CLI::Validator non_empty_path() {
  return CLI::Validator(
      [](std::string& v) { return v.empty() ? std::string("the path is empty") : std::string(); }, "PATH");
}

// The -o of a command that writes a dataset: any path but a .csv one. The
// file is HDF5 whatever its name, and a .csv beside the recordings would be
// read as an episode (and refused) by the next `import csv` of that folder.
inline CLI::Validator dataset_path() {
  return CLI::Validator(
      [](std::string& v) {
        if (v.empty()) return std::string("the path is empty");
        if (v.size() >= 4 && ::strcasecmp(v.c_str() + v.size() - 4, ".csv") == 0)
          return std::string("the dataset is written as HDF5, not CSV: name it .h5");
        return std::string();
      },
      "PATH");
}

// A --json FILE of a command that prints its table on stdout: '-' would be a
// file named '-' (where `run --port --json -` means stdout), so it is refused.
inline CLI::Validator json_file() {
  return CLI::Validator(
      [](std::string& v) {
        return v.empty() ? std::string("the path is empty")
               : v == "-" ? std::string("'-' is not stdout here (the table is); give a file name")
                          : std::string();
      },
      "FILE");
}

// A whole-number option in [lo, hi]; checked on the text, so "-1" is not
// wrapped to 2^64 - 1 by an unsigned option (CLI11's own range checks print
// the whole double range in their message). With lo >= 0 and no hi, the
// whole uint64 range is allowed (seeds).
inline CLI::Validator whole_number(long long lo, long long hi = LLONG_MAX) {
  const std::string range = hi == LLONG_MAX ? ">= " + std::to_string(lo)
                                            : "in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
  const std::string shown = hi != LLONG_MAX ? std::to_string(lo) + ".." + std::to_string(hi)
                            : lo == 0       ? "NONNEGATIVE"
                            : lo == 1       ? "POSITIVE"
                                            : ">= " + std::to_string(lo);
  return CLI::Validator(
      [lo, hi, range](std::string& v) {
        try {
          std::size_t used = 0;
          if (v.empty() || std::isspace(static_cast<unsigned char>(v[0]))) throw std::invalid_argument(v);
          if (lo >= 0) {  // unsigned: no sign, up to 2^64 - 1 when unbounded
            if (v[0] != '-' && v[0] != '+') {
              const unsigned long long x = std::stoull(v, &used);
              if (used == v.size() && x >= (unsigned long long)lo && (hi == LLONG_MAX || x <= (unsigned long long)hi))
                return std::string();
            }
          } else {
            const long long x = std::stoll(v, &used);
            if (used == v.size() && x >= lo && x <= hi) return std::string();
          }
        } catch (const std::exception&) {
        }
        return "must be a whole number " + range + ", not '" + v + "'";
      },
      shown);
}

// --threads and the like: 0 (all cores, where allowed) to kMaxThreads. More
// threads than cores only slow a run down (a deep `train --threads 100000`
// had started 17,479 threads when it was stopped), so a count past any
// machine's cores is a typo, refused as one.
inline constexpr long long kMaxThreads = 1024;
inline CLI::Validator thread_count(long long lo = 0) { return whole_number(lo, kMaxThreads); }

// A finite real option >= lo (or > lo when `above`): refuses nan and inf.
inline CLI::Validator finite_number(double lo, bool above = false) {
  const std::string range = std::string(above ? "> " : ">= ") + CLI::detail::to_string(lo);
  const std::string shown = lo == 0 ? (above ? "POSITIVE" : "NONNEGATIVE") : range;
  return CLI::Validator(
      [lo, above, range](std::string& v) {
        try {
          std::size_t used = 0;
          if (v.empty() || std::isspace(static_cast<unsigned char>(v[0]))) throw std::invalid_argument(v);
          const double x = std::stod(v, &used);
          if (used == v.size() && std::isfinite(x) && (above ? x > lo : x >= lo)) return std::string();
        } catch (const std::exception&) {
        }
        return "must be a finite number " + range + ", not '" + v + "'";
      },
      shown);
}

// "1 epoch", "3 epochs": a count as plies prints it.
inline std::string count_of(long long n, const std::string& one, const std::string& many = "") {
  return std::to_string(n) + " " + (n == 1 ? one : many.empty() ? one + "s" : many);
}

// --rule RULE: the episode decision (infer/vote.hpp) that a command reports.
inline CLI::Option* add_rule_option(CLI::App* sub, EpisodeRule& rule) {
  return sub
      ->add_option_function<std::string>(
          "--rule", [&rule](const std::string& v) { parse_episode_rule(v, rule); },
          std::string("Episode decision from its reading predictions: ") + kEpisodeRuleNames + " (default " +
              episode_rule_name(kDefaultEpisodeRule) +
              ").\nmode: most frequent label; log-proba: highest mean log-probability; mean-proba: highest mean\n"
              "probability; last: the last reading's prediction (a recurrent model's summary)")
      ->check(CLI::Validator(
          [](std::string& v) {
            EpisodeRule r;
            return parse_episode_rule(v, r) ? std::string()
                                            : "unknown rule '" + v + "' (known: " + kEpisodeRuleNames + ")";
          },
          "RULE"));
}

// cv's and sweep's note on classes in one group (src/splits.hpp), on stderr,
// once the splits are made: data they refuse keeps its one-line error alone.
inline void note_classes_in_one_group(const char* command, const Dataset& ds, const std::string& group_column) {
  for (const std::string& n : classes_in_one_group(ds, episode_groups(ds, group_column), labelled_sizes(ds)))
    std::fprintf(stderr, "plies %s: note: %s\n", command, n.c_str());
}

// After a command's work with a deep model: the note that the data's rate is
// not its training rate (infer/training_baseline.hpp), if it is not. Not for
// a classical model, which reads each reading alone.
inline void note_rate_mismatch(const char* command, const TrainingBaseline& b, double data_hz,
                               const std::string& model, const std::string& data) {
  const std::string n = rate_mismatch_note(b, data_hz, model, data);
  if (!n.empty()) std::fprintf(stderr, "plies %s: note: %s\n", command, n.c_str());
}

// --vote M is for tactile models (evaluate, cv): UsageError for an image model.
inline void refuse_vote_for_image(bool image, std::size_t vote_window) {
  if (image && vote_window) throw UsageError("--vote is for tactile models: a resnet18 decides over an episode's frames");
}

// --vote M of evaluate and cv: the span an episode is decided over.
inline CLI::Option* add_vote_option(CLI::App* sub, std::size_t& vote_window) {
  return sub
      ->add_option("--vote", vote_window,
                   "Decide each episode over its last M labelled predictions, as plies run --vote M and the grasp "
                   "policy (M = 160, with --rule mode) decide on the robot (default: over the whole episode)")
      ->check(whole_number(1, (long long)kMaxVoteWindow));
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
void add_run(CLI::App& app);       // cmd_run.cpp (the 400 Hz engine loop, replayed or live)
void add_emulate(CLI::App& app);   // cmd_emulate.cpp (the ReSkin board on a pseudo-terminal)
void add_record(CLI::App& app);    // cmd_record.cpp (the board into a dataset, crash-safe)
void add_sweep(CLI::App& app);     // cmd_sweep.cpp (issue 7)
void add_trials(CLI::App& app);    // cmd_trials.cpp (grasp-policy trials, issue 8)
void add_reproduce(CLI::App& app); // cmd_reproduce.cpp (the main job: every table of the reference work)

}  // namespace plies::cli
