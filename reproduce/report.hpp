// The pieces of `plies reproduce`'s report that are not a step: the trial
// tables beside the reference work's (Tables 3.2 / 3.3), their interval
// plots, and the verdicts that answer a question about two methods with
// 95 % Wilson intervals and the paired exact McNemar test (trial i is the
// same stack for every method, policy/experiment.hpp).
//
//   plies::reproduce::TrialTable t{1, cells};            // one layer count, every cloth x method
//   std::string md = trial_table_markdown(t, methods);   // ours beside the reference's cells
//   Verdict v = image_verdict(tables);                   // does tactile feedback generalise better?
//
// Everything here formats numbers it is given; nothing runs trials. Results
// are SIMULATED and every text says so where it stands alone.
#pragma once

#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "policy/experiment.hpp"
#include "policy/reference_tables.hpp"
#include "src/metrics.hpp"
#include "src/plot.hpp"

namespace plies::reproduce {

// The training cloth first, then the unseen cloths (the reference work's three).
const std::vector<std::string>& reproduce_cloths();
inline constexpr int kRefTrials = 10;  // the reference work's trials per cell (Tables 3.2 / 3.3)

// "12.3" from printf format `f`.
std::string fmt(const char* f, double a);
std::string fmt2(const char* f, double a, double b);
// "k/n (lo-hi)" with the 95 % Wilson interval.
std::string interval_text(int k, int n);

// Exact two-sided McNemar test: b and c are the discordant pairs (only the
// first method succeeded, only the second); binomial(b + c, 1/2) tails.
double mcnemar_p(int b, int c);

// One table: every cloth x method for one target layer count.
struct TrialTable {
  int layers = 1;
  std::vector<policy::CellResult> cells;
  // The cell of (cloth, method), or nullptr when it was not run.
  const policy::CellResult* find(const std::string& cloth, const std::string& method) const;
};

// Our rows (policy::cell_markdown_row) with the reference's cell appended,
// then the reference's rows that were not run here, under a line saying
// `why_not_run` (e.g. "--skip-images: no camera, no image classifier").
std::string trial_table_markdown(const TrialTable& t, const std::vector<std::string>& methods,
                                 const std::string& why_not_run = "not run");

// Interval plot of one table: x = cloth (1, 2, 3), one colour per method, a
// vertical line from the Wilson interval's low to high end with a tick at
// the rate. `from_reference`: the reference's 10-trial cells instead of ours.
plot::Panel interval_panel(const TrialTable& t, const std::vector<std::string>& methods, bool from_reference);

// Two methods on the same stacks: their Wilson intervals and the paired test.
struct PairedComparison {
  int a_successes = 0, b_successes = 0, trials_a = 0, trials_b = 0;
  Interval a_ci, b_ci;
  bool a_above = false;  // a's interval lies wholly above b's
  bool b_above = false;  // b's interval lies wholly above a's
  bool paired = false;   // the same number of trials (trial i the same stack)
  int only_a = 0, only_b = 0;  // discordant pairs: only a succeeded, only b succeeded
  double p = 1.0;              // exact McNemar, two-sided (1 when not paired)
  nlohmann::json json(const std::string& a_name, const std::string& b_name) const;
};
PairedComparison compare_cells(const policy::CellResult& a, const policy::CellResult& b);

struct Verdict {
  std::string markdown;  // the question in bold, the answer in plain words, one line per comparison
  nlohmann::json json;
};

// Belief-tactile against feedback-tactile, 2 layers, unseen cloths: do the
// 95 % Wilson intervals separate in belief-tactile's favour?
Verdict belief_verdict(const std::vector<TrialTable>& tables);

// The reference work's question: does tactile feedback generalise to the
// unseen cloths better than images? feedback-tactile against feedback-image
// on white_towel and patterned_cloth, 1 and 2 layers. A cell counts for one
// side when its success rate is higher and the paired McNemar test gives
// p < kVerdictAlpha (or the intervals separate); the answer is "yes" when
// every cell counts for tactile, "no" when none does, "partly" otherwise,
// and the drop from the training cloth is given beside it.
inline constexpr double kVerdictAlpha = 0.05;
Verdict image_verdict(const std::vector<TrialTable>& tables);

}  // namespace plies::reproduce
