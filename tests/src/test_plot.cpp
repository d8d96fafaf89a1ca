// The PNG plot writers: files appear, are PNGs of the expected size, bad input throws plies::Error.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "src/error.hpp"
#include "src/plot.hpp"

namespace fs = std::filesystem;
using namespace plies;

namespace {

fs::path temp_dir() {
  auto d = fs::temp_directory_path() / ("plies_test_plot_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

// Width and height from a PNG's IHDR chunk; {0, 0} when not a PNG.
std::pair<int, int> png_size(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  unsigned char h[24] = {};
  f.read(reinterpret_cast<char*>(h), 24);
  const unsigned char sig[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (!f || !std::equal(sig, sig + 8, h)) return {0, 0};
  auto be = [&](int o) { return (h[o] << 24) | (h[o + 1] << 16) | (h[o + 2] << 8) | h[o + 3]; };
  return {be(16), be(20)};
}

}  // namespace

TEST(Plot, NiceTicksCoverRangeWithRoundSteps) {
  const auto t = plot::nice_ticks(0.0, 1.0, 5);
  ASSERT_GE(t.size(), 4u);
  EXPECT_NEAR(t.front(), 0.0, 1e-12);
  EXPECT_NEAR(t.back(), 1.0, 1e-12);
  EXPECT_NEAR(t[1] - t[0], 0.2, 1e-12);
  const auto u = plot::nice_ticks(-1234.0, 9876.0, 6);
  for (double v : u) EXPECT_TRUE(v >= -1234.0 && v <= 9876.0);
  EXPECT_TRUE(plot::nice_ticks(1.0, 1.0).empty());
  EXPECT_GE(plot::nice_ticks(-190.0, 190.0, 3).size(), 2u);  // never a lone tick
}

TEST(Plot, LinePlotsWriteAPngOfTheGridSize) {
  plot::Panel a{"sine", "time (s)", "value", {}}, b{"with gaps", "x", "y", {}};
  plot::Series s{"sin", {}, {}}, c{"cos", {}, {}}, g{"", {}, {}};
  for (int i = 0; i < 500; ++i) {
    const double x = i * 0.01;
    s.x.push_back(x), s.y.push_back(std::sin(x));
    c.x.push_back(x), c.y.push_back(std::cos(x));
    g.x.push_back(x), g.y.push_back(i % 100 == 50 ? NAN : x * x);
  }
  a.series = {s, c};
  b.series = {g};
  const auto p = temp_dir() / "lines.png";
  plot::write_line_plots(p.string(), {a, b, a}, /*columns=*/2, 400, 250);
  EXPECT_EQ(png_size(p), std::make_pair(800, 500));
  // No temporary left behind.
  for (const auto& e : fs::directory_iterator(temp_dir())) EXPECT_EQ(e.path().string().find(".tmp."), std::string::npos);
}

TEST(Plot, ConstantAndEmptySeriesStillDraw) {
  plot::Panel a{"flat", "", "", {{"flat", {0, 1, 2}, {5, 5, 5}}, {"empty", {}, {}}}};
  const auto p = temp_dir() / "flat.png";
  EXPECT_NO_THROW(plot::write_line_plots(p.string(), {a}));
  EXPECT_EQ(png_size(p), std::make_pair(640, 320));
}

TEST(Plot, HeatmapAndBarChartWritePngs) {
  const auto h = temp_dir() / "cm.png";
  plot::write_heatmap(h.string(), {{1.0, 0.0}, {0.13, 0.87}}, {"0 layers", "1 layer"}, {"0", "1"},
                      "confusion (simulated)");
  EXPECT_GT(png_size(h).first, 100);
  const auto b = temp_dir() / "bars.png";
  plot::write_bar_chart(b.string(), {"gray", "white", "patterned"},
                        {{"kNN", {0.84, 0.7, 0.6}, {0.06, 0.05, 0.04}}, {"CNN-LSTM", {0.98, 0.9, 0.8}, {}}},
                        "balanced accuracy (simulated)", "balanced accuracy");
  EXPECT_GT(png_size(b).first, 100);
}

TEST(Plot, BadInputThrowsErrorNamingTheFile) {
  const auto p = (temp_dir() / "bad.png").string();
  auto expect_error = [&](auto&& f, const std::string& needle) {
    try {
      f();
      FAIL() << "no exception, expected: " << needle;
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find(p), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expect_error([&] { plot::write_line_plots(p, {}); }, "no panels");
  expect_error([&] { plot::write_line_plots(p, {plot::Panel{"t", "", "", {{"s", {1, 2}, {1}}}}}); }, "y values");
  expect_error([&] { plot::write_heatmap(p, {{1, 0}, {1}}, {"a", "b"}, {"a", "b"}, "t"); }, "row 1");
  expect_error([&] { plot::write_heatmap(p, {{1, 0}}, {"a", "b"}, {"a", "b"}, "t"); }, "labels");
  expect_error([&] { plot::write_bar_chart(p, {"a"}, {{"g", {1, 2}, {}}}, "t", "y"); }, "values");
  expect_error([&] { plot::write_bar_chart(p, {"a"}, {{"g", {1}, {1, 2}}}, "t", "y"); }, "errors");
  try {
    plot::write_line_plots((temp_dir() / "no_such_dir" / "x.png").string(), {plot::Panel{"t", "", "", {}}});
    FAIL() << "no exception for a missing directory";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("does not exist"), std::string::npos) << e.what();
  }
  EXPECT_FALSE(fs::exists(p));
}

// A magnetometer's x/y/z triples are one panel per chip, named by the prefix;
// anything else is drawn in panels of at most 4 channels, none called a chip.
TEST(Plot, ChannelPanelsFollowTheChannelNames) {
  using plot::channel_panels;
  const auto mag = channel_panels({"b0_m0_x", "b0_m0_y", "b0_m0_z", "b0_m1_X", "b0_m1_Y", "b0_m1_Z"});
  EXPECT_TRUE(mag.magnetometer);
  ASSERT_EQ(mag.panels.size(), 2u);
  EXPECT_EQ(mag.panels[1].title, "b0_m1");
  EXPECT_EQ(mag.panels[1].first, 3u);
  EXPECT_EQ(mag.panels[1].count, 3u);
  EXPECT_EQ(channel_panels({"x", "y", "z"}).panels.at(0).title, "chip 0");

  std::vector<std::string> cepstra;
  for (int c = 0; c < 12; ++c) cepstra.push_back("c" + std::to_string(c));  // 12 = 4 triples, but not x/y/z
  const auto jv = channel_panels(cepstra);
  EXPECT_FALSE(jv.magnetometer);
  ASSERT_EQ(jv.panels.size(), 3u);
  EXPECT_EQ(jv.panels[0].title, "c0 .. c3");
  const auto ten = channel_panels({"a", "b", "c", "d", "e", "f", "g", "h", "i", "j"});
  ASSERT_EQ(ten.panels.size(), 3u);
  EXPECT_EQ(ten.panels[0].count + ten.panels[1].count + ten.panels[2].count, 10u);
  EXPECT_EQ(ten.panels[2].count, 3u);
  EXPECT_EQ(ten.panels[2].first, 7u);
  // Bx0 By0 Bz0: the axis letter inside the name.
  const auto inner = channel_panels({"Bx0", "By0", "Bz0", "Bx1", "By1", "Bz1"});
  EXPECT_TRUE(inner.magnetometer);
  EXPECT_EQ(inner.panels.at(1).title, "B1");
  // A triple whose prefixes differ is not a chip.
  EXPECT_FALSE(channel_panels({"m0_x", "m1_y", "m0_z"}).magnetometer);
  EXPECT_EQ(channel_panels({"force"}).panels.at(0).title, "force");
}
