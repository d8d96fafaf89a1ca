// Metrics as scikit-learn defines them (values checked against
// sklearn.metrics by hand-computed examples).
#include <gtest/gtest.h>

#include <cmath>

#include "src/error.hpp"
#include "src/metrics.hpp"

using namespace plies;

TEST(Metrics, BalancedAccuracyIsMeanRecallOverPresentClasses) {
  // y_true = [0,0,0,0,1,1,2], y_pred = [0,0,0,1,1,0,1]:
  // recalls 3/4, 1/2, 0 -> sklearn balanced_accuracy_score = 0.41666...
  ConfusionMatrix cm(4);  // class 3 never appears: ignored
  const int t[] = {0, 0, 0, 0, 1, 1, 2}, p[] = {0, 0, 0, 1, 1, 0, 1};
  for (int i = 0; i < 7; ++i) cm.add(t[i], p[i]);
  EXPECT_NEAR(cm.balanced_accuracy(), (0.75 + 0.5 + 0.0) / 3.0, 1e-15);
  EXPECT_NEAR(cm.accuracy(), 4.0 / 7.0, 1e-15);
  EXPECT_EQ(cm.total(), 7);
  EXPECT_EQ(cm.support(0), 4);
  const auto n = cm.normalised();
  EXPECT_DOUBLE_EQ(n[0 * 4 + 0], 0.75);
  EXPECT_DOUBLE_EQ(n[0 * 4 + 1], 0.25);
  EXPECT_DOUBLE_EQ(n[2 * 4 + 1], 1.0);
  EXPECT_DOUBLE_EQ(n[3 * 4 + 3], 0.0);  // empty row stays 0
  const auto r = cm.recall();
  EXPECT_DOUBLE_EQ(r[1], 0.5);
}

TEST(Metrics, AddChecksRangeAndSums) {
  ConfusionMatrix a(2), b(2), c(3);
  EXPECT_THROW(a.add(2, 0), Error);
  EXPECT_THROW(a.add(0, -1), Error);
  a.add(0, 0, 3);
  b.add(1, 0);
  a += b;
  EXPECT_EQ(a.at(0, 0), 3);
  EXPECT_EQ(a.at(1, 0), 1);
  EXPECT_THROW(a += c, Error);
}

TEST(Metrics, MeanStdIsPopulationStd) {
  const MeanStd m = mean_std({1.0, 2.0, 3.0, 4.0});
  EXPECT_DOUBLE_EQ(m.mean, 2.5);
  EXPECT_DOUBLE_EQ(m.std, std::sqrt(1.25));  // numpy.std, ddof=0
  EXPECT_EQ(mean_std({}).mean, 0.0);
}

TEST(Metrics, MeanNormalisedAndMarkdown) {
  ConfusionMatrix a(2), b(2), c(2);
  a.add(0, 0);
  a.add(1, 1);
  b.add(0, 0);
  b.add(0, 1);
  b.add(1, 1);
  c.add(1, 1);  // no class 0 in this fold: its row 0 is left out of the mean (0.75, not 0.5)
  const auto m = mean_normalised({a, b, c});
  EXPECT_EQ(m, (std::vector<double>{0.75, 0.25, 0, 1}));
  const std::string md = confusion_markdown(m, {"0 layers", "1 layer"});
  EXPECT_NE(md.find("| true \\ predicted | 0 layers | 1 layer |"), std::string::npos) << md;
  EXPECT_NE(md.find("| 0 layers | 0.750 | 0.250 |"), std::string::npos) << md;
}

TEST(Metrics, MeanInterval95IsStudentT) {
  // scipy.stats.t.interval(0.95, df=4, loc=mean, scale=sem) for 0.90, 0.95, 1.00, 0.85, 0.80.
  const Interval a = mean_interval95({0.90, 0.95, 1.00, 0.85, 0.80});
  EXPECT_NEAR(a.lo, 0.80184, 1e-4);
  EXPECT_NEAR(a.hi, 0.99816, 1e-4);
  // 40 values: the expansion beyond the table, against t(39) = 2.02269.
  std::vector<double> v;
  for (int i = 0; i < 40; ++i) v.push_back(i % 2 ? 1.0 : 0.0);
  const Interval b = mean_interval95(v);
  const double sem = std::sqrt(0.25 * 40.0 / 39.0) / std::sqrt(40.0);
  EXPECT_NEAR(b.hi - 0.5, 2.02269 * sem, 1e-4);
  const Interval one = mean_interval95({0.7});
  EXPECT_EQ(one.lo, 0.7);
  EXPECT_EQ(one.hi, 0.7);
}
