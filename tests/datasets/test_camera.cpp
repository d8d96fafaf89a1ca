// The simulated webcam (datasets/camera.hpp): deterministic frames at the
// right times, tied to the right readings, showing the simulator's geometry
// (the tip gap in pixels follows gap_mm; a swept layer is not between the
// pads), scaling with the width, and the cloth table's appearance fields.
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "datasets/camera.hpp"
#include "datasets/frames.hpp"
#include "datasets/sim_physics.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "tests/test_util.hpp"

namespace fs = std::filesystem;
using namespace plies;
using plies::test::error_of;

namespace {

const SimConfig& config() {
  static const SimConfig cfg = load_sim_config();
  return cfg;
}

struct Grasp {
  GraspSpec spec;
  EpisodeSignal sig;
};

Grasp grasp(int layers, uint64_t seed, const std::string& cloth = "gray_towel") {
  Grasp g;
  g.spec.cloth = cloth;
  g.spec.layers_pinched = layers;
  g.spec.stack_layers = layers + 3;
  Rng rng(seed);
  g.sig = simulate_grasp(config(), g.spec, rng);
  return g;
}

RenderedFrames frames(const Grasp& g, const CameraOptions& cam, uint64_t seed, std::size_t n = 0) {
  const std::size_t end = n ? g.sig.grasp_begin + n : g.sig.grasp_end;
  return render_grasp_frames(config(), g.spec, g.sig, g.sig.grasp_begin, end, cam, seed);
}

// Rows of light pixels between the skin and the upper pad in column x: the
// visible tip gap. From the bottom of the frame up, the first dark run is
// the skin (near black; the table, the white towel and the blue finger are
// lighter), then the cloth between the tips, then the rubber pad (dark).
int visible_gap_px(const Image& im, int x, double skin_px) {
  auto dark = [&](int y) {
    const uint8_t* p = im.pixel(x, y);
    return (int(p[0]) + p[1] + p[2]) / 3 < 80;
  };
  int y = im.height - 1;
  while (y > 0 && !dark(y)) --y;  // up to the skin
  if (y == 0) return -1;
  const int bottom_of_skin = y;
  while (y > 0 && dark(y)) --y;  // through it
  if (bottom_of_skin - y > skin_px + 3) return 0;  // one dark run: the pad touches the skin
  const int top_of_skin = y;
  while (y > 0 && !dark(y)) --y;  // the cloth, up to the pad
  return top_of_skin - y;
}

}  // namespace

TEST(Camera, OptionsScaleWithTheWidth) {
  CameraOptions cam;
  EXPECT_EQ(cam.height(), 480);
  EXPECT_EQ(cam.crop(), 360);  // the reference recipe's crop
  EXPECT_EQ(cam.sensor_x(), 320.0);
  EXPECT_EQ(cam.sensor_y(), 240.0);
  EXPECT_DOUBLE_EQ(cam.frame_rate(400.0), 400.0 / 7.5);
  cam.width = 160;
  EXPECT_EQ(cam.height(), 120);
  EXPECT_EQ(cam.crop(), 90);
  EXPECT_EQ(cam.sensor_x(), 80.0);
  cam.fps = 30;
  EXPECT_EQ(cam.frame_rate(400.0), 30.0);
  cam.width = 8;
  EXPECT_THROW(check_camera_options(cam, 400), UsageError);
  cam.width = 160;
  cam.fps = 500;  // more frames than readings
  EXPECT_THROW(check_camera_options(cam, 400), UsageError);
}

TEST(Camera, FramesComeAtTheWebcamRateTiedToTheLastReadingBefore) {
  const Grasp g = grasp(2, 3);
  CameraOptions cam;
  cam.width = 64;
  const RenderedFrames fr = frames(g, cam, 11);
  const std::size_t n = g.sig.grasp_end - g.sig.grasp_begin;
  // ~350 readings at 400 Hz, frames at 400 / 7.5 Hz: 7-8x fewer.
  EXPECT_GE(fr.size(), n / 8);
  EXPECT_LE(fr.size(), n / 7 + 1);
  ASSERT_EQ(fr.images.size(), fr.size());
  ASSERT_EQ(fr.encoded.size(), fr.size());
  for (std::size_t f = 0; f < fr.size(); ++f) {
    const std::size_t r = fr.reading[f];
    ASSERT_GE(r, g.sig.grasp_begin);
    ASSERT_LT(r, g.sig.grasp_end);
    EXPECT_LE(g.sig.timestamps[r], fr.timestamps[f]);
    if (r + 1 < g.sig.grasp_end) {
      EXPECT_GT(g.sig.timestamps[r + 1], fr.timestamps[f]);
    }
    if (f) {
      EXPECT_NEAR(fr.timestamps[f] - fr.timestamps[f - 1], 7.5 / 400.0, 1e-9);
    }
    EXPECT_EQ(fr.images[f].width, 64);
    EXPECT_EQ(fr.images[f].height, 48);
    ASSERT_GE(fr.encoded[f].size(), 4u);
    EXPECT_EQ(fr.encoded[f][0], 0xFF);  // JPEG
    EXPECT_EQ(fr.encoded[f][1], 0xD8);
  }
  // The decoded images are the JPEG files.
  EXPECT_EQ(decode_frame(fr.encoded[0].data(), fr.encoded[0].size(), "f0").bgr, fr.images[0].bgr);
  // Only the encoded files when asked.
  cam.keep_images = false;
  EXPECT_TRUE(frames(g, cam, 11, 40).images.empty());
  // Bad ranges are usage errors; an empty range gives no frame.
  EXPECT_THROW(render_grasp_frames(config(), g.spec, g.sig, 10, 5, cam, 1), UsageError);
  EXPECT_THROW(render_grasp_frames(config(), g.spec, g.sig, 0, g.sig.size() + 1, cam, 1), UsageError);
  EXPECT_EQ(render_grasp_frames(config(), g.spec, g.sig, 5, 5, cam, 1).size(), 0u);
}

TEST(Camera, DeterministicInEverythingAndTheSeed) {
  const Grasp g = grasp(1, 5);
  CameraOptions cam;
  cam.width = 96;
  const RenderedFrames a = frames(g, cam, 21, 60), b = frames(g, cam, 21, 60), c = frames(g, cam, 22, 60);
  EXPECT_EQ(a.encoded, b.encoded);
  EXPECT_EQ(a.reading, b.reading);
  EXPECT_NE(a.encoded, c.encoded);
  // A nominal camera varies nothing but the noise and the frame phase.
  cam.vary = false;
  const RenderedFrames n1 = frames(g, cam, 21, 60), n2 = frames(g, cam, 22, 60);
  EXPECT_EQ(n1.jpeg_quality, n2.jpeg_quality);
  double diff = 0;
  for (std::size_t i = 0; i < n1.images[0].bgr.size(); ++i)
    diff += std::abs(int(n1.images[0].bgr[i]) - int(n2.images[0].bgr[i]));
  EXPECT_LT(diff / double(n1.images[0].bgr.size()), 4.0);  // noise and JPEG only
}

// The frames follow the geometry: the visible gap between the fingertips at
// the pad's apex is the simulator's tip gap (nominal camera, 640 wide: 2.57
// px per mm), and it grows with the layers held (white towel: light cloth
// between the dark skin and pad).
TEST(Camera, TipGapInPixelsFollowsTheSimulatedGap) {
  CameraOptions cam;
  cam.vary = false;
  const double px_per_mm = 770.0 / 300.0;
  int prev = -1;
  for (int layers : {0, 1, 2, 3}) {
    Grasp g = grasp(layers, 40 + uint64_t(layers), "white_towel");
    for (uint64_t s = 100; g.sig.layers_held != layers; ++s) {  // a grasp that holds them all
      ASSERT_LT(s, 200u);
      g = grasp(layers, s, "white_towel");
    }
    const RenderedFrames fr = frames(g, cam, 3, 20);
    const double gap_mm = g.sig.geometry.gap_mm[fr.reading[0]];
    const int x = int(cam.sensor_x() + g.sig.geometry.pad_u_mm * px_per_mm);
    const int seen = visible_gap_px(fr.images[0], x, g.sig.geometry.skin_thickness_mm * px_per_mm);
    EXPECT_NEAR(seen, std::max(0.0, gap_mm) * px_per_mm, 2.5) << layers << " layers, gap " << gap_mm << " mm";
    EXPECT_GT(seen, prev) << layers << " layers";
    prev = seen;
  }
}

// A 3-layer grasp whose fold was swept past the skin holds two layers: the
// geometry says that layer is no longer between the pads, the label
// (layers_held) says 2, and the frames show a two-layer gap, not three.
TEST(Camera, SweptLayerIsNotBetweenThePads) {
  Grasp swept, full;
  bool have_swept = false, have_full = false;
  for (uint64_t s = 1; s < 400 && !(have_swept && have_full); ++s) {
    Grasp g = grasp(3, s, "white_towel");
    if (g.sig.layers_held == 2 && !have_swept) swept = g, have_swept = true;
    if (g.sig.layers_held == 3 && !have_full) full = g, have_full = true;
  }
  ASSERT_TRUE(have_swept && have_full);
  const EpisodeGeometry& geo = swept.sig.geometry;
  const std::size_t last = swept.sig.grasp_end - 1;
  double held_mm = 0, all_mm = 0;
  int out = 0;
  for (std::size_t l = 0; l < 3; ++l) {
    EXPECT_EQ(geo.between_pads(l, last), geo.fold_mm(l, last) <= sim::kSkinHalfWidthMm) << l;
    if (geo.between_pads(l, last)) held_mm += geo.layer_mm[l];
    else ++out;
  }
  for (double t : full.sig.geometry.layer_mm) all_mm += t;
  EXPECT_EQ(out, 1);
  EXPECT_TRUE(geo.between_pads(0, last));  // the layer on the skin is never swept
  EXPECT_EQ(swept.sig.layers_on_skin, 2);
  // The tips hold two layers apart, not three.
  const double g_swept = geo.gap_mm[last], g_full = full.sig.geometry.gap_mm[full.sig.grasp_end - 1];
  EXPECT_LT(g_swept, g_full);
  EXPECT_LT(g_swept, held_mm);
  EXPECT_LT(g_full, all_mm);
  CameraOptions cam;
  cam.vary = false;
  const double px_per_mm = 770.0 / 300.0;
  const RenderedFrames a = frames(swept, cam, 3, 20), b = frames(full, cam, 3, 20);
  const int xa = int(cam.sensor_x() + geo.pad_u_mm * px_per_mm);
  const int xb = int(cam.sensor_x() + full.sig.geometry.pad_u_mm * px_per_mm);
  const double skin = geo.skin_thickness_mm * px_per_mm;
  EXPECT_NEAR(visible_gap_px(a.images[0], xa, skin), g_swept * px_per_mm, 2.5);
  EXPECT_LT(visible_gap_px(a.images[0], xa, skin), visible_gap_px(b.images[0], xb, skin));
}

TEST(Camera, GeometryCoversEveryReadingAndTheStackBelow) {
  Grasp g = grasp(2, 9);
  const EpisodeGeometry& geo = g.sig.geometry;
  ASSERT_EQ(geo.gap_mm.size(), g.sig.size());
  ASSERT_EQ(geo.swept.size(), g.sig.size());
  ASSERT_EQ(geo.pull_mm.size(), g.sig.size());
  EXPECT_EQ(geo.layer_mm.size(), 2u);
  EXPECT_EQ(geo.below_mm.size(), 3u);  // stack_layers = 5
  EXPECT_FLOAT_EQ(geo.gap_mm.front(), 20.0f);  // open on the approach
  EXPECT_NEAR(geo.gap_mm[g.sig.grasp_begin], 0.5 * (geo.layer_mm[0] + geo.layer_mm[1]), 2.0);  // squeezed
  EXPECT_EQ(geo.pull_mm[g.sig.grasp_begin], 0.0f);
  EXPECT_NEAR(geo.pull_mm[g.sig.grasp_end - 1], g.spec.lift_mm_s * (g.spec.grasp_s - 0.1), 0.02);  // the lift
  EXPECT_GT(geo.gap_mm.back(), geo.gap_mm[g.sig.grasp_end - 1]);  // opening after the release
  // stack_layers leaves the skin's readings as they were.
  GraspSpec spec = g.spec;
  spec.stack_layers = 0;
  Rng r(9);
  EXPECT_EQ(simulate_grasp(config(), spec, r).readings, g.sig.readings);
  spec.stack_layers = 1;  // fewer than pinched
  Rng r2(9);
  EXPECT_THROW(simulate_grasp(config(), spec, r2), UsageError);
}

TEST(Camera, ClothAppearanceIsCheckedLikeTheOtherFields) {
  const auto dir = fs::temp_directory_path() / ("plies_test_camera_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const auto p = (dir / "cloths.json").string();
  struct Case {
    const char* entry;
    const char* field;
  };
  const Case cases[] = {
      {R"("colour_rgb": [10, 20])", "colour_rgb"},
      {R"("colour_rgb": [10, 20, 300])", "colour_rgb"},
      {R"("pattern_rgb": "red")", "pattern_rgb"},
      {R"("texture": "velvet")", "texture"},
      {R"("sheen": 2)", "sheen"},
      {R"("texture_contrast": -0.1)", "texture_contrast"},
  };
  for (const auto& c : cases) {
    { std::ofstream(p) << R"({"cloths": [{"name": "x", )" << c.entry << "}]}"; }
    try {
      load_sim_config(p);
      ADD_FAILURE() << "no error for " << c.entry;
    } catch (const Error& e) {
      const std::string m = e.what();
      EXPECT_NE(m.find(p), std::string::npos) << m;
      EXPECT_NE(m.find("'x'"), std::string::npos) << m;
      EXPECT_NE(m.find(c.field), std::string::npos) << m;
    }
  }
  {  // the physics of the shipped first cloth (required), the look of another
    nlohmann::json x = nlohmann::json::parse(builtin_cloths_json())["cloths"][0];
    x["name"] = "x";
    x["colour_rgb"] = {1, 2, 3};
    x["texture"] = "weave";
    x["sheen"] = 0.5;
    std::ofstream(p) << nlohmann::json{{"cloths", {x}}}.dump();
  }
  const SimConfig cfg = load_sim_config(p);
  EXPECT_EQ(cfg.cloths[0].texture, "weave");
  EXPECT_EQ(cfg.cloths[0].colour_rgb[2], 3.0);
  // Every shipped cloth has its look.
  for (const auto& c : config().cloths) EXPECT_NE(c.colour_rgb, (std::array<double, 3>{128, 128, 128})) << c.name;
  fs::remove_all(dir);
}

// One episode per class with 48 x 36 frames.
static SimOptions small_camera_run() {
  SimOptions o;
  o.episodes_per_class = 1;
  o.seed = 4;
  o.progress = false;
  o.camera = true;
  o.camera_options.width = 48;
  return o;
}

TEST(Camera, SimulatedDatasetStoresTheFramesAndRoundTrips) {
  SimOptions o = small_camera_run();
  const Dataset ds = simulate_dataset(config(), o);
  const Frames& fr = ds.frames;
  ASSERT_FALSE(fr.empty());
  EXPECT_EQ(fr.width, 48);
  EXPECT_EQ(fr.height, 36);
  EXPECT_EQ(fr.crop, 27);
  EXPECT_EQ(fr.episode_offsets.size(), ds.num_episodes() + 1);
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
    EXPECT_GT(fr.episode_frames(e), 30u);
    for (auto f = std::size_t(fr.episode_offsets[e]); f < std::size_t(fr.episode_offsets[e + 1]); ++f)
      ASSERT_GE(ds.reading_label(std::size_t(fr.reading[f]), e), 0) << "frame " << f << " outside the labelled grasp";
  }
  EXPECT_EQ(dataset_frame(ds, 3, "sim").width, 48);
  // Thread count does not change a frame.
  o.threads = 1;
  EXPECT_EQ(simulate_dataset(config(), o).frames.encoded, fr.encoded);
  // The HDF5 file keeps them byte for byte.
  const auto path = (fs::temp_directory_path() / ("plies_test_camera_" + std::to_string(::getpid()) + ".h5")).string();
  write_dataset(ds, path);
  const Dataset back = read_dataset(path);
  EXPECT_EQ(back.frames.encoded, fr.encoded);
  EXPECT_EQ(back.frames.byte_offsets, fr.byte_offsets);
  EXPECT_EQ(back.frames.episode_offsets, fr.episode_offsets);
  EXPECT_EQ(back.frames.reading, fr.reading);
  EXPECT_EQ(back.frames.timestamps, fr.timestamps);
  EXPECT_EQ(back.frames.fps, fr.fps);
  EXPECT_EQ(back.frames.sensor_x, fr.sensor_x);
  EXPECT_EQ(back.frames.crop, fr.crop);
  fs::remove(path);
}

// A stored sensor centre outside the frame, or a crop past 4 x its longer
// side, is refused when the data is read (it asked OpenCV for 144 GB of
// border); a truncated JPEG is refused on import (libjpeg decoded it grey
// with a warning on stderr).
TEST(Camera, DamagedGeometryAndTruncatedFramesAreRefused) {
  const Dataset good = simulate_dataset(config(), small_camera_run());
  const auto refused = [](const Dataset& ds) { return error_of([&] { ds.validate("cam.h5"); }); };
  EXPECT_EQ(refused(good), "no error");
  Dataset d = good;
  d.frames.sensor_x = -1e9;
  EXPECT_EQ(refused(d), "cam.h5: frames: sensor_x, sensor_y (-1e+09, 18) lie outside the 48 x 36 frame");
  d = good;
  d.frames.crop = 4 * 48 + 1;
  EXPECT_EQ(refused(d), "cam.h5: frames: crop 193 pixels, expected 0 (the whole frame) to 192 (4 x the frame's longer side)");
  d.frames.crop = 4 * 48;
  EXPECT_EQ(refused(d), "no error");

  const auto f0 = std::size_t(good.frames.byte_offsets[0]), f1 = std::size_t(good.frames.byte_offsets[1]);
  const std::vector<uint8_t> jpeg(good.frames.encoded.begin() + long(f0), good.frames.encoded.begin() + long(f1));
  ASSERT_EQ(jpeg[0], 0xFF);
  ASSERT_EQ(jpeg[1], 0xD8);
  const auto dir = fs::temp_directory_path() / ("plies_test_frames_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const auto write = [&](const std::string& name, std::size_t n) {
    std::ofstream(dir / name, std::ios::binary).write(reinterpret_cast<const char*>(jpeg.data()), std::streamsize(n));
    return (dir / name).string();
  };
  EXPECT_EQ(read_frame_file(write("whole.jpg", jpeg.size())).image.width, 48);
  const std::string cut = write("cut.jpg", jpeg.size() * 2 / 3);
  EXPECT_EQ(error_of([&] { read_frame_file(cut); }),
            cut + ": truncated JPEG (no end-of-image marker); copy the frame again");
  fs::remove_all(dir);
}
