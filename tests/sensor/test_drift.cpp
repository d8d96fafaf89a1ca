// Baseline tracking, re-baselining and the drift check on real drift: the
// three eFlesh normal-force runs (a probe pressing a ReSkin-type board, ~10
// Hz, 6 minutes each, with a load cell that says when it touches). Run 1
// plays the training data; runs 2 and 3 come later, after the field moved.
//
// With PLIES_DOC_FIGURES=DIR set, also writes DIR/drift-eflesh.png (docs/sensor.md).
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include "sensor/drift.hpp"
#include "src/plot.hpp"

using namespace plies;
using namespace plies::sensor;

namespace {

struct ProbeRun {
  std::vector<double> t;               // s since the run's start
  std::vector<std::vector<float>> x;   // [n][15] uT
  std::vector<double> load;            // load cell at the nearest state row (-1: invalid)
};

std::vector<std::vector<double>> read_rows(const std::string& path) {
  std::vector<std::vector<double>> rows;
  std::ifstream f(path);
  std::string line;
  while (std::getline(f, line)) {
    std::vector<double> r;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) r.push_back(std::atof(c.c_str()));
    rows.push_back(r);
  }
  return rows;
}

ProbeRun load_run(const std::string& dir) {
  const auto sensor = read_rows(dir + "/sensor.csv"), states = read_rows(dir + "/states.csv");
  ProbeRun r;
  std::size_t j = 0;
  for (const auto& row : sensor) {
    if (row.size() != 16) continue;
    r.t.push_back(row[0] - sensor[0][0]);
    r.x.emplace_back(row.begin() + 1, row.end());
    while (j + 1 < states.size() && std::fabs(states[j + 1][0] - row[0]) <= std::fabs(states[j][0] - row[0])) ++j;
    r.load.push_back(states.empty() ? -1 : states[j][4]);
  }
  return r;
}

const char* kRuns[] = {"20250401_014340_probe", "20250401_015037_probe", "20250401_015717_probe"};

ContactOptions eflesh_contact() {
  ContactOptions co;
  co.rate_hz = 9.5;   // 3,600 readings in 380 s
  co.hold_s = 0.2;    // two readings
  co.release_s = 1.0;
  co.warmup_s = 1.0;
  co.tau_s = 2.0;     // a rest between presses lasts a few seconds
  return co;
}

bool untouched(double load) { return load >= 0 && load < 2.0; }  // grams

}  // namespace

TEST(Drift, RealDriftIsFollowedCorrectedAndReported) {
  const std::string root = std::string(PLIES_DATA_DIR) + "/eflesh/normal_force/";
  std::vector<ProbeRun> runs;
  for (const char* r : kRuns) runs.push_back(load_run(root + r));
  ASSERT_EQ(runs.size(), 3u);
  for (const auto& r : runs) ASSERT_GT(r.x.size(), 3000u);

  // "Training range": run 1's untouched field (load cell at 0 g; half its
  // rows are invalid), per channel: 2nd to 98th percentile, and the mean.
  const std::size_t C = 15;
  std::vector<float> lo(C), hi(C), centre(C);
  {
    const ProbeRun& r = runs[0];
    for (std::size_t c = 0; c < C; ++c) {
      std::vector<float> v;
      double sum = 0;
      for (std::size_t i = 0; i < r.x.size(); ++i)
        if (untouched(r.load[i])) {
          v.push_back(r.x[i][c]);
          sum += r.x[i][c];
        }
      ASSERT_GT(v.size(), 100u);
      std::sort(v.begin(), v.end());
      lo[c] = v[v.size() * 2 / 100];
      hi[c] = v[v.size() * 98 / 100];
      centre[c] = std::clamp(float(sum / double(v.size())), lo[c], hi[c]);
    }
  }

  std::vector<plot::Panel> panels;
  const int shown = 3;  // m1_x: the channel that drifts most
  double raw_err_sum[3] = {}, fixed_err_sum[3] = {};
  std::size_t err_n[3] = {}, drift_readings[3] = {}, agree[3] = {}, judged[3] = {};
  for (std::size_t k = 0; k < runs.size(); ++k) {
    const ProbeRun& r = runs[k];
    Rebaseliner rb(5, eflesh_contact(), lo, hi, centre, true);
    plot::Panel p{std::string("run ") + std::to_string(k + 1) + (k == 0 ? " (the training range)" : "") +
                      " - real eFlesh recording",
                  "time (s)", "m1_x (uT)", {}};
    plot::Series raw{"reading", {}, {}}, base{"tracked baseline", {}, {}}, band_lo{"training range", {}, {}},
        band_hi{"", {}, {}}, flagged{"drift reported", {}, {}};
    // The baseline follows the field between presses. The probe touches the
    // board most of the time in these runs, too often for the detector to
    // find rest by itself (its agreement with the load cell is reported
    // below); the tracker is told what the load cell says, as a controller
    // tells it when its gripper is open (0 g: at rest; invalid rows count as touched).
    ContactDetector alone(5, eflesh_contact());
    for (std::size_t i = 0; i < r.x.size(); ++i) {
      alone.update(r.x[i].data());
      if (alone.ready() && (untouched(r.load[i]) || r.load[i] >= 20.0)) {
        ++judged[k];
        agree[k] += alone.in_contact() == (r.load[i] >= 20.0);
      }
      const float* y = rb.apply(r.x[i].data(), untouched(r.load[i]) ? 0 : 1);
      if (!untouched(r.load[i])) continue;
      if (!rb.contact().ready()) continue;
      // Untouched readings, raw and as the model sees them, against the training centre.
      double raw_e = 0, fixed_e = 0;
      for (std::size_t c = 0; c < C; ++c) {
        raw_e = std::max(raw_e, std::fabs(double(r.x[i][c]) - centre[c]));
        fixed_e = std::max(fixed_e, std::fabs(double(y[c]) - centre[c]));
      }
      raw_err_sum[k] += raw_e;
      fixed_err_sum[k] += fixed_e;
      ++err_n[k];
      drift_readings[k] += rb.drifted();
      raw.x.push_back(r.t[i]);
      raw.y.push_back(r.x[i][shown]);
      base.x.push_back(r.t[i]);
      base.y.push_back(rb.baseline(shown));
      band_lo.x.push_back(r.t[i]);
      band_lo.y.push_back(lo[shown]);
      band_hi.x.push_back(r.t[i]);
      band_hi.y.push_back(hi[shown]);
      flagged.x.push_back(r.t[i]);
      flagged.y.push_back(rb.drifted() ? double(rb.baseline(shown)) : NAN);
    }
    p.series = {raw, base, band_lo, band_hi, flagged};
    panels.push_back(p);
    std::printf("run %zu: untouched readings' largest channel error vs the training centre: raw %.1f uT, re-baselined "
                "%.1f uT (mean over %zu untouched); drift reported on %zu of them; contact vs load cell (20 g) agrees on "
                "%.1f%%\n",
                k + 1, raw_err_sum[k] / double(err_n[k]), fixed_err_sum[k] / double(err_n[k]), err_n[k],
                drift_readings[k], 100.0 * double(agree[k]) / double(judged[k]));
  }
  // Run 1 is its own training range: nothing to report. Runs 2 and 3 end
  // past it (m1_x +~190 uT over the three runs): reported.
  EXPECT_EQ(drift_readings[0], 0u);
  EXPECT_GT(drift_readings[1], 100u);
  EXPECT_GT(drift_readings[2], 100u);
  // Re-baselining brings the later runs' untouched field back to the training centre.
  for (int k = 1; k < 3; ++k) EXPECT_LT(fixed_err_sum[k], 0.5 * raw_err_sum[k]) << "run " << k + 1;
  // The contact detector on its own, against the load cell: better than
  // chance, far from perfect on a board pressed most of the time (docs/sensor.md).
  for (int k = 0; k < 3; ++k) EXPECT_GT(double(agree[k]) / double(judged[k]), 0.6) << "run " << k + 1;

  if (const char* dir = std::getenv("PLIES_DOC_FIGURES")) plot::write_line_plots(std::string(dir) + "/drift-eflesh.png", panels, 1, 900, 300);
}
