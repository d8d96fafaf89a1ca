// Small PNG plots for reports and docs: line-plot grids, annotated heatmaps
// (confusion matrices), grouped bar charts with error bars. Drawing is done
// with OpenCV inside plot.cpp only; this header pulls in nothing but std.
//
// Tutorial:
//   plies::plot::Panel p{"m0 over time", "time (s)", "B (uT)", {}};
//   p.series.push_back({"m0_x", t, bx});
//   plies::plot::write_line_plots("out.png", {p});
//   plies::plot::write_heatmap("cm.png", cm, {"0","1"}, {"0","1"}, "confusion (simulated)");
//
// Every writer checks its input (sizes agree, something to draw) and throws
// plies::Error with a one-line message naming the file; writes are atomic
// (temporary file beside the target, then rename). Non-finite values are
// skipped (line plots break the line there).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace plies::plot {

// One line: x and y of equal length.
struct Series {
  std::string name;
  std::vector<double> x, y;
};

// One set of axes with any number of lines; a legend is drawn when any series has a name.
struct Panel {
  std::string title, xlabel, ylabel;
  std::vector<Series> series;
};

// A grid of line-plot panels (row-major, `columns` wide) with axes, ticks,
// grid lines and legends. Each panel is panel_width x panel_height pixels.
void write_line_plots(const std::string& png_path, const std::vector<Panel>& panels, int columns = 1,
                      int panel_width = 640, int panel_height = 320);

// Annotated heatmap, e.g. a normalised confusion matrix: values is
// [rows][cols], each cell printed with 3 decimals; colour scale from the
// smallest to the largest finite value (0..1 when all values lie there).
void write_heatmap(const std::string& png_path, const std::vector<std::vector<double>>& values,
                   const std::vector<std::string>& row_labels, const std::vector<std::string>& col_labels,
                   const std::string& title, const std::string& xlabel = "predicted",
                   const std::string& ylabel = "true");

// One group of bars: one value per category; `errors` empty or one
// half-height per category (drawn as error bars).
struct BarGroup {
  std::string name;
  std::vector<double> values, errors;
};

// Grouped bar chart: one cluster per category, one bar per group, legend of groups.
void write_bar_chart(const std::string& png_path, const std::vector<std::string>& categories,
                     const std::vector<BarGroup>& groups, const std::string& title, const std::string& ylabel);

// How a dataset's channels are split into panels. A magnetometer's channels
// come as triples whose names differ only in an x, y, z (m0_x m0_y m0_z,
// b1_m4_x ..., Bx0 By0 Bz0): one panel per chip, titled by the rest ("m0"). Any other
// channels (a microphone's cepstra, a force sensor's axes) are drawn as they
// are, at most 4 to a panel, titled by the first and last name: a panel
// titled "chip" and an axis in uT had been drawn for them too.
struct ChannelPanel {
  std::string title;
  std::size_t first = 0, count = 0;
};
struct ChannelLayout {
  bool magnetometer = false;
  std::vector<ChannelPanel> panels;
};
ChannelLayout channel_panels(const std::vector<std::string>& channels);

// Tick positions ("nice" numbers: 1, 2, 5 x 10^k) covering [lo, hi] with
// about `target` ticks. Exposed for tests.
std::vector<double> nice_ticks(double lo, double hi, int target = 6);

}  // namespace plies::plot
