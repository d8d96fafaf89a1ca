// The simulated webcam (datasets/camera.hpp): a side view of the fingertips
// and the stack's edge, drawn from the simulator's geometry with OpenCV.
//
// Scene (docs/simulator.md, "The camera"). World: u along the finger (mm,
// +u distal, towards the stack), z up from the table. The gripper frame is
// the same u with z from the lower finger's skin surface; the gripper sits
// at world height Zs = (stack below) - press + approach height + finger
// body, and rises by the lift (EpisodeGeometry::pull_mm). Drawn back to front:
// wall and table (once per episode, lit), the layers below the lower finger
// (pressed where the finger rests on them), the lower finger with its skin,
// the pinched layers (between the skin and the upper pad, compressed to the
// tip gap; a swept fold past the skin's edge lies ahead of the tips), the
// upper finger, the gripper's palm. Then, per frame: defocus and motion
// blur, sensor noise, JPEG.
//
// Pixels: "edge" coordinates (pixel i spans [i, i + 1)); OpenCV's drawing
// takes pixel centres, hence the half-pixel shifts in to_cv().
#include "datasets/camera.hpp"

#include <algorithm>
#include <array>
#include <cmath>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "datasets/sim_physics.hpp"
#include "src/error.hpp"

namespace plies {

void check_camera_options(const CameraOptions& cam, double rate_hz) {
  if (cam.width < 32 || cam.width > 2560)
    throw UsageError("--camera-width must be 32..2560 pixels, got " + std::to_string(cam.width));
  if (!(cam.fps >= 0) || !std::isfinite(cam.fps) || cam.fps > rate_hz)
    throw UsageError("--camera-fps must be 0 (rate / 7.5) or a frame rate up to the reading rate (" +
                     std::to_string(rate_hz) + " Hz)");
}

namespace {

constexpr double kPi = 3.14159265358979323846;

// ---- camera (at 640 px wide; everything in pixels scales with the width) ----
constexpr double kFocalPx = 770.0;  // a 45 deg horizontal field of view: a C270-class 640 x 480 webcam
constexpr double kDistanceMm = 300.0;
constexpr double kAimZMm = 18.0;    // the camera aims at the nominal skin surface, 18 mm above the table

// ---- gripper (mm, gripper frame) ---------------------------------------------
constexpr double kLowerBodyMm = 6.0;     // skin surface to the lower finger's underside
constexpr double kLowerRoundU = 8.0;     // the lower finger's flat top ends here (the skin spans +-8 mm) ...
constexpr double kLowerTipU = 11.0;      // ... and its half-round distal end here (radius 3 mm)
constexpr double kPcbMm = 0.8;           // the ReSkin board under the skin
constexpr double kPadHalfMm = sim::kSkinHalfWidthMm;  // the upper pad spans its apex +- 8 mm
constexpr double kPadDepthMm = 4.0;      // how far the pad bulges below the upper finger's body
constexpr double kUpperBodyMm = 7.0;
constexpr double kFingerRootU = -70.0;   // the fingers run back to the palm
constexpr double kPalmU0 = -112.0;
constexpr double kPressMm = 0.5;         // the lower finger rests this far into the stack below at zero approach height
constexpr double kDrapeMm = 18.0;        // beyond the lower tip the pinched layers fall to the stack over this length
constexpr double kFarU = 320.0;          // the stack runs out of the frame

double smooth01(double x) {
  x = std::clamp(x, 0.0, 1.0);
  return x * x * (3 - 2 * x);
}

// Per-episode nuisances of the webcam (CameraOptions::vary).
struct Look {
  double gain = 1.0;                      // exposure
  std::array<double, 3> wb{1, 1, 1};      // white balance gains, BGR
  double light = 0.0;                     // key light from the left (-1) .. right (+1)
  double grad_x = 0.0, grad_y = 0.08;     // illumination fall-off across the frame
  double vignette = 0.2;
  double dx = 0, dy = 0, rot = 0, dist = 0;  // pose jitter: px at 640, rad, mm
  double defocus = 0.8, motion = 0.0, motion_angle = 0.0;  // px at 640
  double noise_sd = 2.0;                  // 8-bit levels
  int jpeg_quality = 80;
};

Look draw_look(bool vary, Rng& r) {
  Look k;
  if (!vary) return k;
  k.gain = std::exp(r.normal(0.0, 0.2));
  const double temp = r.normal(0.0, 0.07), tint = r.normal(0.0, 0.03);
  k.wb = {1.0 + temp, 1.0 + tint, 1.0 - temp};
  k.light = r.uniform(-1.0, 1.0);
  k.grad_x = 0.25 * k.light + r.normal(0.0, 0.05);
  k.grad_y = r.normal(0.1, 0.08);
  k.vignette = r.uniform(0.05, 0.35);
  k.dx = r.normal(0.0, 6.0);
  k.dy = r.normal(0.0, 6.0);
  k.rot = r.normal(0.0, 1.2) * kPi / 180.0;
  k.dist = std::clamp(r.normal(0.0, 12.0), -30.0, 30.0);
  k.defocus = r.uniform(0.5, 1.3);
  k.motion = std::min(3.0, std::abs(r.normal(0.0, 1.0)));
  k.motion_angle = r.uniform(0.0, kPi);
  k.noise_sd = r.uniform(1.0, 3.5);
  k.jpeg_quality = 60 + int(r.below(31));
  return k;
}

// World (u, z) <-> image (edge coordinates) at the internal resolution.
struct View {
  double k = 1, cx = 0, cy = 0, c = 1, s = 0;
  cv::Point2d px(double u, double zw) const {
    const double dz = zw - kAimZMm;
    return {cx + k * (c * u + s * dz), cy - k * (-s * u + c * dz)};
  }
  void world(double x, double y, double& u, double& zw) const {
    const double a = (x - cx) / k, b = -(y - cy) / k;  // = R (u, dz)
    u = c * a - s * b;
    zw = kAimZMm + s * a + c * b;
  }
};

// Scratch and per-episode state of one render call.
struct Canvas {
  int W = 0, H = 0;                   // internal resolution
  cv::Mat mask;                       // CV_8U scratch
  cv::Mat illum;                      // CV_32F [H, W]: exposure x fall-off x vignette
  std::array<double, 3> wb{1, 1, 1};  // white balance, BGR
};

using Poly = std::vector<cv::Point2d>;

// Fills `poly` (image edge coordinates) into `img` with per-pixel colours
// from `shade(x, y, bgr)` (0..255 before lighting), lit by the canvas's
// illumination map; edges antialiased through OpenCV's LINE_AA coverage.
template <class Shader>
void fill(cv::Mat& img, const Poly& poly, Canvas& cv_, Shader&& shade) {
  if (poly.size() < 3) return;
  double x0 = 1e30, y0 = 1e30, x1 = -1e30, y1 = -1e30;
  for (const auto& p : poly) {
    if (!std::isfinite(p.x) || !std::isfinite(p.y)) return;
    x0 = std::min(x0, p.x), x1 = std::max(x1, p.x), y0 = std::min(y0, p.y), y1 = std::max(y1, p.y);
  }
  const int bx0 = std::max(0, int(std::floor(x0)) - 2), by0 = std::max(0, int(std::floor(y0)) - 2);
  const int bx1 = std::min(img.cols, int(std::ceil(x1)) + 2), by1 = std::min(img.rows, int(std::ceil(y1)) + 2);
  if (bx1 <= bx0 || by1 <= by0) return;
  const int bw = bx1 - bx0, bh = by1 - by0;
  if (cv_.mask.rows < bh || cv_.mask.cols < bw) cv_.mask.create(std::max(bh, cv_.mask.rows), std::max(bw, cv_.mask.cols), CV_8U);
  cv::Mat m = cv_.mask(cv::Rect(0, 0, bw, bh));
  m.setTo(0);
  constexpr int kShift = 4;  // 1/16 pixel vertices
  std::vector<cv::Point> pts;
  pts.reserve(poly.size());
  for (const auto& p : poly)
    pts.emplace_back(int(std::lround((p.x - 0.5 - bx0) * (1 << kShift))), int(std::lround((p.y - 0.5 - by0) * (1 << kShift))));
  const cv::Point* pp = pts.data();
  const int np = int(pts.size());
  cv::fillPoly(m, &pp, &np, 1, cv::Scalar(255), cv::LINE_AA, kShift);
  float c[3];
  for (int y = 0; y < bh; ++y) {
    const uint8_t* mr = m.ptr<uint8_t>(y);
    uint8_t* row = img.ptr<uint8_t>(by0 + y);
    const float* il = cv_.illum.ptr<float>(by0 + y);
    for (int x = 0; x < bw; ++x) {
      const int a = mr[x];
      if (!a) continue;
      const int X = bx0 + x;
      shade(X, by0 + y, c);
      const float w = float(a) * (1.0f / 255.0f), li = il[X];
      uint8_t* d = row + 3 * X;
      for (int ch = 0; ch < 3; ++ch) {
        const float v = std::min(255.0f, c[ch] * float(cv_.wb[std::size_t(ch)]) * li);
        d[ch] = uint8_t(float(d[ch]) + (v - float(d[ch])) * w + 0.5f);
      }
    }
  }
}

// A cloth's texture, [rows, cols] float BGR albedo (0..255), one per episode
// (its noise is the episode's): terry pile, a weave, or a print on a weave.
struct Tile {
  cv::Mat bgr;  // CV_32FC3
  float at(int x, int y, int ch) const {
    const int xx = ((x % bgr.cols) + bgr.cols) % bgr.cols, yy = ((y % bgr.rows) + bgr.rows) % bgr.rows;
    return bgr.ptr<float>(yy)[3 * xx + ch];
  }
};

// White noise (a sum of four uniforms: near Gaussian, cheap), blurred to a
// correlation length of sigma_px with wrap-around, then standardised.
cv::Mat noise_field(int rows, int cols, double sigma_px, Rng& r) {
  cv::Mat n(rows, cols, CV_32F);
  uint64_t s = r.next() | 1;
  for (int y = 0; y < rows; ++y) {
    float* p = n.ptr<float>(y);
    for (int x = 0; x < cols; ++x) {
      s ^= s << 13, s ^= s >> 7, s ^= s << 17;  // xorshift64: four 16-bit uniforms
      p[x] = float(int(s & 0xFFFF) + int((s >> 16) & 0xFFFF) + int((s >> 32) & 0xFFFF) + int(s >> 48)) - 131070.0f;
    }
  }
  if (sigma_px > 0.3) {
    const int pad = int(std::ceil(3 * sigma_px)) + 1;
    cv::Mat big;
    cv::copyMakeBorder(n, big, pad, pad, pad, pad, cv::BORDER_WRAP);
    cv::GaussianBlur(big, big, cv::Size(0, 0), sigma_px);
    n = big(cv::Rect(pad, pad, cols, rows)).clone();
  }
  cv::Scalar mean, sd;
  cv::meanStdDev(n, mean, sd);
  n = (n - mean[0]) / std::max(1e-6, sd[0]);
  return n;
}

Tile make_tile(const Cloth& cl, double px_per_mm, int cols, Rng& r) {
  const int rows = 160;
  const double lam = std::max(0.6, cl.texture_wavelength_mm * px_per_mm);  // px
  cv::Mat fine = noise_field(rows, cols, 0.5 * lam, r), coarse = noise_field(rows, cols, 2.5 * lam, r);
  Tile t;
  t.bgr.create(rows, cols, CV_32FC3);
  const double P = std::max(2.0, cl.pattern_period_mm * px_per_mm);
  for (int y = 0; y < rows; ++y)
    for (int x = 0; x < cols; ++x) {
      const double f = fine.at<float>(y, x), g = coarse.at<float>(y, x);
      double v = 1.0, mix = 0.0;
      if (cl.texture == "terry") {
        v = 1.0 + cl.texture_contrast * (0.55 * f + 0.3 * g);
      } else {
        const double weave = std::sin(2 * kPi * x / lam) * std::sin(2 * kPi * y / lam);
        v = 1.0 + cl.texture_contrast * (0.5 * weave + 0.45 * f + 0.2 * g);
        if (cl.texture == "print") {
          // A printed motif: diagonal bands broken into blotches, as a floral
          // or check print looks on a cloth's cut side at this scale.
          const double band = std::sin(2 * kPi * (x + 0.6 * y) / P) + 0.6 * std::sin(2 * kPi * (x - 1.3 * y) / (1.7 * P));
          mix = smooth01((band + 0.35 * g - 0.2) * 1.6);
        }
      }
      v = std::clamp(v, 0.25, 1.8);
      float* p = t.bgr.ptr<float>(y) + 3 * x;
      for (int ch = 0; ch < 3; ++ch) {
        const double base = cl.colour_rgb[std::size_t(2 - ch)] * (1 - mix) + cl.pattern_rgb[std::size_t(2 - ch)] * mix;
        p[ch] = float(base * v);
      }
    }
  return t;
}

// The geometry of one frame, from the grasp's geometry at reading i.
struct Scene {
  const EpisodeGeometry* g = nullptr;
  double gap = 0, pull = 0, Zs = 0, Hb = 0;  // gap (mm), lift, skin surface (world z), stack below (uncompressed top)
  std::vector<double> fold;                  // [L] pinched folds now
  // The lower finger's top and underside (gripper frame) along u; nan beyond its tip.
  static double lower_top(double u) {
    if (u <= kLowerRoundU) return 0.0;
    if (u > kLowerTipU) return std::nan("");
    const double r = 0.5 * kLowerBodyMm, d = u - kLowerRoundU;
    return -r + std::sqrt(std::max(0.0, r * r - d * d));
  }
  static double lower_bottom(double u) {
    if (u <= kLowerRoundU) return -kLowerBodyMm;
    if (u > kLowerTipU) return std::nan("");
    const double r = 0.5 * kLowerBodyMm, d = u - kLowerRoundU;
    return -r - std::sqrt(std::max(0.0, r * r - d * d));
  }
  // The upper pad's underside (gripper frame); +inf beyond its distal end.
  double pad(double u) const {
    const double d = u - g->pad_u_mm;
    if (d > kPadHalfMm) return 1e9;
    const double prof = d * d / (2 * sim::kTipRadiusYMm) + g->pad_tilt * d;
    return gap + (d < 0 ? std::min(kPadDepthMm, prof) : prof);
  }
  // What the pinched layers rest on (gripper frame): the skin, the lower
  // tip's rounded end, then the drape down to the stack below.
  double base(double u) const {
    if (u <= kLowerRoundU) return 0.0;
    if (u < kLowerTipU) return lower_top(u);
    const double rest = Hb - Zs;  // the stack below's top, seen from the gripper
    return -0.5 * kLowerBodyMm + (rest + 0.5 * kLowerBodyMm) * smooth01((u - kLowerTipU) / kDrapeMm);
  }
};

// Layer thicknesses where `n` layers of uncompressed total H share `avail`
// mm: the hyperbolic textile law solved for a common pressure, t_l = tmin +
// (t0_l - tmin) r (docs/simulator.md), so that the layers fill the gap.
double compress_ratio(double avail, double H, int n, double tmin) {
  if (avail >= H) return 1.0;
  if (avail > n * tmin) return (avail - n * tmin) / std::max(1e-9, H - n * tmin);
  return -std::max(0.02, avail) / (n * tmin);  // below the packed thickness: scale tmin (negative flag)
}
double compressed(double t0, double r, double tmin) { return r >= 0 ? tmin + (t0 - tmin) * r : tmin * -r; }

// Bottom/top (gripper frame) of each pinched layer at u; absent layers
// (fold > u) get an empty span at the stack's top.
void pinched_column(const Scene& sc, double u, double* bot, double* top) {
  const auto& g = *sc.g;
  const std::size_t L = g.layer_mm.size();
  double H = 0;
  int n = 0;
  for (std::size_t l = 0; l < L; ++l)
    if (sc.fold[l] <= u) H += g.layer_mm[l], ++n;
  const double b = sc.base(u);
  const double r = n ? compress_ratio(sc.pad(u) - b, H, n, g.min_layer_mm) : 1.0;
  double z = b;
  for (std::size_t l = 0; l < L; ++l) {
    bot[l] = z;
    if (sc.fold[l] <= u) z += compressed(g.layer_mm[l], r, g.min_layer_mm);
    top[l] = z;
  }
}

// Bottom/top (world) of each layer below the lower finger at u (top layer first).
void below_column(const Scene& sc, double u, double* bot, double* top) {
  const auto& g = *sc.g;
  const std::size_t M = g.below_mm.size();
  double H = 0;
  int n = 0;
  for (std::size_t m = 0; m < M; ++m)
    if (g.below_fold_mm[m] <= u) H += g.below_mm[m], ++n;
  const double lb = Scene::lower_bottom(u);
  const double ceil = u >= kFingerRootU && std::isfinite(lb) ? sc.Zs + lb : 1e9;
  const double r = n ? compress_ratio(ceil, H, n, g.min_layer_mm) : 1.0;
  double z = 0;
  for (std::size_t m = M; m-- > 0;) {
    bot[m] = z;
    if (g.below_fold_mm[m] <= u) z += compressed(g.below_mm[m], r, g.min_layer_mm);
    top[m] = z;
  }
}

// Samples along u: fine where the layers bend, coarse where they lie flat.
std::vector<double> u_samples(double from) {
  std::vector<double> us;
  for (double u = from; u < kLowerTipU + kDrapeMm + 6; u += 0.25) us.push_back(u);
  for (double u = kLowerTipU + kDrapeMm + 6; u < kFarU; u += 4.0) us.push_back(u);
  us.push_back(kFarU);
  return us;
}

// One layer's outline (mm): a band from its fold to the far end, rounded
// at the fold (a half circle of the band's thickness there). `col(u, bot,
// top)` gives the band at u.
template <class Column>
std::vector<std::array<double, 2>> band_outline(double fold, const std::vector<double>& us, Column&& col) {
  double b0, t0;
  col(fold, b0, t0);
  const double cu = fold + 0.5 * std::max(0.0, t0 - b0);
  double cb, ct;
  col(cu, cb, ct);
  const double r = std::max(0.0, 0.5 * (ct - cb)), cz = 0.5 * (cb + ct);
  std::vector<std::array<double, 2>> top, bot;
  top.push_back({cu, cz + r});
  for (double u : us) {
    if (u <= cu) continue;
    double b, t;
    col(u, b, t);
    top.push_back({u, t});
    bot.push_back({u, b});
  }
  std::vector<std::array<double, 2>> out = top;
  for (auto it = bot.rbegin(); it != bot.rend(); ++it) out.push_back(*it);
  out.push_back({cu, cz - r});
  for (int k = 1; k < 12; ++k) {  // the fold: from the bottom round to the top, bulging proximally
    const double a = -0.5 * kPi - kPi * k / 12.0;
    out.push_back({cu + r * std::cos(a), cz + r * std::sin(a)});
  }
  return out;
}

struct Renderer {
  const Cloth& cloth;
  const EpisodeGeometry& g;
  Look look;
  Canvas cvs;
  View view;
  int ss = 1;  // supersampling of the internal canvas
  int W = 0, H = 0;
  cv::Mat background;  // CV_8UC3, internal resolution, lit
  Tile tile;
  std::vector<std::array<double, 4>> layer_tone;  // per layer (pinched then below): tint, tile dx, dy, ply line
  cv::Mat kernel_x, kernel_y;                     // blur at the drawing's resolution (empty: none)
  std::vector<double> us_pinched, us_below;
  double Hb = 0, Zs0 = 0;

  Renderer(const Cloth& c, const EpisodeGeometry& geo, const CameraOptions& cam, uint64_t seed)
      : cloth(c), g(geo) {
    Rng r(derive_seed(seed, 1));
    look = draw_look(cam.vary, r);
    W = cam.width;
    H = cam.height();
    ss = W < 320 ? 2 : 1;  // small frames: draw at twice the size, then area-average
    cvs.W = W * ss;
    cvs.H = H * ss;
    const double scale = double(cvs.W) / 640.0;
    view.k = kFocalPx * scale / (kDistanceMm + look.dist);
    view.cx = 0.5 * cvs.W + look.dx * scale;
    view.cy = 0.5 * cvs.H + look.dy * scale;
    view.c = std::cos(look.rot);
    view.s = std::sin(look.rot);
    cvs.wb = look.wb;
    for (double t : g.below_mm) Hb += t;
    Zs0 = Hb - kPressMm + g.approach_height_mm + kLowerBodyMm;
    // Illumination: exposure x a linear fall-off x vignetting.
    cvs.illum.create(cvs.H, cvs.W, CV_32F);
    for (int y = 0; y < cvs.H; ++y)
      for (int x = 0; x < cvs.W; ++x) {
        const double nx = (x + 0.5) / cvs.W - 0.5, ny = (y + 0.5) / cvs.H - 0.5;
        cvs.illum.at<float>(y, x) = float(look.gain * (1.0 + look.grad_x * nx + look.grad_y * ny) *
                                          (1.0 - look.vignette * (nx * nx + ny * ny) * 1.6));
      }
    Rng tex(derive_seed(seed, 2));
    tile = make_tile(cloth, view.k, cvs.W + 64, tex);
    const std::size_t nl = g.layer_mm.size() + g.below_mm.size();
    for (std::size_t l = 0; l < nl; ++l)
      layer_tone.push_back({std::exp(tex.normal(0.0, 0.04)), double(tex.below(64)), double(tex.below(160)), tex.uniform()});
    make_background();
    make_kernel(scale);
    double fmin = 0;
    for (double f : g.fold_start_mm) fmin = std::min(fmin, f);
    us_pinched = u_samples(fmin - 1.0);
    double bmin = 0;
    for (double f : g.below_fold_mm) bmin = std::min(bmin, f);
    us_below = u_samples(bmin - 1.0);
  }

  // The wall (out of focus) and the table, lit: drawn once per episode.
  void make_background() {
    // The lab is the same in every episode (a fixed layout); only the light
    // and the camera's pose change.
    Rng lab(0x1AB5CE7Eull);
    struct Box {
      double u0, z0, u1, z1;
      std::array<double, 3> bgr;
    };
    std::vector<Box> boxes;
    for (int b = 0; b < 7; ++b) {
      const double u = lab.uniform(-170, 170), z = lab.uniform(25, 110), w = lab.uniform(15, 70), h = lab.uniform(10, 60);
      const double grey = lab.uniform(70, 200);
      boxes.push_back({u, z, u + w, z + h, {grey * lab.uniform(0.8, 1.2), grey * lab.uniform(0.85, 1.1), grey * lab.uniform(0.8, 1.2)}});
    }
    const std::array<double, 3> wall{182, 186, 190}, table{112, 142, 170};
    double stack_edge = 0;
    for (double f : g.below_fold_mm) stack_edge = std::min(stack_edge, f);
    // The wall is far and out of focus: drawn at a quarter of the size,
    // blurred there, enlarged.
    const int q = 4, qw = (cvs.W + q - 1) / q, qh = (cvs.H + q - 1) / q;
    cv::Mat wall_q(qh, qw, CV_32FC3), wallimg;
    for (int y = 0; y < qh; ++y)
      for (int x = 0; x < qw; ++x) {
        double u, z;
        view.world((x + 0.5) * q, (y + 0.5) * q, u, z);
        std::array<double, 3> c = wall;
        const double shade = 1.0 - 0.0015 * (z - 20);
        for (const auto& b : boxes)
          if (u >= b.u0 && u <= b.u1 && z >= b.z0 && z <= b.z1) c = b.bgr;
        float* w = wall_q.ptr<float>(y) + 3 * x;
        for (int ch = 0; ch < 3; ++ch) w[ch] = float(c[std::size_t(ch)] * shade);
      }
    cv::GaussianBlur(wall_q, wall_q, cv::Size(0, 0), 3.5 * cvs.W / 640.0 / q + 0.3);
    cv::resize(wall_q, wallimg, cv::Size(qw * q, qh * q), 0, 0, cv::INTER_LINEAR);
    // Wood grain: noise stretched along the table's edge.
    cv::Mat grain = noise_field(96, cvs.W, 0.0, lab);
    cv::GaussianBlur(grain, grain, cv::Size(0, 0), 18.0 * cvs.W / 640.0, 0.7);
    {
      cv::Scalar m, sd;
      cv::meanStdDev(grain, m, sd);
      grain = (grain - m[0]) / std::max(1e-6, sd[0]);
    }
    // The stack's and the fingers' shade on the table, by depth in front of
    // the stack's line (mm), tabulated in 1/20 mm.
    constexpr int kDepthSteps = 2400;
    std::vector<float> shade_stack(kDepthSteps), shade_grip(kDepthSteps);
    for (int j = 0; j < kDepthSteps; ++j) {
      const double d = j / 20.0;
      shade_stack[std::size_t(j)] = float(0.25 * std::exp(-d / 3.0));
      shade_grip[std::size_t(j)] = float(0.18 * std::exp(-((d - 6.0) / 5.0) * ((d - 6.0) / 5.0)));
    }
    background.create(cvs.H, cvs.W, CV_8UC3);
    for (int y = 0; y < cvs.H; ++y)
      for (int x = 0; x < cvs.W; ++x) {
        double u, z;
        view.world(x + 0.5, y + 0.5, u, z);
        // Antialiased table edge: coverage over the pixel's height in world z.
        const double a = std::clamp(0.5 - z * view.k, 0.0, 1.0);
        const float* w = wallimg.ptr<float>(y) + 3 * x;
        float t[3] = {0, 0, 0};
        if (a > 0) {
          // The table's top in front of the stack: wood grain along u, lighter
          // towards the camera; the stack and the fingers shade it.
          const double depth = std::max(0.0, -z);
          const std::size_t j = std::size_t(std::min(double(kDepthSteps - 1), depth * 20.0));
          const double gr = 1.0 + 0.06 * grain.at<float>(std::min(95, int(depth * view.k / 2.0)), x);
          const double sh = (1.0 - shade_stack[j] * smooth01((u - stack_edge) / 3.0)) *
                            (1.0 - shade_grip[j] * smooth01((u - kPalmU0) / 6.0) * smooth01((kLowerTipU - u) / 4.0));
          for (int ch = 0; ch < 3; ++ch) t[ch] = float(table[std::size_t(ch)] * gr * sh * (0.92 + 0.004 * depth));
        }
        const float li = cvs.illum.at<float>(y, x);
        uint8_t* d = background.ptr<uint8_t>(y) + 3 * x;
        for (int ch = 0; ch < 3; ++ch)
          d[ch] = cv::saturate_cast<uint8_t>((w[ch] * (1 - a) + t[ch] * a) * cvs.wb[std::size_t(ch)] * li);
      }
  }

  // Defocus (Gaussian) and camera shake in one separable kernel at the
  // drawing's pixels (`scale` = its width / 640): the shake, a line of the episode's length and angle, as the box
  // it spans along x and y (exact for horizontal and vertical shake).
  void make_kernel(double scale) {
    const double sig = look.defocus * scale, len = look.motion * scale;
    if (sig < 0.3 && len < 0.3) return;
    auto axis = [&](double extent) {
      const double sg = std::max(sig, 0.3);
      const int R = std::min(5, int(std::ceil(2.5 * sg + 0.5 * extent)));
      cv::Mat k = cv::Mat::zeros(2 * R + 1, 1, CV_32F);
      const int steps = 9;
      for (int s = 0; s < steps; ++s) {
        const double o = (double(s) / (steps - 1) - 0.5) * extent;
        for (int x = -R; x <= R; ++x) k.at<float>(x + R) += float(std::exp(-0.5 * (x - o) * (x - o) / (sg * sg)));
      }
      return cv::Mat(k / cv::sum(k)[0]);
    };
    kernel_x = axis(len * std::abs(std::cos(look.motion_angle)));
    kernel_y = axis(len * std::abs(std::sin(look.motion_angle)));
  }

  Poly to_px_world(const std::vector<std::array<double, 2>>& o) const {
    Poly p;
    p.reserve(o.size());
    for (const auto& q : o) p.push_back(view.px(q[0], q[1]));
    return p;
  }
  Poly to_px_gripper(const std::vector<std::array<double, 2>>& o, double Zs) const {
    Poly p;
    p.reserve(o.size());
    for (const auto& q : o) p.push_back(view.px(q[0], q[1] + Zs));
    return p;
  }

  // A cloth layer: a band lit like a soft rounded edge (dark where it meets
  // the next layer, brightest inside), a faint line between the folded
  // cloth's two plies, the sheen near its top, the cloth's texture; terry's
  // loops fray its outline.
  template <class Column>
  void draw_layer(cv::Mat& img, std::size_t tone, double fold, const std::vector<double>& us, Column&& col, bool gripper, double Zs) {
    const auto& t = layer_tone[tone];
    const float tint = float(t[0]);
    const int ox = int(t[1]), oy = int(t[2]);
    const double fray = cloth.texture == "terry" ? 0.12 * cloth.texture_wavelength_mm : 0.03;
    const uint64_t salt = uint64_t(tone) * 0x9E3779B97F4A7C15ull + 17;
    const double under = 0.8 / view.k;  // reaches under the layer below: no seam of background between them
    auto fuzzy = [&](double u, double& b, double& tp) {
      col(u, b, tp);
      const double th = tp - b;
      if (th <= 0) return;
      b -= under;
      const auto q = uint64_t(int64_t(std::floor(u * 3.0)) + (1ll << 40));
      const double n1 = double(splitmix64(q ^ salt) >> 11) * 0x1.0p-53, n2 = double(splitmix64(q ^ ~salt) >> 11) * 0x1.0p-53;
      const double a = std::min(fray, 0.25 * th);
      tp += a * n1;
      b -= a * n2;
    };
    const auto outline = band_outline(fold, us, fuzzy);
    const Poly poly = gripper ? to_px_gripper(outline, Zs) : to_px_world(outline);
    // Where the band is in each image column: its shading runs across it.
    double x0 = 1e30, x1 = -1e30;
    for (const auto& p : poly) x0 = std::min(x0, p.x), x1 = std::max(x1, p.x);
    const int c0 = std::max(0, int(std::floor(x0)) - 2), c1 = std::min(img.cols, int(std::ceil(x1)) + 2);
    if (c1 <= c0) return;
    std::vector<float>& top = col_top_, &bot = col_bot_;
    top.assign(std::size_t(c1 - c0), 1e9f);
    bot.assign(std::size_t(c1 - c0), -1e9f);
    auto note = [&](int c, double y) {
      if (c < c0 || c >= c1) return;
      top[std::size_t(c - c0)] = std::min(top[std::size_t(c - c0)], float(y));
      bot[std::size_t(c - c0)] = std::max(bot[std::size_t(c - c0)], float(y));
    };
    for (std::size_t e = 0; e < poly.size(); ++e) {
      cv::Point2d a = poly[e], b = poly[(e + 1) % poly.size()];
      note(int(std::floor(a.x)), a.y);
      if (a.x > b.x) std::swap(a, b);
      for (int c = int(std::ceil(a.x - 0.5)); c + 0.5 <= b.x; ++c) {
        const double f = b.x > a.x ? (c + 0.5 - a.x) / (b.x - a.x) : 0.0;
        note(c, a.y + f * (b.y - a.y));
      }
    }
    // Shading across the band, by distance (mm) from its top and bottom:
    // the shadowed crevice where it meets the next layer (~0.45 mm), a
    // brighter upper half (lit from above), the faint line between the
    // folded cloth's two plies, the sheen just under its top. Tabulated in
    // steps of 1/40 mm.
    const float sheen = float(cloth.sheen) * (0.7f + 0.3f * float(1.0 - std::abs(look.light)));
    const float ply = 0.12f + 0.1f * float(t[3]);
    constexpr int kD = 160;  // 4 mm
    constexpr float kStep = 40.0f;
    std::array<float, kD + 1> lut_edge, lut_ply, lut_hi;
    for (int j = 0; j <= kD; ++j) {
      const float d = float(j) / kStep;
      lut_edge[std::size_t(j)] = 0.5f + 0.5f * float(smooth01(d / 0.45));
      lut_ply[std::size_t(j)] = 1.0f - ply * std::exp(-d * d / 0.02f);
      lut_hi[std::size_t(j)] = sheen * std::exp(-(d - 0.6f) * (d - 0.6f) / 0.15f);
    }
    const float mm_per_px = float(1.0 / view.k), light = float(std::abs(look.light));
    const int rows = tile.bgr.rows;
    fill(img, poly, cvs, [&](int x, int y, float* c) {
      const std::size_t k = std::size_t(std::clamp(x - c0, 0, c1 - c0 - 1));
      const float span = std::max(0.5f, bot[k] - top[k]);
      const float dt = std::max(0.0f, float(y) + 0.5f - top[k]), db = std::max(0.0f, bot[k] - float(y) - 0.5f);
      const float v = std::min(1.0f, dt / span);
      auto at = [&](float px) { return std::size_t(std::min(float(kD), px * mm_per_px * kStep)); };
      float sh = lut_edge[at(std::min(dt, db))] * (1.0f + (0.12f + 0.06f * light) * (0.5f - v));
      if (span * mm_per_px > 1.5f) sh *= lut_ply[at(0.5f * std::abs(dt - db))];
      const float hi = lut_hi[at(dt)];
      const float* tp = tile.bgr.ptr<float>((y + oy) % rows) + 3 * (x + ox);
      for (int ch = 0; ch < 3; ++ch) {
        const float base = tp[ch] * tint * sh;
        c[ch] = base + hi * (255.0f - base);
      }
    });
  }
  std::vector<float> col_top_, col_bot_;

  // A solid part lit from above (and from the side the key light comes from).
  void draw_solid(cv::Mat& img, const Poly& p, std::array<double, 3> bgr, double y_top, double y_bot, double gloss = 0.15) {
    const double span = std::max(1.0, y_bot - y_top);
    fill(img, p, cvs, [&](int, int y, float* c) {
      const double v = std::clamp((y - y_top) / span, 0.0, 1.0);
      const double k = 1.1 - 0.35 * v + gloss * std::exp(-std::pow((v - 0.15) / 0.1, 2)) * (1.0 + 0.3 * look.light);
      for (int ch = 0; ch < 3; ++ch) c[ch] = float(bgr[std::size_t(ch)] * k);
    });
  }

  void draw(cv::Mat& img, std::size_t i) {
    Scene sc;
    sc.g = &g;
    sc.gap = g.gap_mm[i];
    sc.pull = g.pull_mm[i];
    sc.Hb = Hb;
    sc.Zs = Zs0 + sc.pull;
    const std::size_t L = g.layer_mm.size(), M = g.below_mm.size();
    for (std::size_t l = 0; l < L; ++l) sc.fold.push_back(g.fold_mm(l, i));
    const double Zs = sc.Zs;
    std::vector<double> bot(std::max<std::size_t>(1, std::max(L, M))), top(bot.size());

    // The stack below the lower finger.
    for (std::size_t m = M; m-- > 0;)  // bottom layer first: each reaches under the one below it
      draw_layer(img, L + m, g.below_fold_mm[m], us_below,
                 [&](double u, double& b, double& t) {
                   below_column(sc, u, bot.data(), top.data());
                   b = bot[m], t = top[m];
                 },
                 false, Zs);

    // The lower finger: PLA body, the ReSkin board, the skin on top.
    const std::array<double, 3> pla{150, 118, 84}, skin{38, 36, 40}, pcb{60, 112, 52}, rubber{58, 58, 62}, palm{52, 50, 48};
    auto y_of = [&](double z) { return view.px(0.0, z + Zs).y; };
    {
      std::vector<std::array<double, 2>> o;
      o.push_back({kFingerRootU, 0.0});
      for (double u = kLowerRoundU; u <= kLowerTipU; u += 0.25) o.push_back({u, Scene::lower_top(u)});
      for (double u = kLowerTipU; u >= kLowerRoundU; u -= 0.25) o.push_back({u, Scene::lower_bottom(u)});
      o.push_back({kFingerRootU, -kLowerBodyMm});
      draw_solid(img, to_px_gripper(o, Zs), pla, y_of(0.0), y_of(-kLowerBodyMm));
      const double ts = g.skin_thickness_mm;
      std::vector<std::array<double, 2>> board{{-sim::kSkinHalfWidthMm - 1.5, -ts}, {sim::kSkinHalfWidthMm + 0.5, -ts},
                                               {sim::kSkinHalfWidthMm + 0.5, -ts - kPcbMm}, {-sim::kSkinHalfWidthMm - 1.5, -ts - kPcbMm}};
      draw_solid(img, to_px_gripper(board, Zs), pcb, y_of(-ts), y_of(-ts - kPcbMm), 0.05);
      // The skin: its top follows the upper pad where bare tips press into it.
      std::vector<std::array<double, 2>> sk;
      for (double u = -sim::kSkinHalfWidthMm; u <= sim::kSkinHalfWidthMm + 1e-9; u += 0.25) sk.push_back({u, std::min(0.0, sc.pad(u))});
      sk.push_back({sim::kSkinHalfWidthMm, -ts});
      sk.push_back({-sim::kSkinHalfWidthMm, -ts});
      draw_solid(img, to_px_gripper(sk, Zs), skin, y_of(0.0), y_of(-ts), 0.25);
    }

    // The pinched layers (and a swept one ahead of the tips).
    for (std::size_t l = 0; l < L; ++l)
      draw_layer(img, l, sc.fold[l], us_pinched,
                 [&](double u, double& b, double& t) {
                   pinched_column(sc, u, bot.data(), top.data());
                   b = bot[l], t = top[l];
                 },
                 true, Zs);

    // The upper finger: its rubber pad, then the PLA body above it.
    {
      const double pu = g.pad_u_mm, gap = std::max(sc.gap, -0.5 * g.skin_thickness_mm);
      const double z_body = gap + kPadDepthMm, z_top = z_body + kUpperBodyMm;
      std::vector<std::array<double, 2>> pad;
      for (double u = pu - kPadHalfMm; u <= pu + kPadHalfMm + 1e-9; u += 0.25) pad.push_back({u, std::min(z_body + 0.4, sc.pad(u))});
      pad.push_back({pu + kPadHalfMm, z_body + 0.4});
      pad.push_back({pu - kPadHalfMm, z_body + 0.4});
      draw_solid(img, to_px_gripper(pad, Zs), rubber, y_of(z_body), y_of(gap), 0.3);
      const double front = pu + kPadHalfMm;
      std::vector<std::array<double, 2>> body{{kFingerRootU, z_body}, {front - 0.5, z_body}, {front, z_body + 0.5}};
      for (int k = 0; k <= 6; ++k) {  // the rounded top front edge, radius 2 mm
        const double a = 0.5 * kPi * k / 6.0;
        body.push_back({front - 2.0 + 2.0 * std::cos(a), z_top - 2.0 + 2.0 * std::sin(a)});
      }
      body.push_back({kFingerRootU, z_top});
      draw_solid(img, to_px_gripper(body, Zs), pla, y_of(z_top), y_of(z_body));
    }

    // The palm of the gripper at the fingers' roots.
    {
      std::vector<std::array<double, 2>> p{{kPalmU0, -kLowerBodyMm - 8}, {kFingerRootU + 2, -kLowerBodyMm - 8},
                                           {kFingerRootU + 2, 30}, {kPalmU0, 30}};
      draw_solid(img, to_px_gripper(p, Zs), palm, y_of(30), y_of(-kLowerBodyMm - 8), 0.1);
    }
  }
};

// Sensor noise: an episode's field of Gaussian-like values (the sum of two
// uniform bytes, sd `sd` levels) a few rows larger than a frame; each frame
// adds it from its own seeded offset, so frames differ without drawing
// ~10^6 numbers per frame.
struct NoiseField {
  std::vector<int8_t> v;
  std::size_t frame_len = 0;
  NoiseField(std::size_t len, std::size_t pad, double sd, uint64_t seed) : frame_len(len) {
    v.resize(len + pad);
    std::array<int8_t, 511> lut;
    for (int k = 0; k < 511; ++k) lut[std::size_t(k)] = int8_t(std::clamp(std::lround((k - 255) * sd / 104.4), -127l, 127l));
    uint64_t s = seed | 1;
    for (std::size_t i = 0; i < v.size();) {
      s ^= s << 13, s ^= s >> 7, s ^= s << 17;  // xorshift64
      uint64_t w = s;
      for (int k = 0; k < 4 && i < v.size(); ++k, ++i, w >>= 16) v[i] = lut[std::size_t((w & 0xFF) + ((w >> 8) & 0xFF))];
    }
  }
  void add(cv::Mat& img, std::size_t offset) const {
    uint8_t* p = img.ptr<uint8_t>(0);
    const int8_t* n = v.data() + offset;
    for (std::size_t i = 0; i < frame_len; ++i) p[i] = uint8_t(std::clamp(int(p[i]) + int(n[i]), 0, 255));
  }
};

}  // namespace

RenderedFrames render_grasp_frames(const SimConfig& cfg, const GraspSpec& g, const EpisodeSignal& s, std::size_t begin,
                                   std::size_t end, const CameraOptions& cam, uint64_t seed) {
  check_camera_options(cam, g.rate_hz);
  const Cloth& cloth = cfg.cloth(g.cloth);
  const EpisodeGeometry& geo = s.geometry;
  if (begin > end || end > s.size())
    throw UsageError("render_grasp_frames: readings " + std::to_string(begin) + " .. " + std::to_string(end) +
                     " outside the episode's " + std::to_string(s.size()));
  if (geo.gap_mm.size() != s.size() || geo.fold_start_mm.size() != geo.layer_mm.size())
    throw UsageError("render_grasp_frames: the episode carries no camera geometry (not from simulate_grasp?)");
  RenderedFrames out;
  if (begin == end) return out;
  // Frame times: every period from a random phase; each takes the last
  // reading at or before it.
  const double period = 1.0 / cam.frame_rate(g.rate_hz);
  Rng clock(derive_seed(seed, 7));
  const double t_first = s.timestamps[begin], t_last = s.timestamps[end - 1];
  {
    const double phase = clock.uniform() * period;
    for (std::size_t f = 0;; ++f) {
      const double t = t_first + phase + double(f) * period;
      if (t > t_last + 1e-12) break;
      out.timestamps.push_back(t);
    }
    if (out.timestamps.empty()) out.timestamps.push_back(t_first);
  }
  for (double t : out.timestamps) {
    const auto it = std::upper_bound(s.timestamps.begin() + std::ptrdiff_t(begin), s.timestamps.begin() + std::ptrdiff_t(end), t);
    out.reading.push_back(std::size_t(it - s.timestamps.begin()) - 1);
  }

  Renderer rd(cloth, geo, cam, seed);
  out.jpeg_quality = rd.look.jpeg_quality;
  cv::Mat canvas, frame;
  const std::vector<int> params{cv::IMWRITE_JPEG_QUALITY, rd.look.jpeg_quality};
  // The sensor's noise is per native (640-wide) pixel: a smaller frame averages it down.
  const std::size_t frame_len = std::size_t(rd.W) * std::size_t(rd.H) * 3, pad = std::size_t(rd.W) * 3 * 16;
  const NoiseField noise(frame_len, pad, rd.look.noise_sd * std::clamp(cam.width / 640.0, 0.25, 1.0), derive_seed(seed, 3));
  Rng noise_at(derive_seed(seed, 4));
  for (std::size_t f = 0; f < out.reading.size(); ++f) {
    rd.background.copyTo(canvas);
    rd.draw(canvas, out.reading[f]);
    // The lens and the shake blur the drawn scene; a small frame is then the
    // area average of the drawn one, as a webcam's scaler gives it.
    if (!rd.kernel_x.empty()) cv::sepFilter2D(canvas, canvas, -1, rd.kernel_x, rd.kernel_y, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
    if (rd.ss > 1) cv::resize(canvas, frame, cv::Size(rd.W, rd.H), 0, 0, cv::INTER_AREA);
    else frame = canvas;
    if (!frame.isContinuous()) frame = frame.clone();
    noise.add(frame, std::size_t(noise_at.below(pad / 3)) * 3);
    std::vector<uint8_t> bytes;
    if (!cv::imencode(".jpg", frame, bytes, params)) throw Error("render_grasp_frames: JPEG encoding failed");
    if (cam.keep_images) out.images.push_back(decode_frame(bytes.data(), bytes.size(), "render_grasp_frames"));
    out.encoded.push_back(std::move(bytes));
  }
  return out;
}

}  // namespace plies
