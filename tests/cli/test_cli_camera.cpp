// End-to-end: the simulated webcam and camera frames through the real
// binary. `plies simulate --camera` writes /frames that h5py reads without
// plies; `plies plot frames` draws a contact sheet; `plies import csv
// --frames` takes a folder of real frames per episode and refuses bad ones
// with one line naming the file, and no output.
#include <gtest/gtest.h>

#include <fstream>
#include <utility>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include <nlohmann/json.hpp>

#include "datasets/frames.hpp"
#include "src/hdf5_store.hpp"
#include "tests/cli/cli_test_util.hpp"

namespace fs = std::filesystem;
using plies::test::count_lines;
using plies::test::fresh_dir;
using plies::test::plies_bin;
using plies::test::run;

namespace {

std::string simulate_camera(const fs::path& out, int seed, const std::string& extra = "") {
  return plies_bin() + " simulate --camera --camera-width 64 --episodes-per-class 1 --seed " + std::to_string(seed) +
         " -q " + extra + " -o " + out.string();
}

// A colour test frame of w x h, its brightness by `k`.
plies::Image test_frame(int w, int h, int k) {
  plies::Image im;
  im.width = w;
  im.height = h;
  im.bgr.resize(std::size_t(w) * std::size_t(h) * 3);
  for (std::size_t i = 0; i < im.bgr.size(); ++i) im.bgr[i] = uint8_t((i * 7 + std::size_t(k) * 40) % 251);
  return im;
}

void write_bytes(const fs::path& p, const std::vector<uint8_t>& b) {
  std::ofstream(p, std::ios::binary).write(reinterpret_cast<const char*>(b.data()), std::streamsize(b.size()));
}

// PNG's chunk CRC (ISO 3309, as zlib's crc32), to forge a header that libpng accepts.
uint32_t crc32_of(const uint8_t* p, std::size_t n) {
  uint32_t c = 0xffffffffu;
  for (std::size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xedb88320u & (0u - (c & 1u)));
  }
  return ~c;
}

// Two CSV episodes (10 readings at 100 Hz each) with labels, and a frames
// folder per episode: frames at 0.00, 0.03, 0.06 s (64 x 48, PNG and JPEG).
struct ImportFixture {
  fs::path dir, data, frames, labels;
  explicit ImportFixture(const std::string& name) : dir(fresh_dir(name)) {
    data = dir / "csv";
    frames = dir / "frames";
    fs::create_directories(data);
    for (const char* ep : {"ep0", "ep1"}) {
      std::ofstream f(data / (std::string(ep) + ".csv"));
      f << "a,b\n";
      for (int i = 0; i < 10; ++i) f << i << "," << 2 * i << "\n";
      fs::create_directories(frames / ep);
      for (int k = 0; k < 3; ++k) {
        const auto name = "0.0" + std::to_string(3 * k);
        if (k == 1) write_bytes(frames / ep / (name + ".jpg"), plies::encode_frame(test_frame(64, 48, k), 90));
        else plies::write_png(test_frame(64, 48, k), (frames / ep / (name + ".png")).string());
      }
    }
    labels = dir / "labels.csv";
    std::ofstream(labels) << "file,label\nep0.csv,0\nep1.csv,1\n";
  }
  std::string import(const fs::path& out, const std::string& extra = "") const {
    return plies_bin() + " import csv " + data.string() + " --labels " + labels.string() +
           " --label-column label --rate 100 --frames " + frames.string() + " " + extra + " -o " + out.string();
  }
};

}  // namespace

TEST(CliCamera, SimulateStoresFramesThatH5pyReads) {
  const auto dir = fresh_dir("camera_h5py");
  const auto out = dir / "cam.h5";
  const auto r = run(simulate_camera(out, 2));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("relabelled "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("camera: "), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("64 x 48"), std::string::npos) << r.output;
  const plies::Dataset ds = plies::read_dataset(out.string());
  ASSERT_FALSE(ds.frames.empty());
  EXPECT_NE(ds.source.find("--camera --camera-width 64"), std::string::npos) << ds.source;
  // plies info names the frames, as text and as JSON.
  const auto info = run(plies_bin() + " info " + out.string());
  ASSERT_EQ(info.exit_code, 0) << info.output;
  const std::string want = "camera     " + std::to_string(ds.frames.size()) + " frames in ";
  EXPECT_NE(info.output.find(want), std::string::npos) << info.output;
  EXPECT_NE(info.output.find("64 x 48 at 53.3333 fps, crop 36 around (32, 24)"), std::string::npos) << info.output;
  const auto js = run(plies_bin() + " info --json " + out.string());
  ASSERT_EQ(js.exit_code, 0) << js.output;
  const auto j = nlohmann::json::parse(js.output);
  EXPECT_EQ(j["frames"]["count"], ds.frames.size());
  EXPECT_EQ(j["frames"]["width"], 64);
  EXPECT_EQ(j["frames"]["crop"], 36);
  EXPECT_EQ(j["frames"]["encoded_bytes"], ds.frames.encoded.size());
  const auto script = dir / "check.py";
  // The schema of docs/dataset-format.md, "/frames", read without plies. The
  // frames' own sizes come from each JPEG's SOF header.
  std::ofstream(script) << R"PY(
import sys, h5py, numpy as np
f = h5py.File(sys.argv[1], "r")
g = f["frames"]
enc, bo, eo = g["encoded"][:], g["byte_offsets"][:], g["episode_offsets"][:]
rd, ts = g["reading"][:], g["timestamps"][:]
assert enc.dtype == np.uint8 and enc.ndim == 1
assert bo.dtype == np.int64 and eo.dtype == np.int64 and rd.dtype == np.int64 and ts.dtype == np.float64
F = len(rd)
assert bo.shape == (F + 1,) and bo[0] == 0 and bo[-1] == len(enc) and np.all(np.diff(bo) > 0)
off = f["episode_offsets"][:]
assert eo.shape == (len(off),) and eo[0] == 0 and eo[-1] == F and np.all(np.diff(eo) >= 0)
assert int(g.attrs["width"]) == 64 and int(g.attrs["height"]) == 48 and int(g.attrs["crop"]) == 36
assert abs(float(g.attrs["fps"]) - 400 / 7.5) < 1e-9
assert float(g.attrs["sensor_x"]) == 32 and float(g.attrs["sensor_y"]) == 24
rl = f["reading_labels"][:]
for e in range(len(off) - 1):
    r = rd[eo[e]:eo[e + 1]]
    assert np.all((r >= off[e]) & (r < off[e + 1])), "a frame outside its episode"
    assert np.all(rl[r] >= 0), "a frame outside the labelled grasp"
def sof(b):
    i = 2
    while i < len(b):
        assert b[i] == 0xFF
        m, n = b[i + 1], int(b[i + 2]) << 8 | b[i + 3]
        if m in (0xC0, 0xC1, 0xC2):
            return int(b[i + 5]) << 8 | b[i + 6], int(b[i + 7]) << 8 | b[i + 8]
        i += 2 + n
for k in range(F):
    b = enc[bo[k]:bo[k + 1]].tobytes()
    assert b[:2] == b"\xff\xd8" and b[-2:] == b"\xff\xd9", "frame %d is not a JPEG file" % k
    assert sof(b) == (48, 64), sof(b)
try:
    import cv2
    im = cv2.imdecode(np.frombuffer(enc[bo[0]:bo[1]], np.uint8), cv2.IMREAD_COLOR)
    assert im.shape == (48, 64, 3)
except ImportError:
    pass
print("h5py frames ok", F)
)PY";
  const auto p = run("/usr/bin/python3 " + script.string() + " " + out.string());
  EXPECT_EQ(p.exit_code, 0) << p.output;
  EXPECT_NE(p.output.find("h5py frames ok"), std::string::npos) << p.output;
}

TEST(CliCamera, CameraOptionsAreChecked) {
  const auto dir = fresh_dir("camera_opts");
  const auto out = dir / "never.h5";
  for (const std::string args : {"--camera-width 64", "--camera-fixed", "--camera --camera-width 8",
                                 "--camera --camera-fps 1000", "--camera --camera-fps nan"}) {
    const auto r = run(plies_bin() + " simulate --episodes-per-class 1 -q " + args + " -o " + out.string());
    EXPECT_EQ(r.exit_code, 2) << args << ": " << r.output;
    EXPECT_EQ(count_lines(r.output), 1) << args << ": " << r.output;
    EXPECT_TRUE(r.output.find("--camera") != std::string::npos) << args << ": " << r.output;
  }
  EXPECT_FALSE(fs::exists(out));
}

TEST(CliCamera, PlotFramesWritesAContactSheet) {
  const auto dir = fresh_dir("camera_plot");
  ASSERT_EQ(run(simulate_camera(dir / "a.h5", 3)).exit_code, 0);
  ASSERT_EQ(run(simulate_camera(dir / "b.h5", 4, "--cloth white_towel")).exit_code, 0);
  auto r = run(plies_bin() + " plot frames " + (dir / "a.h5").string() + " -o " + dir.string() + " --cell 64 --name one.png");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  r = run(plies_bin() + " plot frames " + (dir / "a.h5").string() + " " + (dir / "b.h5").string() + " -o " +
          dir.string() + " --cell 64 --per-class 1");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const plies::Image one = plies::read_image_file((dir / "one.png").string());
  const plies::Image two = plies::read_image_file((dir / "contact_sheet.png").string());
  // Rows: the classes (4 here: 0..3 layers, some perhaps relabelled away);
  // one.png has 2 episodes per class, contact_sheet.png 1 of each of 2 files.
  EXPECT_GT(one.height, 4 * 64);
  EXPECT_EQ(one.width, two.width);
  EXPECT_EQ(one.height, two.height);
  // Without frames: an error naming the file, and no sheet.
  const auto plain = dir / "plain.h5";
  ASSERT_EQ(run(plies_bin() + " simulate --episodes-per-class 1 -q -o " + plain.string()).exit_code, 0);
  r = run(plies_bin() + " plot frames " + plain.string() + " -o " + dir.string() + " --name none.png");
  EXPECT_EQ(r.exit_code, 1) << r.output;
  EXPECT_EQ(count_lines(r.output), 1) << r.output;
  EXPECT_NE(r.output.find(plain.string() + ": no camera frames"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(dir / "none.png"));
  r = run(plies_bin() + " plot frames " + plain.string() + " -o " + dir.string() + " --at 2");
  EXPECT_EQ(r.exit_code, 2) << r.output;
}

TEST(CliCamera, ImportCsvTakesAFolderOfFramesPerEpisode) {
  const ImportFixture fx("camera_import");
  const auto out = fx.dir / "imported.h5";
  const auto r = run(fx.import(out, "--sensor-x 30 --sensor-y 20 --crop 40"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("frames: 6 of 64 x 48"), std::string::npos) << r.output;
  const plies::Dataset ds = plies::read_dataset(out.string());
  const plies::Frames& f = ds.frames;
  ASSERT_EQ(f.size(), 6u);
  EXPECT_EQ(f.episode_offsets, (std::vector<int64_t>{0, 3, 6}));
  // Frame times from the names; each tied to the last reading at or before (100 Hz).
  EXPECT_EQ(f.timestamps, (std::vector<double>{0.0, 0.03, 0.06, 0.0, 0.03, 0.06}));
  EXPECT_EQ(f.reading, (std::vector<int64_t>{0, 3, 6, 10, 13, 16}));
  EXPECT_NEAR(f.fps, 1 / 0.03, 1e-6);
  EXPECT_EQ(f.sensor_x, 30.0);
  EXPECT_EQ(f.sensor_y, 20.0);
  EXPECT_EQ(f.crop, 40);
  // The files are stored as they came (the JPEG's bytes, not a re-encoding).
  std::ifstream jf(fx.frames / "ep1" / "0.03.jpg", std::ios::binary);
  const std::vector<uint8_t> jpeg{std::istreambuf_iterator<char>(jf), std::istreambuf_iterator<char>()};
  EXPECT_EQ(std::vector<uint8_t>(f.encoded.begin() + f.byte_offsets[4], f.encoded.begin() + f.byte_offsets[5]), jpeg);
  // With --frames-fps the names only order the frames.
  const auto out2 = fx.dir / "by_fps.h5";
  ASSERT_EQ(run(fx.import(out2, "--frames-fps 50 --frames-start 0.01")).exit_code, 0);
  EXPECT_EQ(plies::read_dataset(out2.string()).frames.reading, (std::vector<int64_t>{1, 3, 5, 11, 13, 15}));
}

TEST(CliCamera, ImportRefusesBadFramesWithOneLineAndNoOutput) {
  struct Case {
    // A constructor, not an aggregate: most cases leave code and extra out.
    Case(std::string w, std::string n, void (*s)(const ImportFixture&), int c = 1, std::string e = {})
        : what(std::move(w)), needle(std::move(n)), spoil(s), code(c), extra(std::move(e)) {}
    std::string what, needle;
    void (*spoil)(const ImportFixture&);
    int code;
    std::string extra;
  };
  const std::vector<Case> cases = {
      {"wrong size", "0.03.jpg: 32 x 24, expected 64 x 48 like",
       [](const ImportFixture& f) {
         fs::remove(f.frames / "ep1" / "0.03.jpg");
         write_bytes(f.frames / "ep1" / "0.03.jpg", plies::encode_frame(test_frame(32, 24, 1), 90));
       }},
      {"grey", "0.06.png: 1 channel (grey), expected a 3-channel colour frame",
       [](const ImportFixture& f) { cv::imwrite((f.frames / "ep0" / "0.06.png").string(), cv::Mat(48, 64, CV_8U, cv::Scalar(90))); }},
      {"alpha", "0.00.png: 4 channels (with alpha), expected a 3-channel colour frame",
       [](const ImportFixture& f) {
         cv::imwrite((f.frames / "ep1" / "0.00.png").string(), cv::Mat(48, 64, CV_8UC4, cv::Scalar(1, 2, 3, 4)));
       }},
      {"16 bit", "0.00.png: 16-bit samples, expected an 8-bit colour frame",
       [](const ImportFixture& f) {
         cv::imwrite((f.frames / "ep0" / "0.00.png").string(), cv::Mat(48, 64, CV_16UC3, cv::Scalar(1, 2, 3)));
       }},
      {"corrupt", "0.03.jpg: not a PNG or JPEG image",
       [](const ImportFixture& f) { std::ofstream(f.frames / "ep0" / "0.03.jpg") << "not really a jpeg"; }},
      {"missing folder", "ep1: no frames folder for episode 'ep1.csv'",
       [](const ImportFixture& f) { fs::remove_all(f.frames / "ep1"); }},
      {"empty folder", "ep1: no PNG or JPEG frames for episode 'ep1.csv'",
       [](const ImportFixture& f) {
         fs::remove_all(f.frames / "ep1");
         fs::create_directories(f.frames / "ep1");
       }},
      {"after the readings", "0.5.png: time 0.5 s is outside the episode's readings (0 .. 0.09 s at 100 Hz)",
       [](const ImportFixture& f) { plies::write_png(test_frame(64, 48, 0), (f.frames / "ep0" / "0.5.png").string()); }},
      {"before the readings (a sign, not a prefix)", "-0.01.png: time -0.01 s is outside the episode's readings",
       [](const ImportFixture& f) { plies::write_png(test_frame(64, 48, 0), (f.frames / "ep0" / "-0.01.png").string()); }},
      {"no number", "cover.png: no number in the file name",
       [](const ImportFixture& f) { plies::write_png(test_frame(64, 48, 0), (f.frames / "ep0" / "cover.png").string()); }},
      // libpng's reason in plies' one line (under OpenCV, libpng printed a line of its own).
      {"truncated PNG", "0.06.png: damaged PNG (",
       [](const ImportFixture& f) {
         std::vector<uint8_t> png = plies::encode_frame(test_frame(64, 48, 2), 0);
         png.resize(png.size() / 2);
         write_bytes(f.frames / "ep1" / "0.06.png", png);
       }},
      {"a PNG with one byte changed", "0.06.png: damaged PNG (",
       [](const ImportFixture& f) {
         std::vector<uint8_t> png = plies::encode_frame(test_frame(64, 48, 2), 0);
         png[png.size() / 2] ^= 0x5a;  // inside the image data
         write_bytes(f.frames / "ep0" / "0.06.png", png);
       }},
      {"a PNG header claiming 100000 x 100000 pixels", "100000 x 100000 pixels, more than a camera frame can be",
       [](const ImportFixture& f) {
         std::vector<uint8_t> png = plies::encode_frame(test_frame(64, 48, 2), 0);
         for (int at : {16, 20}) {  // IHDR's width and height, big-endian, then its CRC again
           const uint32_t v = 100000;
           for (int i = 0; i < 4; ++i) png[std::size_t(at + i)] = uint8_t(v >> (24 - 8 * i));
         }
         const uint32_t crc = crc32_of(png.data() + 12, 17);  // "IHDR" and its 13 bytes
         for (int i = 0; i < 4; ++i) png[std::size_t(29 + i)] = uint8_t(crc >> (24 - 8 * i));
         write_bytes(f.frames / "ep0" / "0.06.png", png);
       }},
      {"not an image file", "notes.txt: not a frame (frames are .png, .jpg or .jpeg files)",
       [](const ImportFixture& f) { std::ofstream(f.frames / "ep0" / "notes.txt") << "x"; }},
      {"two at one time", "0.030.png: the same number as",
       [](const ImportFixture& f) { plies::write_png(test_frame(64, 48, 0), (f.frames / "ep1" / "0.030.png").string()); }},
      {"sensor outside", "--sensor-x/--sensor-y", [](const ImportFixture&) {}, 2, "--sensor-x 500"},
  };
  for (const auto& c : cases) {
    const ImportFixture fx("camera_bad");
    c.spoil(fx);
    const auto out = fx.dir / "never.h5";
    const auto r = run(fx.import(out, c.extra));
    EXPECT_EQ(r.exit_code, c.code) << c.what << ": " << r.output;
    EXPECT_EQ(count_lines(r.output), 1) << c.what << ": " << r.output;
    EXPECT_NE(r.output.find(c.needle), std::string::npos) << c.what << ": " << r.output;
    EXPECT_FALSE(fs::exists(out)) << c.what;
  }
  // Frame options without --frames are usage errors.
  const ImportFixture fx("camera_bad_opts");
  const auto r = run(plies_bin() + " import csv " + fx.data.string() + " --labels " + fx.labels.string() +
                     " --label-column label --frames-fps 30 -o " + (fx.dir / "x.h5").string());
  EXPECT_EQ(r.exit_code, 2) << r.output;
  EXPECT_EQ(count_lines(r.output), 1) << r.output;
}
