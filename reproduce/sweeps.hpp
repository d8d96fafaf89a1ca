// Step 3 of `plies reproduce`: the deep ablation sweeps of Tables 3.4-3.6
// (train/sweep.hpp), resumable. A table's folder is kept and its rows
// resumed when its grid and the training data are unchanged; rows of a job
// an earlier table already ran (the same canonical SPEC and protocol) are
// taken over instead of run twice.
#pragma once

#include <cstdint>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "src/dataset.hpp"
#include "train/sweep.hpp"

namespace plies::reproduce {

// The three tables, in order.
const std::vector<std::string>& sweep_tables();

// The --quick grids: every hidden size divided by kQuickHiddenDivisor, fewer
// folds, one seed, fewer epochs. Sized so the whole --quick run stays well
// under 15 minutes on 2 cores.
inline constexpr long long kQuickHiddenDivisor = 4;
inline constexpr std::size_t kQuickFolds = 3;
inline constexpr int kQuickEpochs = 10, kQuickPatience = 4;

// "64" for a reference hidden size of 256 under --quick.
std::string quick_hidden(long long ref);

// The grid of one table. Full: the presets (the reference sizes: hidden 256,
// conv 4, 2 recurrent layers; 5 folds x 2 seeds, 30 epochs). Quick: the same
// cells, smaller (above). Specs are canonical (ModelSpec::str) so a cell
// shared by two tables has one job id and runs once.
SweepConfig sweep_config(const std::string& table, bool quick, uint64_t seed);

struct SweepOutcome {
  SweepConfig config;
  std::vector<nlohmann::json> rows;
  std::string dir_name;  // under sweeps/
  double seconds = 0;
  std::size_t resumed = 0;  // rows already there (an interrupted or earlier run of the same grid on the same data)
  std::size_t reused = 0;   // rows taken over from an earlier table
};

// FNV-1a over the training data: sweep rows are only resumed for the same data.
std::string data_fingerprint(const Dataset& ds);

struct SweepStepOptions {
  bool quick = false;
  uint64_t seed = 1;
  int threads = 0;  // workers; 0 = one job per core
  bool progress = true;
};

// One table under `sweeps_dir`: resume, take over rows of `earlier`, run the rest, write its report.
SweepOutcome run_table_sweep(const Dataset& gray, const std::string& table, const SweepStepOptions& o,
                             const std::filesystem::path& sweeps_dir, const std::vector<SweepOutcome>& earlier);

}  // namespace plies::reproduce
