// Classification metrics as scikit-learn defines them.
//   ConfusionMatrix: counts[t][p] for true class t, predicted p (K x K).
//   balanced accuracy: mean recall over the classes present in the truth
//     (sklearn.metrics.balanced_accuracy_score).
//   normalised: each row divided by its sum (confusion_matrix(normalize='true')),
//     a row without samples stays 0.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace plies {

struct ConfusionMatrix {
  std::size_t K = 0;
  std::vector<int64_t> counts;  // [K, K] row-major: true x predicted

  ConfusionMatrix() = default;
  explicit ConfusionMatrix(std::size_t classes) : K(classes), counts(classes * classes, 0) {}

  void add(int truth, int predicted, int64_t n = 1);  // throws Error if out of range
  int64_t at(std::size_t t, std::size_t p) const { return counts[t * K + p]; }
  int64_t support(std::size_t t) const;  // row sum
  int64_t total() const;
  ConfusionMatrix& operator+=(const ConfusionMatrix& o);

  double accuracy() const;           // trace / total (0 if empty)
  double balanced_accuracy() const;  // mean recall over rows with support
  std::vector<double> recall() const;      // [K], 0 where a row has no samples
  std::vector<double> normalised() const;  // [K, K] row-normalised
};

// A row-major [K, K] matrix as K rows (what the heatmap plot takes).
std::vector<std::vector<double>> matrix_rows(const std::vector<double>& m, std::size_t K);

// The CV average of the folds' normalised matrices [K, K]: row t is the mean
// of row t over the folds whose test set holds class t (a fold without it
// has no row t to average; counting its zero row had put 0.8 on a diagonal
// whose every reading was right). A class in no fold's test set: a zero row.
std::vector<double> mean_normalised(const std::vector<ConfusionMatrix>& folds);

// Mean and population std (numpy's default ddof=0).
struct MeanStd {
  double mean = 0.0, std = 0.0;
};
MeanStd mean_std(const std::vector<double>& v);

// Wilson score interval for a binomial proportion (successes out of n) at
// normal quantile z (1.96: 95 %). {0, 0} for n = 0.
struct Interval {
  double lo = 0.0, hi = 0.0;
};
Interval wilson_interval(int64_t successes, int64_t n, double z = 1.959963984540054);

// Student-t 95 % interval of the mean of v (sample sd, n - 1 degrees of
// freedom). {mean, mean} for fewer than 2 values.
// Cross-validation folds share training episodes, so over folds this is an
// optimistic guide, not an exact interval.
Interval mean_interval95(const std::vector<double>& v);

// Markdown table in REFERENCE.md's Table 3.1 layout: rows "true \ predicted",
// one column per class, values with `digits` decimals.
std::string confusion_markdown(const std::vector<double>& m, const std::vector<std::string>& classes, int digits = 3);

}  // namespace plies
