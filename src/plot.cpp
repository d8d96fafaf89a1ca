// PNG plots drawn with OpenCV (core, imgproc, imgcodecs). Coordinates: image
// pixels, origin top-left; a plot area maps data (x, y) to pixels with y up.
#include "src/plot.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "src/atomic_file.hpp"
#include "src/error.hpp"

namespace plies::plot {

namespace {

constexpr int kFont = cv::FONT_HERSHEY_SIMPLEX;
constexpr double kTextScale = 0.42;   // tick labels, legends
constexpr double kTitleScale = 0.52;  // panel titles
const cv::Scalar kBlack(0, 0, 0), kWhite(255, 255, 255), kGrid(225, 225, 225), kAxis(60, 60, 60);

// Matplotlib's tab10 followed by lighter/darker companions (BGR), so up to 20
// series get distinct colours; beyond that the palette repeats.
const cv::Scalar kPalette[] = {
    {180, 119, 31},  {14, 127, 255},  {44, 160, 44},   {40, 39, 214},   {189, 103, 148},
    {75, 86, 140},   {194, 119, 227}, {127, 127, 127}, {34, 189, 188},  {207, 190, 23},
    {232, 199, 174}, {120, 187, 255}, {138, 223, 152}, {150, 152, 255}, {213, 176, 197},
    {148, 156, 196}, {210, 182, 247}, {199, 199, 199}, {141, 219, 219}, {229, 218, 158}};
cv::Scalar colour(std::size_t i) { return kPalette[i % (sizeof(kPalette) / sizeof(kPalette[0]))]; }

cv::Size text_size(const std::string& s, double scale, int thickness = 1) {
  int base = 0;
  return cv::getTextSize(s, kFont, scale, thickness, &base);
}

// Draws `s` with its anchor at (x, y): align -1 left, 0 centre, 1 right; y is the baseline.
void put_text(cv::Mat& img, const std::string& s, int x, int y, double scale, int align = -1,
              const cv::Scalar& c = kBlack, int thickness = 1) {
  if (s.empty()) return;
  const auto sz = text_size(s, scale, thickness);
  const int x0 = align < 0 ? x : align == 0 ? x - sz.width / 2 : x - sz.width;
  cv::putText(img, s, {x0, y}, kFont, scale, c, thickness, cv::LINE_AA);
}

// Vertical text (reading bottom to top) centred on (cx, cy): drawn on a
// white patch, rotated, and merged with min() so it darkens only.
void put_text_vertical(cv::Mat& img, const std::string& s, int cx, int cy, double scale) {
  if (s.empty()) return;
  const auto sz = text_size(s, scale);
  cv::Mat patch(sz.height + 8, sz.width + 4, CV_8UC3, kWhite);
  cv::putText(patch, s, {2, sz.height + 2}, kFont, scale, kBlack, 1, cv::LINE_AA);
  cv::Mat rot;
  cv::rotate(patch, rot, cv::ROTATE_90_COUNTERCLOCKWISE);
  cv::Rect dst(cx - rot.cols / 2, cy - rot.rows / 2, rot.cols, rot.rows);
  dst &= cv::Rect(0, 0, img.cols, img.rows);
  if (dst.area() <= 0) return;
  cv::Mat roi = img(dst);
  cv::min(roi, rot(cv::Rect(dst.x - (cx - rot.cols / 2), dst.y - (cy - rot.rows / 2), dst.width, dst.height)),
          roi);
}

// Tick label with as many decimals as the tick step needs.
std::string tick_label(double v, double step) {
  if (std::abs(v) < step * 1e-9) v = 0.0;
  char buf[64];
  if (std::abs(v) >= 1e6 || (v != 0.0 && std::abs(v) < 1e-4)) {
    std::snprintf(buf, sizeof buf, "%.3g", v);
  } else {
    const int decimals = std::clamp(int(std::ceil(-std::log10(step) - 1e-9)), 0, 6);
    std::snprintf(buf, sizeof buf, "%.*f", decimals, v);
  }
  return buf;
}

// Maps data coordinates into a pixel rectangle (y grows upwards in data).
struct Axes {
  cv::Rect area;
  double x0, x1, y0, y1;
  cv::Point2d to_px(double x, double y) const {
    return {area.x + (x - x0) / (x1 - x0) * area.width, area.y + area.height - (y - y0) / (y1 - y0) * area.height};
  }
};

// A range that is finite and not empty.
void fix_range(double& lo, double& hi) {
  if (!std::isfinite(lo) || !std::isfinite(hi)) {
    lo = 0.0;
    hi = 1.0;
  }
  if (hi - lo <= std::abs(hi) * 1e-12 + 1e-300) {
    const double pad = std::abs(lo) > 0 ? std::abs(lo) * 0.05 : 0.5;
    lo -= pad;
    hi += pad;
  }
}

// Frame, grid, ticks and labels; x ticks are skipped when `x_ticks` is false (bar charts).
void draw_axes(cv::Mat& img, const Axes& ax, const std::string& title, const std::string& xlabel,
               const std::string& ylabel, bool x_ticks = true) {
  const auto& a = ax.area;
  const auto y_ticks = nice_ticks(ax.y0, ax.y1, std::max(3, a.height / 45));
  const double y_step = y_ticks.size() > 1 ? y_ticks[1] - y_ticks[0] : 1.0;
  for (double t : y_ticks) {
    const int y = int(std::lround(ax.to_px(ax.x0, t).y));
    cv::line(img, {a.x, y}, {a.x + a.width, y}, kGrid, 1);
    cv::line(img, {a.x - 4, y}, {a.x, y}, kAxis, 1);
    put_text(img, tick_label(t, y_step), a.x - 7, y + 4, kTextScale, 1);
  }
  if (x_ticks) {
    const auto ticks = nice_ticks(ax.x0, ax.x1, std::max(3, a.width / 90));
    const double step = ticks.size() > 1 ? ticks[1] - ticks[0] : 1.0;
    for (double t : ticks) {
      const int x = int(std::lround(ax.to_px(t, ax.y0).x));
      cv::line(img, {x, a.y}, {x, a.y + a.height}, kGrid, 1);
      cv::line(img, {x, a.y + a.height}, {x, a.y + a.height + 4}, kAxis, 1);
      put_text(img, tick_label(t, step), x, a.y + a.height + 17, kTextScale, 0);
    }
  }
  cv::rectangle(img, a, kAxis, 1);
  put_text(img, title, a.x + a.width / 2, a.y - 9, kTitleScale, 0, kBlack, 1);
  put_text(img, xlabel, a.x + a.width / 2, a.y + a.height + 36, kTextScale, 0);
  put_text_vertical(img, ylabel, a.x - 62, a.y + a.height / 2, kTextScale);
}

// Legend: entries in columns of `height` pixels starting at (x, y), a swatch per entry.
int legend_width(const std::vector<std::string>& names) {
  int w = 0;
  for (const auto& n : names) w = std::max(w, text_size(n, kTextScale).width);
  return w + 30;
}
void draw_legend(cv::Mat& img, const std::vector<std::string>& names, int x, int y, int height, bool bars) {
  constexpr int kRow = 15;
  const int per_col = std::max(1, height / kRow);
  const int col_w = legend_width(names) + 6;
  for (std::size_t i = 0; i < names.size(); ++i) {
    const int cx = x + int(i / std::size_t(per_col)) * col_w;
    const int cy = y + int(i % std::size_t(per_col)) * kRow + 8;
    if (bars) cv::rectangle(img, {cx, cy - 5}, {cx + 18, cy + 4}, colour(i), cv::FILLED);
    else cv::line(img, {cx, cy}, {cx + 18, cy}, colour(i), 2, cv::LINE_AA);
    put_text(img, names[i], cx + 24, cy + 4, kTextScale);
  }
}
int legend_total_width(const std::vector<std::string>& names, int height) {
  if (names.empty()) return 0;
  const int per_col = std::max(1, height / 15);
  const int cols = int((names.size() + std::size_t(per_col) - 1) / std::size_t(per_col));
  return cols * (legend_width(names) + 6) + 10;
}

// PNG-encodes and writes atomically.
void save_png(const std::string& path, const cv::Mat& img) {
  std::vector<uchar> buf;
  if (!cv::imencode(".png", img, buf)) throw Error(path + ": PNG encoding failed");
  AtomicOutput out(path);
  {
    std::ofstream f(out.temp_path(), std::ios::binary);
    if (!f) throw Error(path + ": cannot create file");
    f.write(reinterpret_cast<const char*>(buf.data()), std::streamsize(buf.size()));
    f.close();
    if (!f) throw Error(path + ": write failed");
  }
  out.commit();
}

}  // namespace

// One pass of the 1-2-2.5-5 step choice.
static std::vector<double> nice_ticks_once(double lo, double hi, int target);

std::vector<double> nice_ticks(double lo, double hi, int target) {
  if (!std::isfinite(lo) || !std::isfinite(hi) || hi <= lo || target < 1) return {};
  // A round step can leave a single tick inside a short range: ask for more.
  for (int t = target; t < target + 8; ++t) {
    auto ticks = nice_ticks_once(lo, hi, t);
    if (ticks.size() >= 2) return ticks;
  }
  return nice_ticks_once(lo, hi, target + 8);
}

static std::vector<double> nice_ticks_once(double lo, double hi, int target) {
  const double raw = (hi - lo) / target;
  const double mag = std::pow(10.0, std::floor(std::log10(raw)));
  double step = mag;
  for (double m : {1.0, 2.0, 2.5, 5.0, 10.0}) {
    step = m * mag;
    if (step >= raw) break;
  }
  std::vector<double> ticks;
  const double first = std::ceil(lo / step - 1e-9) * step;
  for (double t = first; t <= hi + step * 1e-9 && ticks.size() < 1000; t += step) ticks.push_back(t);
  return ticks;
}

void write_line_plots(const std::string& png_path, const std::vector<Panel>& panels, int columns, int panel_width,
                      int panel_height) {
  if (panels.empty()) throw Error(png_path + ": nothing to plot (no panels)");
  if (columns < 1) throw Error(png_path + ": columns must be at least 1, got " + std::to_string(columns));
  if (panel_width < 200 || panel_height < 140 || panel_width > 8000 || panel_height > 8000)
    throw Error(png_path + ": panel size " + std::to_string(panel_width) + "x" + std::to_string(panel_height) +
                " outside 200x140 .. 8000x8000");
  for (const auto& p : panels)
    for (const auto& s : p.series)
      if (s.x.size() != s.y.size())
        throw Error(png_path + ": series '" + s.name + "' of panel '" + p.title + "' has " +
                    std::to_string(s.x.size()) + " x values but " + std::to_string(s.y.size()) + " y values");
  const int cols = std::min<int>(columns, int(panels.size()));
  const int rows = int((panels.size() + std::size_t(cols) - 1) / std::size_t(cols));
  cv::Mat img(rows * panel_height, cols * panel_width, CV_8UC3, kWhite);
  for (std::size_t pi = 0; pi < panels.size(); ++pi) {
    const Panel& p = panels[pi];
    const int ox = int(pi % std::size_t(cols)) * panel_width, oy = int(pi / std::size_t(cols)) * panel_height;
    double x0 = std::numeric_limits<double>::infinity(), x1 = -x0, y0 = x0, y1 = -x0;
    std::vector<std::string> names;
    bool any_named = false;
    for (const auto& s : p.series) {
      names.push_back(s.name);
      any_named |= !s.name.empty();
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) continue;
        x0 = std::min(x0, s.x[i]);
        x1 = std::max(x1, s.x[i]);
        y0 = std::min(y0, s.y[i]);
        y1 = std::max(y1, s.y[i]);
      }
    }
    fix_range(x0, x1);
    fix_range(y0, y1);
    const double pad = 0.05 * (y1 - y0);
    y0 -= pad;
    y1 += pad;
    const int inner_h = panel_height - 30 - 48;
    const int legend_w = any_named ? legend_total_width(names, inner_h) : 0;
    Axes ax{cv::Rect(ox + 78, oy + 30, std::max(40, panel_width - 78 - 16 - legend_w), inner_h), x0, x1, y0, y1};
    draw_axes(img, ax, p.title, p.xlabel, p.ylabel);
    cv::Mat clip = img(ax.area);  // lines are drawn in the plot area only
    for (std::size_t si = 0; si < p.series.size(); ++si) {
      const auto& s = p.series[si];
      std::vector<cv::Point> run;
      auto flush = [&] {
        if (run.size() >= 2) cv::polylines(clip, run, false, colour(si), 1, cv::LINE_AA);
        else if (run.size() == 1) cv::circle(clip, run[0], 2, colour(si), cv::FILLED, cv::LINE_AA);
        run.clear();
      };
      for (std::size_t i = 0; i < s.x.size(); ++i) {
        if (!std::isfinite(s.x[i]) || !std::isfinite(s.y[i])) {
          flush();
          continue;
        }
        const auto q = ax.to_px(s.x[i], s.y[i]);
        run.emplace_back(int(std::lround(q.x)) - ax.area.x, int(std::lround(q.y)) - ax.area.y);
      }
      flush();
    }
    cv::rectangle(img, ax.area, kAxis, 1);
    if (any_named) draw_legend(img, names, ax.area.x + ax.area.width + 12, ax.area.y, inner_h, false);
  }
  save_png(png_path, img);
}

void write_heatmap(const std::string& png_path, const std::vector<std::vector<double>>& values,
                   const std::vector<std::string>& row_labels, const std::vector<std::string>& col_labels,
                   const std::string& title, const std::string& xlabel, const std::string& ylabel) {
  if (values.empty() || values[0].empty()) throw Error(png_path + ": heatmap has no cells");
  const std::size_t R = values.size(), C = values[0].size();
  for (std::size_t r = 0; r < R; ++r)
    if (values[r].size() != C)
      throw Error(png_path + ": heatmap row " + std::to_string(r) + " has " + std::to_string(values[r].size()) +
                  " cells, expected " + std::to_string(C));
  if (row_labels.size() != R || col_labels.size() != C)
    throw Error(png_path + ": heatmap is " + std::to_string(R) + "x" + std::to_string(C) + " but has " +
                std::to_string(row_labels.size()) + " row and " + std::to_string(col_labels.size()) + " column labels");
  double lo = std::numeric_limits<double>::infinity(), hi = -lo;
  for (const auto& row : values)
    for (double v : row)
      if (std::isfinite(v)) lo = std::min(lo, v), hi = std::max(hi, v);
  if (lo >= 0.0 && hi <= 1.0) lo = 0.0, hi = 1.0;  // proportions: a fixed scale compares across plots
  fix_range(lo, hi);
  int row_w = 0;
  for (const auto& l : row_labels) row_w = std::max(row_w, text_size(l, kTextScale).width);
  int col_w = 0;
  for (const auto& l : col_labels) col_w = std::max(col_w, text_size(l, kTextScale).width);
  const int cw = std::max(74, col_w + 12), ch = 46;
  const int left = 40 + row_w + 12, top = 48, bar_w = 18;
  const int tw = text_size(title, kTitleScale).width;
  const int W = std::max(left + int(C) * cw + 30 + bar_w + 60, tw + 20), H = top + int(R) * ch + 56;
  cv::Mat img(H, W, CV_8UC3, kWhite);
  // Matplotlib "Blues": white (low) to dark blue (high), BGR.
  const cv::Vec3d c_lo(255, 251, 247), c_hi(107, 48, 8);
  auto shade = [&](double v) {
    const double t = std::clamp((v - lo) / (hi - lo), 0.0, 1.0);
    const cv::Vec3d c = c_lo * (1.0 - t) + c_hi * t;
    return std::pair{cv::Scalar(c[0], c[1], c[2]), t};
  };
  for (std::size_t r = 0; r < R; ++r)
    for (std::size_t c = 0; c < C; ++c) {
      const cv::Rect cell(left + int(c) * cw, top + int(r) * ch, cw, ch);
      const double v = values[r][c];
      char buf[32];
      if (std::isfinite(v)) {
        const auto [col, t] = shade(v);
        cv::rectangle(img, cell, col, cv::FILLED);
        std::snprintf(buf, sizeof buf, "%.3f", v);
        put_text(img, buf, cell.x + cw / 2, cell.y + ch / 2 + 5, 0.5, 0, t > 0.55 ? kWhite : kBlack);
      } else {
        cv::rectangle(img, cell, cv::Scalar(235, 235, 235), cv::FILLED);
        put_text(img, "n/a", cell.x + cw / 2, cell.y + ch / 2 + 5, 0.5, 0);
      }
      cv::rectangle(img, cell, cv::Scalar(200, 200, 200), 1);
    }
  for (std::size_t r = 0; r < R; ++r) put_text(img, row_labels[r], left - 8, top + int(r) * ch + ch / 2 + 5, kTextScale, 1);
  for (std::size_t c = 0; c < C; ++c)
    put_text(img, col_labels[c], left + int(c) * cw + cw / 2, top + int(R) * ch + 18, kTextScale, 0);
  put_text(img, title, std::clamp(left + int(C) * cw / 2, tw / 2 + 10, W - tw / 2 - 10), 28, kTitleScale, 0);
  put_text(img, xlabel, left + int(C) * cw / 2, top + int(R) * ch + 42, kTextScale, 0);
  put_text_vertical(img, ylabel, 18, top + int(R) * ch / 2, kTextScale);
  // Colour bar with the scale's ends.
  const int bx = left + int(C) * cw + 30, bh = int(R) * ch;
  for (int y = 0; y < bh; ++y) {
    const auto [col, t] = shade(hi - (hi - lo) * double(y) / std::max(1, bh - 1));
    cv::line(img, {bx, top + y}, {bx + bar_w, top + y}, col, 1);
  }
  cv::rectangle(img, cv::Rect(bx, top, bar_w, bh), kAxis, 1);
  const auto ticks = nice_ticks(lo, hi, 5);
  const double step = ticks.size() > 1 ? ticks[1] - ticks[0] : 1.0;
  for (double t : ticks) {
    const int y = top + int(std::lround((hi - t) / (hi - lo) * (bh - 1)));
    cv::line(img, {bx + bar_w, y}, {bx + bar_w + 4, y}, kAxis, 1);
    put_text(img, tick_label(t, step), bx + bar_w + 7, y + 4, kTextScale);
  }
  save_png(png_path, img);
}

void write_bar_chart(const std::string& png_path, const std::vector<std::string>& categories,
                     const std::vector<BarGroup>& groups, const std::string& title, const std::string& ylabel) {
  if (categories.empty()) throw Error(png_path + ": bar chart has no categories");
  if (groups.empty()) throw Error(png_path + ": bar chart has no groups");
  const std::size_t K = categories.size();
  for (const auto& g : groups) {
    if (g.values.size() != K)
      throw Error(png_path + ": bar group '" + g.name + "' has " + std::to_string(g.values.size()) +
                  " values, expected one per category (" + std::to_string(K) + ")");
    if (!g.errors.empty() && g.errors.size() != K)
      throw Error(png_path + ": bar group '" + g.name + "' has " + std::to_string(g.errors.size()) +
                  " errors, expected none or " + std::to_string(K));
  }
  double lo = 0.0, hi = 0.0;  // bars start at zero
  for (const auto& g : groups)
    for (std::size_t k = 0; k < K; ++k) {
      const double v = g.values[k], e = g.errors.empty() ? 0.0 : std::abs(g.errors[k]);
      if (!std::isfinite(v)) continue;
      lo = std::min(lo, v - (std::isfinite(e) ? e : 0.0));
      hi = std::max(hi, v + (std::isfinite(e) ? e : 0.0));
    }
  fix_range(lo, hi);
  hi += 0.08 * (hi - lo);
  if (lo < 0) lo -= 0.08 * (hi - lo);
  std::vector<std::string> names;
  for (const auto& g : groups) names.push_back(g.name);
  const int bar = std::clamp(200 / int(groups.size()), 10, 36);
  const int cluster = bar * int(groups.size()) + 28;
  int cat_w = 0;
  for (const auto& c : categories) cat_w = std::max(cat_w, text_size(c, kTextScale).width + 10);
  const int slot = std::max(cluster, cat_w);
  const int plot_h = 300, legend_w = legend_total_width(names, plot_h);
  const int W = 78 + int(K) * slot + 16 + legend_w + 10, H = 30 + plot_h + 50;
  cv::Mat img(H, std::max(W, 320), CV_8UC3, kWhite);
  Axes ax{cv::Rect(78, 30, int(K) * slot, plot_h), 0.0, double(K), lo, hi};
  draw_axes(img, ax, title, "", ylabel, /*x_ticks=*/false);
  const int zero_y = int(std::lround(ax.to_px(0, 0).y));
  for (std::size_t k = 0; k < K; ++k) {
    const int cx = ax.area.x + int(k) * slot + slot / 2;
    put_text(img, categories[k], cx, ax.area.y + ax.area.height + 18, kTextScale, 0);
    const int x_first = cx - bar * int(groups.size()) / 2;
    for (std::size_t g = 0; g < groups.size(); ++g) {
      const double v = groups[g].values[k];
      if (!std::isfinite(v)) continue;
      const int x = x_first + int(g) * bar;
      const int y = int(std::lround(ax.to_px(0, v).y));
      cv::rectangle(img, {x + 1, std::min(y, zero_y)}, {x + bar - 2, std::max(y, zero_y)}, colour(g), cv::FILLED);
      if (!groups[g].errors.empty() && std::isfinite(groups[g].errors[k]) && groups[g].errors[k] != 0.0) {
        const double e = std::abs(groups[g].errors[k]);
        const int ya = int(std::lround(ax.to_px(0, v - e).y)), yb = int(std::lround(ax.to_px(0, v + e).y));
        const int xm = x + bar / 2;
        cv::line(img, {xm, ya}, {xm, yb}, kBlack, 1);
        cv::line(img, {xm - 4, ya}, {xm + 4, ya}, kBlack, 1);
        cv::line(img, {xm - 4, yb}, {xm + 4, yb}, kBlack, 1);
      }
    }
  }
  cv::line(img, {ax.area.x, zero_y}, {ax.area.x + ax.area.width, zero_y}, kAxis, 1);
  draw_legend(img, names, ax.area.x + ax.area.width + 14, ax.area.y, plot_h, true);
  save_png(png_path, img);
}

ChannelLayout channel_panels(const std::vector<std::string>& channels) {
  const std::size_t C = channels.size();
  // A triple is three names that differ in one place only, where they read
  // x, y, z (any case): m0_x m0_y m0_z, Bx0 By0 Bz0. The chip's name is the
  // name without that letter (m0, B0).
  auto triple_prefix = [&](std::size_t c0, std::string& prefix) {
    const std::string &a = channels[c0], &b = channels[c0 + 1], &c = channels[c0 + 2];
    if (a.size() != b.size() || a.size() != c.size()) return false;
    std::size_t at = std::string::npos;
    for (std::size_t i = 0; i < a.size(); ++i)
      if (a[i] != b[i] || a[i] != c[i]) {
        if (at != std::string::npos) return false;  // a second difference
        at = i;
      }
    const auto low = [](char ch) { return char(std::tolower(static_cast<unsigned char>(ch))); };
    if (at == std::string::npos || low(a[at]) != 'x' || low(b[at]) != 'y' || low(c[at]) != 'z') return false;
    prefix = a.substr(0, at) + a.substr(at + 1);
    return true;
  };
  ChannelLayout out;
  out.magnetometer = C > 0 && C % 3 == 0;
  std::vector<ChannelPanel> chips;
  for (std::size_t c0 = 0; out.magnetometer && c0 < C; c0 += 3) {
    std::string prefix;
    out.magnetometer = triple_prefix(c0, prefix);
    while (!prefix.empty() && (prefix.back() == '_' || prefix.back() == '-' || prefix.back() == '.')) prefix.pop_back();
    while (!prefix.empty() && (prefix.front() == '_' || prefix.front() == '-' || prefix.front() == '.')) prefix.erase(0, 1);
    chips.push_back({prefix.empty() ? "chip " + std::to_string(c0 / 3) : prefix, c0, 3});
  }
  if (out.magnetometer) {
    out.panels = std::move(chips);
    return out;
  }
  // At most 4 lines a panel, the panels as even as that allows (10: 4, 3, 3).
  const std::size_t n_panels = (C + 3) / 4;
  for (std::size_t p = 0, c0 = 0; p < n_panels; ++p) {
    const std::size_t count = (C - c0 + (n_panels - p) - 1) / (n_panels - p);
    out.panels.push_back({count == 1 ? channels[c0] : channels[c0] + " .. " + channels[c0 + count - 1], c0, count});
    c0 += count;
  }
  return out;
}

}  // namespace plies::plot
