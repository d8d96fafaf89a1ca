// Ablation sweeps: a grid of model SPECs x CV folds x seeds, each triple one
// job, run in parallel on the cores of one machine or across machines under
// MPI (train/sweep_mpi.cpp), with results appended per job to
// DIR/results.jsonl so a killed sweep resumes where it stopped.
//
// Config (JSON; docs/sweeps.md has the full reference and examples):
//   {"name": "depth", "title": "CNN depth (Table 3.5)",
//    "base": "cnn-lstm:hidden=256,rnn=2", "grid": {"conv": [1, 2, 4, 8]},
//    "cells": ["knn:k=10,weights=distance"],
//    "cv": {"scheme": "paper", "folds": 3, "train_frac": 0.8},
//    "seeds": [0], "train": {"epochs": 20, "window": 128}}
#pragma once

#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "src/dataset.hpp"
#include "src/splits.hpp"
#include "infer/vote.hpp"
#include "train/deep_trainer.hpp"

namespace plies {

struct SweepCell {
  std::string spec;       // the model SPEC of this cell
  std::string label;      // its name in tables ("conv=4", "cnn-lstm")
  double reference = -1;  // the reference work's figure for this cell, if any (< 0: none)
};

struct SweepConfig {
  std::string name = "sweep";
  std::string source;  // where it was read ("knn.json", "preset models"): errors found later name it
  std::string title;
  std::string reference_note;  // what `reference` means (e.g. "test accuracy, Table 3.4")
  std::vector<SweepCell> cells;
  SplitOptions split;          // scheme, folds, train_frac (seed: each entry of `seeds`)
  std::string group_column;
  std::vector<uint64_t> seeds = {0};
  // Optional analyses in report.md: every cell paired against the cell of
  // this label (by seed and fold), and per-episode outcomes grouped by
  // class and by this episode column of the data (e.g. layers_on_skin).
  std::string baseline;
  std::string episode_groups;
  DeepTrainOptions train;      // for deep cells
  EpisodeRule rule = kDefaultEpisodeRule;  // the episode decision the report ranks by (all are in the rows)
  bool quick = false;  // a --quick preset: its winner.txt says it is a smoke run

  // Throws UsageError("<where>: ...") naming the bad key.
  static SweepConfig from_json(const nlohmann::json& j, const std::string& where);
  static SweepConfig from_file(const std::string& path);
  // table3.4 | table3.5 | table3.6: the reference work's grids; models: every
  // model family at sizes that fit small and large data, under 5-fold
  // stratified episode-grouped CV, ranked (the path from new recordings to
  // the model to deploy). quick = fewer epochs and folds (the main job, tests).
  static SweepConfig preset(const std::string& name, bool quick);
  nlohmann::json to_json() const;
};

struct SweepJob {
  std::size_t cell = 0, seed_index = 0, fold = 0;
  std::string id(const SweepConfig& c) const;  // "<spec>|seed=<s>|fold=<f>": the resume key
};
std::vector<SweepJob> sweep_jobs(const SweepConfig& c);

struct SweepRunOptions {
  std::string out_dir;
  std::string data_path;    // the data's file (DIR/run.json names it)
  int workers = 0;          // jobs at once in this process; 0 = cores / threads_per_job
  int threads_per_job = 1;  // intra-op threads of each job
  std::size_t max_jobs = 0; // run at most this many new jobs, then stop (0 = all): time-slicing, tests
  bool retry_failed = false;  // rerun the jobs whose row says "failed" (a transient failure: memory, a killed peer)
  bool progress = true;
  // Called once, by the process that reports, when the data, the splits and
  // the resume check have passed and the jobs are about to run: the CLI's
  // notes on the data go there, so they come before hours of jobs and a
  // refusal before it stays a one-line error.
  std::function<void()> on_start;
};

// Everything one job's row holds, computed on this rank. Never throws for a
// failing model: the row has status "failed" and the error.
nlohmann::json run_sweep_job(const Dataset& ds, const SweepConfig& c, const SweepJob& job,
                             const std::vector<std::vector<Split>>& splits, int threads);

// Splits of every seed (index = seed_index), as the jobs use them.
std::vector<std::vector<Split>> sweep_splits(const Dataset& ds, const SweepConfig& c);

// Rows already in DIR/results.jsonl (a torn last line from a kill is cut off).
std::vector<nlohmann::json> read_sweep_rows(const std::string& out_dir);
// With opt.retry_failed: drops the failed rows from `rows` and from
// DIR/results.jsonl (rewritten atomically), so their jobs run again.
void drop_failed_rows(const SweepRunOptions& opt, std::vector<nlohmann::json>& rows);
// Appends one row as one line (one write(2) on an O_APPEND file).
// The resume guard. DIR/run.json records what DIR/results.jsonl's rows were
// computed from: the data (its file name and a checksum of its contents) and
// the settings that change a job's result (cv, train). A sweep into a DIR of
// other data or settings is refused naming what differs (rows are matched by
// job id alone, so they had been reused under the new data's name).
// No run.json (a DIR from before it, or a new one): nothing to compare.
// write: record this run's run.json (the MPI root, or a single process).
void check_sweep_resume(const SweepConfig& c, const Dataset& ds, const std::string& data_path,
                        const std::string& out_dir, bool write);

void append_sweep_row(const std::string& out_dir, const nlohmann::json& row);

// Runs the jobs that have no row yet, in this process; returns all rows.
std::vector<nlohmann::json> run_sweep(const Dataset& ds, const SweepConfig& c, const SweepRunOptions& opt);

// True when started by mpirun (OpenMPI's or PMIx's environment).
bool launched_by_mpi();
// The same under MPI: rank 0 hands jobs out one at a time as ranks ask
// (and runs jobs itself), gathers the rows and writes them. Every rank must
// call it; rows are returned on rank 0 (empty elsewhere). `is_root` is set.
std::vector<nlohmann::json> run_sweep_mpi(const Dataset& ds, const SweepConfig& c, const SweepRunOptions& opt,
                                          bool& is_root);

// report.md (Tables 3.4-3.6 layout: mean +- std over folds and seeds, reading
// and episode level, beside the reference figure; then sweep_analysis_markdown
// when `ds` is given), results.csv, bars.png.
void write_sweep_report(const SweepConfig& c, const std::vector<nlohmann::json>& rows, const std::string& out_dir,
                        const std::string& data_name, bool simulated, const Dataset* ds = nullptr);
// Every cell ranked by its episode-level balanced accuracy under c.rule
// (ties: reading level), with a 95 % interval over its (seed, fold) scores
// and its paired difference from the top cell; empty for fewer than 2 cells
// with rows. `winner` gets the top cell's index (SIZE_MAX if none).
std::string sweep_ranking_markdown(const SweepConfig& c, const std::vector<nlohmann::json>& rows, std::size_t& winner);
// Each cell's episode-level balanced accuracy under every rule (rows'
// episode_bacc_by_rule), and the mean over cells: how the rule was chosen.
std::string sweep_rules_markdown(const SweepConfig& c, const std::vector<nlohmann::json>& rows);
// The config's jobs (indices into sweep_jobs(c)) that have no row in
// `rows`: what a run still has to do; none: the sweep is complete.
std::vector<std::size_t> sweep_todo(const SweepConfig& c, const std::vector<nlohmann::json>& rows);
std::size_t sweep_jobs_without_rows(const SweepConfig& c, const std::vector<nlohmann::json>& rows);
// The `plies train` command line that trains cell `k` on `data_name` as the
// sweep trained it (deep cells: the config's non-default train options).
std::string sweep_train_command(const SweepConfig& c, std::size_t k, const std::string& data_name);
// The Markdown table alone.
std::string sweep_markdown(const SweepConfig& c, const std::vector<nlohmann::json>& rows, bool simulated);
// The paired comparison against c.baseline (if set) and the per-episode
// outcomes: votes right / test episodes and mean reading accuracy per cell,
// by class (and by c.episode_groups's value if set), over all jobs.
std::string sweep_analysis_markdown(const SweepConfig& c, const std::vector<nlohmann::json>& rows, const Dataset& ds);
// Throws UsageError if c.episode_groups names no episode column of `ds`.
void check_sweep_against_data(const SweepConfig& c, const Dataset& ds);

}  // namespace plies
