// The physics of one simulated grasp: contact mechanics of a cloth stack
// between two fingertips, skin deformation, dipole field at five chips, and
// the readout (offsets, gains, noise, drift, temperature, ambient field,
// spikes). Model and constants: docs/simulator.md.
//
// Grid: the skin is kGridN x kGridN cells of area A over [-8, 8]^2 mm; each
// cell carries one magnetic dipole at the skin's mid-plane. Per episode the
// contact is solved on a table of (force level k, stage j: creep and sweep
// after contact); per reading the deformation is interpolated from it and
// the field summed over dipoles.
#include <algorithm>
#include <cmath>
#include <numeric>

#include "datasets/sim_physics.hpp"
#include "datasets/simulator.hpp"
#include "src/error.hpp"

namespace plies {

using namespace sim;

namespace {

constexpr int kCells = kGridN * kGridN;
constexpr double kCellMm = 2.0 * kSkinHalfWidthMm / (kGridN - 1);
constexpr double kCellArea = kCellMm * kCellMm;  // mm^2
constexpr double kPi = 3.14159265358979323846;
constexpr int kForceLevels = 16;                 // 0 .. kForceTop x force limit
constexpr double kForceTop = 1.6;                // headroom for the closing overshoot
// The slow state of a grasp after contact: the stack's creep and, for a
// thick stack, the sweep of its top fold. The contact is solved at a few
// stages of it and interpolated between (StageGrid).
constexpr int kMaxStages = 11;
constexpr int kTable = 96;                       // pressure samples of a compliance table
constexpr double kPressureTopMpa = 1.5;

double cell_x(int c) { return -kSkinHalfWidthMm + kCellMm * (c % kGridN); }
double cell_y(int c) { return -kSkinHalfWidthMm + kCellMm * (c / kGridN); }

// Skin compression (mm) under pressure p (MPa): linear at small strain,
// saturating at kSkinMaxStrain (the filled elastomer stiffens).
double skin_compression(double p, double thickness) {
  const double lin = p / kSkinModulusMpa;
  return thickness * lin / (1.0 + lin / kSkinMaxStrain);
}

// One cloth layer's thickness (mm) under pressure p (MPa) after creep
// fraction c: hyperbolic textile compression (fibres pack towards tmin);
// creep acts in proportion to how loaded the layer is.
double layer_thickness(double p, double t0, double tmin, double pc_mpa, double c) {
  const double q = p / pc_mpa;
  return tmin + (t0 - tmin) / (1.0 + q) * (1.0 - c * q / (1.0 + q));
}

// Separable Gaussian blur of a kGridN^2 field (zero outside the skin):
// how an elastic layer of thickness T spreads a load over ~T.
void blur(const double* in, double* out, double sigma_mm) {
  const int R = 3;
  double k[2 * R + 1];
  double ks = 0;
  for (int i = -R; i <= R; ++i) ks += (k[i + R] = std::exp(-0.5 * (i * kCellMm / sigma_mm) * (i * kCellMm / sigma_mm)));
  for (auto& v : k) v /= ks;
  double tmp[kCells];
  for (int y = 0; y < kGridN; ++y)
    for (int x = 0; x < kGridN; ++x) {
      double s = 0;
      for (int i = -R; i <= R; ++i)
        if (x + i >= 0 && x + i < kGridN) s += k[i + R] * in[y * kGridN + x + i];
      tmp[y * kGridN + x] = s;
    }
  for (int y = 0; y < kGridN; ++y)
    for (int x = 0; x < kGridN; ++x) {
      double s = 0;
      for (int i = -R; i <= R; ++i)
        if (y + i >= 0 && y + i < kGridN) s += k[i + R] * tmp[(y + i) * kGridN + x];
      out[y * kGridN + x] = s;
    }
}

// The contact state tables of one episode.
struct ContactTables {
  // [kForceLevels * stages][kCells]: skin compression (mm, blurred) and
  // shear weight (blurred pressure over the total force, 1/mm^2: traction = Q x weight).
  std::vector<std::array<double, kCells>> uz, shear_w;
  std::vector<double> gap;  // [kForceLevels * stages] tip separation at the profile apex (mm)
  double force_step = 0;  // N between force levels
};

// Gap closure w (mm) needed for pressure p at a point covered by a given
// layer set: skin compression plus the compression of each layer.
struct Compliance {
  std::array<double, kTable> p, w;
  double pressure(double wq) const {
    if (wq <= w[0]) return 0.0;
    if (wq >= w[kTable - 1]) {
      const double slope = (p[kTable - 1] - p[kTable - 2]) / std::max(1e-12, w[kTable - 1] - w[kTable - 2]);
      return p[kTable - 1] + slope * (wq - w[kTable - 1]);
    }
    const auto it = std::upper_bound(w.begin(), w.end(), wq);
    const std::size_t i = std::size_t(it - w.begin());
    const double f = (wq - w[i - 1]) / std::max(1e-15, w[i] - w[i - 1]);
    return p[i - 1] + f * (p[i] - p[i - 1]);
  }
};

// The pinched stack. Each layer's fold starts where the tips met it; a thick
// stack's top fold is swept distally by the squeeze (the curved pad pushes
// it out ahead of it like a wedge): by contact (the default), or over the
// grasp with GraspSpec::sweep_tau_s, so that what the skin feels changes.
struct StackGeometry {
  std::vector<double> t0;            // [L] uncompressed layer thickness
  std::vector<double> fold_start_y;  // [L] fold position (mm) at contact: layer covers y >= fold
  std::vector<double> retreat_mm;    // [L] how far the squeeze sweeps the fold distally in the end
  double total_mm = 0;
};

// The stack as the skin meets it once a fraction `swept` of the sweep has run.
struct StackCover {
  std::vector<double> t0;               // [L] thicknesses sorted by fold, so "n layers at a cell" is the first n
  std::array<int, kCells> layers_at{};  // layers covering each cell
  std::array<double, kCells> h0{};      // uncompressed stack thickness at each cell
};

StackCover cover_at(const StackGeometry& st, double swept) {
  const std::size_t L = st.t0.size();
  std::vector<double> fold(L);
  for (std::size_t l = 0; l < L; ++l) fold[l] = st.fold_start_y[l] + swept * st.retreat_mm[l];
  std::vector<std::size_t> order(L);
  std::iota(order.begin(), order.end(), std::size_t(0));
  std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return fold[a] < fold[b]; });
  StackCover sc;
  for (std::size_t i : order) sc.t0.push_back(st.t0[i]);
  for (int c = 0; c < kCells; ++c) {
    int n = 0;
    double h = 0;
    for (std::size_t i : order)
      if (cell_y(c) >= fold[i]) ++n, h += st.t0[i];
    sc.layers_at[c] = n;
    sc.h0[c] = h;
  }
  return sc;
}

// The stages at which the contact is tabulated, and where a reading falls
// between them. Without a timed sweep (sweep_tau = 0: the fold is swept
// by contact) the stages are four creep levels, evenly spaced in creep.
// With one, they are times after contact: dense while the fold moves, then
// at the old creep levels' times (the creep goes on after the sweep).
struct StageGrid {
  int n = 0;
  std::array<double, kMaxStages> creep{};  // creep fraction of the stage (0 .. creep_max)
  std::array<double, kMaxStages> swept{};  // how far the fold has been swept (0 .. 1)
  std::array<double, kMaxStages> t{};      // s after contact (timed sweep only)
  double creep_tau = 1, creep_max = 0;
  bool timed = false;

  StageGrid(double creep_max_, double creep_tau_, double sweep_tau) : creep_tau(creep_tau_), creep_max(creep_max_) {
    timed = sweep_tau > 0;
    if (!timed) {
      n = 4;
      for (int j = 0; j < n; ++j) creep[j] = creep_max * j / (n - 1), swept[j] = 1.0;
      return;
    }
    std::vector<double> ts;
    for (double u : {0.0, 0.25, 0.5, 0.8, 1.2, 1.8, 2.8, 5.0}) ts.push_back(u * sweep_tau);
    for (double u : {0.405, 1.1, 3.0}) ts.push_back(u * creep_tau);
    std::sort(ts.begin(), ts.end());
    for (double x : ts)
      if (n == 0 || x > t[n - 1] * 1.05) t[n++] = x;
    for (int j = 0; j < n; ++j) {
      creep[j] = creep_max * (1.0 - std::exp(-t[j] / creep_tau));
      swept[j] = 1.0 - std::exp(-t[j] / sweep_tau);
    }
  }
  // Fractional stage of a reading `since` s after contact, in [0, n - 1).
  double at(double since) const {
    if (!timed) {
      if (creep_max <= 0) return 0.0;
      const double c = 1.0 - std::exp(-std::max(0.0, since) / creep_tau);
      return std::min(c * (n - 1), n - 1 - 1e-9);
    }
    if (since <= 0) return 0.0;
    for (int j = 1; j < n; ++j)
      if (since < t[j]) return (j - 1) + (since - t[j - 1]) / (t[j] - t[j - 1]);
    return n - 1 - 1e-9;  // creep and sweep all but done
  }
};

ContactTables solve_contact(const Cloth& cl, const StackGeometry& st, double force_limit, double skin_t,
                            double cx, double cy, double tilt, const StageGrid& grid) {
  const int L = int(st.t0.size());
  ContactTables tab;
  tab.force_step = kForceTop * force_limit / (kForceLevels - 1);
  const int J = grid.n;
  tab.uz.resize(std::size_t(kForceLevels * J));
  tab.shear_w.resize(std::size_t(kForceLevels * J));
  tab.gap.resize(std::size_t(kForceLevels * J));
  // Upper fingertip surface height above the undeformed skin, less the gap d.
  std::array<double, kCells> profile;
  for (int c = 0; c < kCells; ++c) {
    const double dx = cell_x(c) - cx, dy = cell_y(c) - cy;
    profile[c] = dx * dx / (2 * kTipRadiusXMm) + dy * dy / (2 * kTipRadiusYMm) + tilt * dy;
  }
  const double pc = cl.compression_kpa * 1e-3;
  for (int j = 0; j < J; ++j) {
    const double creep = grid.creep[j];
    const StackCover sc = cover_at(st, grid.swept[j]);
    std::vector<Compliance> comp(std::size_t(L) + 1);
    for (int n = 0; n <= L; ++n)
      for (int m = 0; m < kTable; ++m) {
        const double p = kPressureTopMpa * double(m) * m / double((kTable - 1) * (kTable - 1));
        double w = skin_compression(p, skin_t);
        for (int l = 0; l < n; ++l) w += sc.t0[l] - layer_thickness(p, sc.t0[l], cl.min_thickness_mm, pc, creep);
        comp[n].p[m] = p;
        comp[n].w[m] = w;
      }
    double d_hi = -1e9;
    for (int c = 0; c < kCells; ++c) d_hi = std::max(d_hi, sc.h0[c] - profile[c]);
    std::array<double, kCells> p;
    auto force_at = [&](double d) {
      double f = 0;
      for (int c = 0; c < kCells; ++c) {
        p[c] = comp[sc.layers_at[c]].pressure(sc.h0[c] - profile[c] - d);
        f += p[c];
      }
      return f * kCellArea;  // MPa * mm^2 = N
    };
    for (int k = 0; k < kForceLevels; ++k) {
      auto& uz = tab.uz[k * J + j];
      auto& sw = tab.shear_w[k * J + j];
      const double target = tab.force_step * k;
      if (k == 0) {
        // Shear weight at vanishing force: where contact would begin.
        p.fill(0.0);
        for (int c = 0; c < kCells; ++c) p[c] = std::max(0.0, sc.h0[c] - profile[c] - d_hi + 0.05);
        tab.gap[k * J + j] = d_hi;
      } else {
        double lo = d_hi - 6.0, hi = d_hi;
        for (int it = 0; it < 44; ++it) {
          const double mid = 0.5 * (lo + hi);
          (force_at(mid) > target ? lo : hi) = mid;
        }
        force_at(0.5 * (lo + hi));
        tab.gap[k * J + j] = 0.5 * (lo + hi);
      }
      std::array<double, kCells> us;
      for (int c = 0; c < kCells; ++c) us[c] = k == 0 ? 0.0 : skin_compression(p[c], skin_t);  // k = 0: no load
      blur(us.data(), uz.data(), kSkinSpreadFrac * skin_t);
      std::array<double, kCells> pb;
      blur(p.data(), pb.data(), kSkinSpreadFrac * skin_t);
      const double total = std::accumulate(pb.begin(), pb.end(), 0.0) * kCellArea;
      for (int c = 0; c < kCells; ++c) sw[c] = total > 0 ? pb[c] / total : 0.0;
    }
  }
  return tab;
}

// Field (uT) at `chip` from all dipoles displaced by (ux, uy, uz) and tilted
// by the shear angle. Dipole field: B = (3 (m.r^) r^ - m) / |r|^3 with the
// moment in uT mm^3.
std::array<double, 3> field_at(const SensorInstance& si, int chip, const double* ux, const double* uy,
                               const double* uz, double skin_t) {
  const double z0 = kChipGapMm + 0.5 * skin_t;
  double bx = 0, by = 0, bz = 0;
  for (int c = 0; c < kCells; ++c) {
    const auto& m0 = si.moment[c];
    const double gx = ux ? ux[c] / skin_t : 0.0, gy = uy ? uy[c] / skin_t : 0.0;
    const double mx = m0[0] + m0[2] * gx, my = m0[1] + m0[2] * gy, mz = m0[2];
    const double rx = si.chip_xy[chip][0] - (cell_x(c) + (ux ? 0.5 * ux[c] : 0.0));
    const double ry = si.chip_xy[chip][1] - (cell_y(c) + (uy ? 0.5 * uy[c] : 0.0));
    const double rz = -(z0 - (uz ? 0.5 * uz[c] : 0.0));
    const double r2 = rx * rx + ry * ry + rz * rz;
    const double inv_r = 1.0 / std::sqrt(r2);
    const double inv_r3 = inv_r * inv_r * inv_r;
    const double mr = (mx * rx + my * ry + mz * rz) / r2;
    bx += (3.0 * mr * rx - mx) * inv_r3;
    by += (3.0 * mr * ry - my) * inv_r3;
    bz += (3.0 * mr * rz - mz) * inv_r3;
  }
  return {bx, by, bz};
}

double smoothstep(double a, double b, double t) {
  if (t <= a) return 0.0;
  if (t >= b) return 1.0;
  const double u = (t - a) / (b - a);
  return u * u * (3 - 2 * u);
}

void check_spec(const GraspSpec& g) {
  auto bad = [](const std::string& what) { throw UsageError("grasp spec: " + what); };
  if (g.layers_pinched < 0 || g.layers_pinched > 8) bad("layers_pinched must be 0..8, got " + std::to_string(g.layers_pinched));
  if (!(g.rate_hz >= 10 && g.rate_hz <= 10000)) bad("rate must be 10..10000 Hz");
  if (!(g.squeeze_scale > 0.05 && g.squeeze_scale < 5)) bad("squeeze_scale must be in (0.05, 5)");
  if (!(std::abs(g.approach_height_mm) <= 5)) bad("approach_height_mm must be within +-5 mm");
  if (!(g.edge_depth_mm >= -1 && g.edge_depth_mm <= 4)) bad("edge_depth_mm must be in [-1, 4] mm");
  if (!(g.approach_s >= 0.05 && g.grasp_s >= 0.05 && g.release_s >= 0.05) || g.approach_s + g.grasp_s + g.release_s > 600)
    bad("phase durations must be >= 0.05 s and below 600 s in total");
  if (g.sensor_instance < 0) bad("sensor_instance must be >= 0");
  if (!(g.lift_mm_s >= 0 && g.lift_mm_s < 100)) bad("lift_mm_s must be in [0, 100)");
  if (!(g.sweep_tau_s >= 0 && g.sweep_tau_s <= 10)) bad("sweep_tau_s must be in [0, 10] s");
  if (g.stack_layers != 0 && (g.stack_layers < g.layers_pinched || g.stack_layers > 16))
    bad("stack_layers must be 0 (layers_pinched + 3) or layers_pinched .. 16, got " + std::to_string(g.stack_layers));
}

// Layers whose fold lies on the skin once a fraction `swept` of the sweep
// has run: the layers between the pads (a fold past the skin's distal edge
// has left the pinch; the contact model gives it no cell).
int layers_on_skin_at(const StackGeometry& st, double swept) {
  if (st.t0.empty()) return 0;
  const StackCover c = cover_at(st, swept);
  return *std::max_element(c.layers_at.begin(), c.layers_at.end());
}

}  // namespace

namespace sim {

SensorInstance make_sensor_instance(int instance) {
  Rng r(derive_seed(0x5E05012B0A2Dull, uint64_t(instance)));
  SensorInstance si{};
  for (int k = 0; k < 5; ++k) {
    // Offsets: eflesh normal_force baselines sit at Bx, By ~ -10 .. 3000 uT and
    // Bz ~ 8,800 .. 12,200 uT; the skin itself gives ~10,000 uT of Bz (docs/simulator.md).
    si.offset_ut[k] = {r.normal(800, 1000), r.normal(800, 1000), r.uniform(-1500, 1500)};
    for (int a = 0; a < 3; ++a) si.gain[k][a] = 1.0 + r.normal(0, 0.02);
    si.chip_xy[k] = {kChipXY[k][0] + r.normal(0, 0.15), kChipXY[k][1] + r.normal(0, 0.15)};
  }
  si.motor_ut = {r.normal(0, kMotorFieldUt), r.normal(0, kMotorFieldUt), r.normal(0, kMotorFieldUt)};
  si.skin_thickness_mm = kSkinThicknessMm * (1.0 + r.normal(0, 0.03));
  for (int c = 0; c < kCells; ++c) {
    const double m = kDipoleMoment * (1.0 + r.normal(0, 0.08));
    const double tx = r.normal(0, 0.05), ty = r.normal(0, 0.05);
    si.moment[c] = {m * tx, m * ty, m};
  }
  return si;
}

}  // namespace sim

bool EpisodeGeometry::between_pads(std::size_t layer, std::size_t reading) const {
  return fold_mm(layer, reading) <= cell_y(kCells - 1);
}

EpisodeSignal simulate_grasp(const SimConfig& cfg, const GraspSpec& spec, Rng& rng) {
  check_spec(spec);
  // The camera's extra draws (the stack below the finger) come from a copy,
  // so that the skin's readings are those of the stream as it always was.
  Rng side = rng;
  const Cloth& cl = cfg.cloth(spec.cloth);
  const SensorInstance si = make_sensor_instance(spec.sensor_instance);
  const int L = spec.layers_pinched;
  const double dt = 1.0 / spec.rate_hz, skin_t = si.skin_thickness_mm;

  // ---- the stack: layer thicknesses and fold positions ----------------------
  StackGeometry st;
  // Loft: how fluffed or pressed the stack is this time (common to its
  // layers); then each layer's own spread.
  const double loft = std::exp(kLoftSd * rng.normal());
  for (int l = 0; l < L; ++l) {
    const double t0 = cl.layer_thickness_mm * loft * (1.0 + cl.thickness_cv * rng.normal());
    st.t0.push_back(std::max(cl.min_thickness_mm + 0.2, t0));
  }
  st.total_mm = std::accumulate(st.t0.begin(), st.t0.end(), 0.0);
  // Thick stacks enter the gap less (their folds resist the slide); each
  // further layer's fold is staggered by up to edge_stagger.
  // How far a thick stack's folds hold the tips back varies from grasp to
  // grasp (how the folds buckle as the tips slide in).
  // Layer 0 touches the skin; a layer whose stack (it and those below it)
  // exceeds kNominalStackMm is held back by its fold: the upper tip sweeps it
  // distally, by a random amount (how the fold buckles).
  double below = 0;
  for (int l = 0; l < L; ++l) {
    below += st.t0[std::size_t(l)];
    const double retreat = kInsertionPerMm * std::max(0.0, below - kNominalStackMm) * rng.uniform(0.0, 2.0);
    const double stagger = l == 0 ? 0.0 : cl.edge_stagger_mm * rng.uniform() * l;
    st.fold_start_y.push_back(kFoldBaseMm + spec.edge_depth_mm + stagger);
    st.retreat_mm.push_back(retreat);
  }
  const int layers_on_skin = layers_on_skin_at(st, 1.0);
  // The stack the tips close on. Without a timed sweep the upper tip has
  // pushed a retreating fold out during the close, so a layer swept past the
  // skin is not pinched at all: contact comes when the gap reaches the layers
  // left, and the closing mode, creep and pull are theirs. With a timed sweep
  // the tips meet every layer and the fold leaves during the grasp.
  const bool timed_sweep = spec.sweep_tau_s > 0;
  const int Lc = layers_on_skin_at(st, timed_sweep ? 0.0 : 1.0);
  double contact_mm = 0;
  for (int l = 0; l < L; ++l)
    if (st.fold_start_y[std::size_t(l)] + (timed_sweep ? 0.0 : st.retreat_mm[std::size_t(l)]) <= cell_y(kCells - 1))
      contact_mm += st.t0[std::size_t(l)];

  // ---- the pinch: force limit, contact centre, tilt --------------------------
  const double force_limit = kSqueezeForceN * spec.squeeze_scale;
  const double cx = rng.normal(0.0, kContactJitterMm);
  const double cy = kHeightShiftPerMm * spec.approach_height_mm + rng.normal(0.0, kContactJitterMm);
  const double tilt = kTiltRadPerMm * spec.approach_height_mm;
  const double creep_tau = cl.creep_tau_s * (1.0 + 0.3 * std::max(0, Lc - 1));
  const StageGrid grid(Lc > 0 ? cl.creep : 0.0, creep_tau, spec.sweep_tau_s);
  const ContactTables tab = solve_contact(cl, st, force_limit, skin_t, cx, cy, tilt, grid);
  const int J = grid.n;
  // The compliant close: the finger is commanded kGripOverlapMm past the
  // point where the tips would meet and pushes with its link stiffness,
  // F = k (gap(F) + overlap), capped by the force limit. Per stage j: as
  // the stack creeps thinner (or its fold leaves) the force relaxes (unless capped).
  const double k_grip = kGripStiffnessNmm * std::exp(0.08 * rng.normal());
  const double overlap = kGripOverlapMm * spec.squeeze_scale;  // a harder squeeze closes further
  std::array<double, kMaxStages> f_eq{};
  for (int j = 0; j < J; ++j) {
    f_eq[j] = force_limit;
    for (int k = 1; k < kForceLevels; ++k) {
      const double f = tab.force_step * k, need = k_grip * (tab.gap[k * J + j] + overlap);
      if (f >= need) {  // crossed: interpolate between levels k-1 and k
        const double f0 = tab.force_step * (k - 1), n0 = k_grip * (tab.gap[(k - 1) * J + j] + overlap);
        const double a = (n0 - f0) / std::max(1e-9, (n0 - f0) - (need - f));
        f_eq[j] = std::min(force_limit, f0 + a * (f - f0));
        break;
      }
    }
  }

  // ---- timeline ---------------------------------------------------------------
  const double t_close = spec.approach_s;
  const double t_contact = t_close + std::max(0.0, kGapOpenMm - contact_mm) / kCloseSpeedMmS;
  const double t_grasp = t_contact + kSettleS;
  const double t_release = t_grasp + spec.grasp_s;
  const double t_end = t_release + spec.release_s;
  const std::size_t n = std::size_t(std::ceil(t_end * spec.rate_hz));

  EpisodeSignal out;
  out.readings.resize(n * kSimChannels);
  out.timestamps.resize(n);
  out.force_n.resize(n);
  out.shear_n.resize(n);
  out.squeeze_force_n = f_eq[0];
  out.layers_on_skin = layers_on_skin;
  // What the final lift carries: the layers still between the pads when the grasp ends.
  out.layers_held = layers_on_skin_at(st, timed_sweep ? 1.0 - std::exp(-(t_release - t_contact) / spec.sweep_tau_s) : 1.0);
  out.grasp_begin = std::size_t(std::ceil(t_grasp * spec.rate_hz));
  out.grasp_end = std::min(n, out.grasp_begin + std::size_t(std::llround(spec.grasp_s * spec.rate_hz)));

  // Closing mode: softer, thicker stacks lower the natural frequency and add damping.
  const double omega = 2 * kPi * kNaturalHz / std::sqrt(1.0 + 0.6 * Lc);
  const double zeta = kBaseDamping + cl.damping * Lc;
  const double mu_s = Lc > 0 ? cl.friction : 1.0;
  const double k_t = cl.shear_stiffness_n_mm / (1.0 + 0.5 * std::max(0, Lc - 1));  // N/mm

  // ---- what a camera sees (EpisodeGeometry) ---------------------------------------
  EpisodeGeometry& geo = out.geometry;
  geo.gap_mm.resize(n);
  geo.swept.resize(n);
  geo.pull_mm.resize(n);
  geo.layer_mm = st.t0;
  geo.fold_start_mm = st.fold_start_y;
  geo.fold_retreat_mm = st.retreat_mm;
  geo.min_layer_mm = cl.min_thickness_mm;
  geo.skin_thickness_mm = skin_t;
  geo.pad_u_mm = cy;
  geo.pad_tilt = tilt;
  geo.approach_height_mm = spec.approach_height_mm;
  geo.edge_depth_mm = spec.edge_depth_mm;
  geo.t_close = t_close;
  geo.t_contact = t_contact;
  geo.t_grasp = t_grasp;
  geo.t_release = t_release;
  {
    // The rest of the stack: same cloth, same loft, its folds at the stack's edge.
    Rng below(derive_seed(side.next(), 0xB310Bull));
    const int M = (spec.stack_layers > 0 ? spec.stack_layers : L + 3) - L;
    for (int m = 0; m < M; ++m) {
      geo.below_mm.push_back(std::max(cl.min_thickness_mm + 0.2,
                                      cl.layer_thickness_mm * loft * (1.0 + cl.thickness_cv * below.normal())));
      geo.below_fold_mm.push_back(kFoldBaseMm + spec.edge_depth_mm + cl.edge_stagger_mm * below.uniform(0.0, 1.5));
    }
  }
  double t_open = -1, gap_open = 0;  // when the released tips start to part, and from what gap

  // ---- readout nuisances of this episode ---------------------------------------
  const double temp_k = 0.6 * std::sin(2 * kPi * spec.session_time_s / 900.0 + double(spec.session_seed % 628) * 0.01) +
                        rng.normal(0, 0.15);
  std::array<double, kSimChannels> drift{}, walk{};
  {
    for (int ch = 0; ch < kSimChannels; ++ch) {
      Rng dr(derive_seed(spec.session_seed, uint64_t(ch) + 1000));
      double v = 0;
      for (double period : {170.0, 420.0, 1100.0})
        v += kSessionDriftUt * dr.uniform(0.5, 1.0) * std::sin(2 * kPi * spec.session_time_s / period + dr.uniform(0, 2 * kPi));
      drift[ch] = v;
    }
  }
  const double walk_sd = kRandomWalkUt * std::sqrt(400.0 / spec.rate_hz);
  const double incl = kEarthInclinationDeg * kPi / 180.0;
  const double earth_heading = rng.uniform(0, 2 * kPi);
  const std::array<double, 3> earth = {kEarthFieldUt * std::cos(incl) * std::cos(earth_heading),
                                       kEarthFieldUt * std::cos(incl) * std::sin(earth_heading),
                                       -kEarthFieldUt * std::sin(incl)};
  const double pitch_grasp = (rng.normal(0.0, 1.0) + 0.5 * spec.approach_height_mm) * kPi / 180.0;

  // Field of the undeformed skin (no contact), per chip.
  std::array<std::array<double, 3>, 5> rest;
  for (int k = 0; k < 5; ++k) rest[k] = field_at(si, k, nullptr, nullptr, nullptr, skin_t);

  // ---- state ---------------------------------------------------------------------
  double x = 0, v = 0;          // normalised force and its rate
  double drive = 0, slip_pos = 0, ring_amp = 0, ring_t = 1e9;  // stick-slip element
  bool released = false;
  std::array<double, kCells> ux, uy, uz;
  const int substeps = std::max(1, int(std::ceil(dt * omega * 8.0)));
  for (std::size_t i = 0; i < n; ++i) {
    const double t = double(i) * dt;
    out.timestamps[i] = t;
    // Force controller set-point: ramp up after contact, down at release.
    double u = 0;
    if (t >= t_contact) u = smoothstep(t_contact, t_contact + kForceRampS, t);
    if (t >= t_release) u = 1.0 - smoothstep(t_release, t_release + 2 * kForceRampS, t);
    const double h = dt / substeps;
    for (int s = 0; s < substeps; ++s) {
      v += h * (omega * omega * (u - x) - 2 * zeta * omega * v);
      x += h * v;
    }
    if (t < t_contact) x = v = 0;  // no contact yet: the tips are apart
    if (t >= t_release && (x <= 1e-4 || released)) released = true, x = v = 0;  // opened: the tips part
    const double stage = grid.at(t - t_contact);  // where this reading falls on the stage grid
    const int fj0 = std::min(int(stage), J - 2);
    const double f_target = f_eq[std::size_t(fj0)] + (stage - fj0) * (f_eq[std::size_t(fj0) + 1] - f_eq[std::size_t(fj0)]);
    const double F = std::max(0.0, x) * f_target;
    out.force_n[i] = float(F);
    {
      // Tip gap: the close at constant speed, then the solved gap at this
      // force and stage (the contact tables), then the opening.
      double gap;
      if (t < t_contact) {
        gap = std::max(contact_mm, kGapOpenMm - kCloseSpeedMmS * std::max(0.0, t - t_close));
      } else {
        const double fk = std::min(F / tab.force_step, double(kForceLevels - 1) - 1e-9);
        const int k0 = int(fk), j0 = std::min(int(stage), J - 1), j1 = std::min(j0 + 1, J - 1);
        const double a = fk - k0, bj = stage - int(stage);
        gap = (1 - a) * ((1 - bj) * tab.gap[std::size_t(k0 * J + j0)] + bj * tab.gap[std::size_t(k0 * J + j1)]) +
              a * ((1 - bj) * tab.gap[std::size_t((k0 + 1) * J + j0)] + bj * tab.gap[std::size_t((k0 + 1) * J + j1)]);
        if (released) {
          if (t_open < 0) t_open = t, gap_open = gap;
          gap = std::min(kGapOpenMm, gap_open + kCloseSpeedMmS * (t - t_open));
        }
      }
      geo.gap_mm[i] = float(gap);
      // The sweep: untimed, the upper tip pushes the folds out as it closes
      // from the full stack down to the stack it pinches; timed, after contact.
      double sw;
      if (timed_sweep) sw = t < t_contact ? 0.0 : 1.0 - std::exp(-(t - t_contact) / spec.sweep_tau_s);
      else if (t >= t_contact) sw = 1.0;
      else if (st.total_mm - contact_mm > 1e-9) sw = std::clamp((st.total_mm - gap) / (st.total_mm - contact_mm), 0.0, 1.0);
      else sw = 0.0;
      geo.swept[i] = float(sw);
      // The lift: the gripper rises at lift_mm_s from kPullDelayS into the
      // grasp until the release, whatever it holds (the camera sees the
      // gripper move in every class, not only where the skin feels a pull).
      const double t_pull = t_grasp + kPullDelayS;
      geo.pull_mm[i] = float(spec.lift_mm_s * std::clamp(t - t_pull, 0.0, std::max(0.0, t_release - t_pull)));
    }

    // Tangential load on the skin: static part from the asymmetric pinch, the
    // bare tips' rub, and (cloth) the pull: the pinched layers are dragged
    // over the rest of the stack (normal load kStackDragN) through the free
    // cloth's tangential stiffness k_t; that interface sticks and slips and
    // the skin feels the spring force (the skin-cloth contact itself sticks,
    // its friction limit mu F being far higher).
    double Qy = kShearPerMmHeight * spec.approach_height_mm * F;
    double Qx = 0.03 * cx * F;
    if (Lc == 0) {  // bare tips
      Qy += kBareShear * F;
    } else if (F > 0) {
      if (t > t_grasp + kPullDelayS && t < t_release) drive += spec.lift_mm_s * dt;
      double q = k_t * (drive - slip_pos);
      const double drag = mu_s * kStackDragN * std::min(1.0, F / std::max(1e-9, f_eq[0]));
      if (q > drag) {  // slip: the layers jump to kinetic friction, modulated by the texture
        const double mu_k = kKineticFrac * mu_s *
                            (1.0 + cl.texture_amplitude * std::sin(2 * kPi * slip_pos / cl.texture_wavelength_mm));
        const double q_new = mu_k * kStackDragN * std::min(1.0, F / std::max(1e-9, f_eq[0]));
        ring_amp = 0.3 * (q - q_new);
        ring_t = 0;
        slip_pos = drive - q_new / k_t;
        q = q_new;
      }
      q = std::max(q, -mu_s * F);
      q += ring_amp * std::exp(-ring_t / kSlipRingTauS) * std::sin(2 * kPi * kSlipRingHz * ring_t);
      ring_t += dt;
      Qy += q;
    } else {
      drive = slip_pos = 0;
    }
    out.shear_n[i] = float(Qy);

    // Skin deformation interpolated from the contact tables.
    std::array<double, 3 * 5> b{};
    if (F > 1e-6) {
      const double fk = std::min(F / tab.force_step, double(kForceLevels - 1) - 1e-9);
      const int k0 = int(fk);
      const double a = fk - k0;
      const int j0 = int(stage);
      const double bj = stage - j0;
      // Creep alone barely moves the shear weights: the lower stage's serve.
      // A moving fold moves them: interpolate.
      const double bs = grid.timed ? bj : 0.0;
      const double skin_creep = 1.0 + kSkinCreep * (1.0 - std::exp(-(t - t_contact) / kSkinCreepTauS));
      const int j1 = std::min(j0 + 1, J - 1);
      const auto& u00 = tab.uz[k0 * J + j0];
      const auto& u10 = tab.uz[(k0 + 1) * J + j0];
      const auto& u01 = tab.uz[k0 * J + j1];
      const auto& u11 = tab.uz[(k0 + 1) * J + j1];
      const auto& s00 = tab.shear_w[k0 * J + j0];
      const auto& s10 = tab.shear_w[(k0 + 1) * J + j0];
      const auto& s01 = tab.shear_w[k0 * J + j1];
      const auto& s11 = tab.shear_w[(k0 + 1) * J + j1];
      const double G = kSkinModulusMpa / 3.0;  // incompressible: shear modulus = E / 3
      for (int c = 0; c < kCells; ++c) {
        const double uzc = (1 - a) * ((1 - bj) * u00[c] + bj * u01[c]) + a * ((1 - bj) * u10[c] + bj * u11[c]);
        uz[c] = uzc * skin_creep;
        const double w = (1 - a) * ((1 - bs) * s00[c] + bs * s01[c]) + a * ((1 - bs) * s10[c] + bs * s11[c]);  // 1/mm^2
        ux[c] = skin_t * Qx * w / G;                   // N/mm^2 = MPa -> strain x thickness
        uy[c] = skin_t * Qy * w / G;
      }
      for (int k = 0; k < 5; ++k) {
        const auto f = field_at(si, k, ux.data(), uy.data(), uz.data(), skin_t);
        for (int ax = 0; ax < 3; ++ax) b[k * 3 + ax] = f[ax];
      }
    } else {
      for (int k = 0; k < 5; ++k)
        for (int ax = 0; ax < 3; ++ax) b[k * 3 + ax] = rest[k][ax];
    }

    // Readout: temperature-scaled skin field + ambient (pose) + motor + offsets,
    // gains, drift, white noise, spikes.
    const double warm = temp_k + 0.02 * t;  // K; the board warms slowly while streaming
    const double scale = 1.0 + kTempCoeffPerK * warm;
    double pitch = kStartPitchDeg * kPi / 180.0;
    pitch += (pitch_grasp - pitch) * smoothstep(0.1 * spec.approach_s, 0.9 * spec.approach_s, t);
    pitch += (kStartPitchDeg * kPi / 180.0 - pitch_grasp) * smoothstep(t_release + 0.2, t_end, t);
    const double cp = std::cos(pitch), sp = std::sin(pitch);
    const std::array<double, 3> amb = {earth[0], cp * earth[1] + sp * earth[2], -sp * earth[1] + cp * earth[2]};
    const double motor = F / force_limit;
    float* row = out.readings.data() + i * kSimChannels;
    for (int k = 0; k < 5; ++k) {
      const bool spike = rng.uniform() < kSpikeProb;
      const int spike_axis = spike ? int(rng.below(3)) : -1;
      for (int ax = 0; ax < 3; ++ax) {
        const int ch = k * 3 + ax;
        walk[ch] += walk_sd * rng.normal();
        double val = b[ch] * scale + amb[ax] + motor * si.motor_ut[ax] + si.offset_ut[k][ax] +
                     kOffsetTempUtPerK * warm;
        val = val * si.gain[k][ax] + drift[ch] + walk[ch];
        val += (ax == 2 ? kNoiseZUt : kNoiseXyUt) * rng.normal();
        if (ax == spike_axis) val += (rng.uniform() < 0.5 ? -1 : 1) * rng.uniform(80, 600);
        row[ch] = float(val);
      }
    }
  }
  return out;
}

}  // namespace plies
