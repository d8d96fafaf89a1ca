// The ReSkin + cloth-grasp simulator: physics-based synthetic tactile data
// for training, cross-validation, sweeps and grasp-policy trials. The model,
// every constant and its source are in docs/simulator.md. Everything it
// produces is labelled "simulated" (Dataset::source starts with it).
//
// Tutorial:
//   plies::SimConfig cfg = plies::load_sim_config();          // cloths.json
//   plies::SimOptions opt;  opt.cloth = "gray_towel";  opt.seed = 1;
//   plies::Dataset ds = plies::simulate_dataset(cfg, opt);    // ~19k labelled readings
//
//   // One grasp for a given actual contact (the grasp-policy module):
//   plies::GraspSpec g;  g.cloth = "white_towel";  g.layers_pinched = 2;
//   plies::Rng rng(plies::derive_seed(seed, trial));
//   plies::EpisodeSignal s = plies::simulate_grasp(cfg, g, rng);
//   // s.readings [n, 15], s.grasp_begin .. s.grasp_end = the labelled grasp
//
// Dimension letters: n readings of one episode, C = 15 channels
// (m0_x, m0_y, m0_z, ..., m4_z; chips 0..4 = center, top, right, bottom, left).
// Units: magnetic flux in microtesla (uT), lengths in mm, forces in N, time in s.
#pragma once

#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include "src/dataset.hpp"
#include "src/rng.hpp"

namespace plies {

inline constexpr int kSimChips = 5;
inline constexpr int kSimChannels = 3 * kSimChips;

// One cloth's physical parameters (a cloths.json entry; meaning and units in
// docs/simulator.md). A new cloth is a new entry, never code.
struct Cloth {
  std::string name, description;
  double layer_thickness_mm = 4.0;   // uncompressed thickness of one layer
  double thickness_cv = 0.08;        // per-layer, per-episode relative spread of thickness
  double min_thickness_mm = 1.0;     // thickness at "infinite" pressure (fibres packed)
  double compression_kpa = 6.0;      // pressure halving the compressible thickness
  double creep = 0.08;               // fraction of the thickness lost by viscoelastic creep
  double creep_tau_s = 0.4;          // creep time constant (one layer; grows with layers)
  double friction = 0.6;             // static skin-cloth friction coefficient
  double shear_stiffness_n_mm = 2.0; // tangential stiffness of one layer (N/mm)
  double texture_wavelength_mm = 1.2;// period of the surface texture (weave, loops)
  double texture_amplitude = 0.08;   // relative friction modulation by the texture
  double edge_stagger_mm = 0.6;      // spread of the folded edges of successive layers
  double damping = 0.25;             // added damping ratio of the closing per layer
  // Appearance: the camera's only (datasets/camera.hpp; the skin never sees it).
  std::array<double, 3> colour_rgb{128, 128, 128};   // base colour, sRGB 0..255
  std::array<double, 3> pattern_rgb{128, 128, 128};  // a print's second colour (texture "print")
  std::string texture = "terry";     // terry (pile loops), weave (crossing threads), print (a motif on a weave)
  double texture_contrast = 0.3;     // relative brightness spread of the texture
  double pattern_period_mm = 10.0;   // print: period of the motif
  double sheen = 0.1;                // 0 matte .. 1 shiny: highlight along the layers' tops and folds
};

// The simulator's configuration: the cloth table. Sensor constants are
// compiled in (docs/simulator.md) and vary per sensor instance.
struct SimConfig {
  std::vector<Cloth> cloths;
  std::string path;  // where the table came from
  // The cloth of that name; throws plies::UsageError listing the known names.
  const Cloth& cloth(const std::string& name) const;
};

// The cloth table built in: datasets/cloths.json's text at build time.
const char* builtin_cloths_json();
// "": the built-in table (what --cloths defaults to).
std::string default_cloths_path();
// Reads and checks a cloth table ("" = the built-in one). Throws plies::Error
// naming the file, the cloth and the field on any problem.
SimConfig load_sim_config(const std::string& path = default_cloths_path());

// The actual contact of one grasp (what the robot really did). Defaults are
// a nominal gray-towel grasp of one layer.
struct GraspSpec {
  std::string cloth = "gray_towel";
  int layers_pinched = 1;            // 0 = the fingertips touch each other
  double approach_height_mm = 0.0;   // offset from the nominal height, +-2 mm in data collection
  double edge_depth_mm = 0.75;       // where the stack's folded edges sit, 0 .. 1.5 mm
  double squeeze_scale = 1.0;        // force limit relative to nominal (kSqueezeForceN)
  int sensor_instance = 0;           // which physical board + skin (fixes baselines, gains)
  double rate_hz = 400.0;
  double approach_s = 2.0;           // no-contact approach before the close starts
  double grasp_s = 0.875;            // labelled grasp (350 readings at 400 Hz)
  double release_s = 1.0;            // release and retreat after the grasp
  double lift_mm_s = 1.5;            // tangential pull of the cloth during the grasp (lift)
  // How long the squeeze takes to sweep a thick stack's top fold distally
  // (time constant, s after contact). 0: swept by the time the tips meet,
  // the default; > 0: the skin feels the fold leave during the grasp.
  double sweep_tau_s = 0.0;
  double session_time_s = 0.0;       // time since the session start (drift, temperature)
  uint64_t session_seed = 0;         // fixes the session's slow drift and temperature course
  // Layers in the whole stack; those not pinched lie below the lower finger.
  // Only the camera sees them (EpisodeGeometry::below_mm), never the skin.
  // 0: layers_pinched + 3.
  int stack_layers = 0;
};

// What a camera beside the gripper would see of one grasp: the simulator's
// own geometry, per reading where it moves. Side view: u along the finger
// (mm, +u distal, towards the stack: the skin's y), z up from the
// undeformed skin surface of the lower finger. datasets/camera.hpp renders it.
// Letters: n readings, L pinched layers, M layers below the lower finger.
struct EpisodeGeometry {
  // Per reading [n]:
  std::vector<float> gap_mm;   // tip separation at the upper pad's apex: 20 mm open, the uncompressed stack at
                               // contact, then the solved gap under load (< 0: bare tips press into the skin)
  std::vector<float> swept;    // how much of the folds' sweep has run (0 .. 1): fold_l = fold_start + swept x retreat
  std::vector<float> pull_mm;  // how far the grasp's pull (the lift) has moved the gripper and the pinched layers
  // Per pinched layer [L], layer 0 on the skin, layer L-1 under the upper tip (the stack's top):
  std::vector<double> layer_mm;         // uncompressed thickness
  std::vector<double> fold_start_mm;    // fold position u before the sweep; the layer covers u >= fold
  std::vector<double> fold_retreat_mm;  // how far the squeeze sweeps that fold distally in the end
  // The rest of the stack, below the lower finger [M], top first; folds at the stack's edge:
  std::vector<double> below_mm, below_fold_mm;
  double min_layer_mm = 1.0;        // the cloth's thickness at "infinite" pressure (the renderer's compression law)
  double skin_thickness_mm = 2.5;   // this board's skin
  double pad_u_mm = 0, pad_tilt = 0;  // upper pad apex along u (the contact centre's y) and its tilt (rad)
  double approach_height_mm = 0, edge_depth_mm = 0;
  double t_close = 0, t_contact = 0, t_grasp = 0, t_release = 0;  // s since the episode start
  double fold_mm(std::size_t layer, std::size_t reading) const {
    return fold_start_mm[layer] + double(swept[reading]) * fold_retreat_mm[layer];
  }
  // A layer is between the pads while its fold lies on the skin (u <= its
  // distal edge): the contact model's own test (docs/simulator.md).
  bool between_pads(std::size_t layer, std::size_t reading) const;
};

// The readings of one simulated episode.
struct EpisodeSignal {
  std::vector<float> readings;      // [n, 15] uT
  std::vector<double> timestamps;   // [n] s since the episode start
  std::size_t grasp_begin = 0;      // first labelled reading
  std::size_t grasp_end = 0;        // one past the last labelled reading
  std::vector<float> force_n;       // [n] normal force between the tips
  std::vector<float> shear_n;       // [n] tangential force on the skin
  double squeeze_force_n = 0.0;     // the force limit of this grasp
  // Ground truth of what the skin can feel: pinched layers that cover at
  // least one skin cell once the sweep is done. Below layers_pinched when a
  // thick stack's top layer was swept distally past the skin
  // (docs/simulator.md, folded edges).
  int layers_on_skin = 0;
  // What a final lift would carry: the layers whose fold is still between
  // the pads when the labelled grasp ends. A swept layer has left the pinch,
  // so the closing dynamics, creep and pull are those of the layers held, and
  // simulate_dataset labels the episode with this count. Equal to
  // layers_on_skin unless a timed sweep (sweep_tau_s > 0) is still running.
  int layers_held = 0;
  EpisodeGeometry geometry;  // what a camera would see (datasets/camera.hpp)
  std::size_t size() const { return timestamps.size(); }
};

// Synthesises one episode (approach, close, grasp, release) for `spec`.
// Deterministic in (spec, rng state). Throws plies::UsageError for an unknown
// cloth or an out-of-range spec.
EpisodeSignal simulate_grasp(const SimConfig& cfg, const GraspSpec& spec, Rng& rng);

// Nominal force limit of the compliant squeeze at squeeze_scale 1.
inline constexpr double kSqueezeForceN = 3.0;

// The simulated webcam (datasets/camera.hpp renders; declared here so that
// SimOptions can ask for it). Everything in pixels scales with `width`.
struct CameraOptions {
  int width = 640;          // frame width; height = width * 3 / 4
  double fps = 0;           // 0: rate_hz / 7.5 (the reference had 7-8x fewer frames than readings)
  bool vary = true;         // per-episode lighting, white balance, pose, blur, noise, JPEG quality (false: nominal camera)
  bool keep_images = true;  // fill RenderedFrames::images (false: only the encoded files, what a dataset stores)
  int height() const { return width * 3 / 4; }
  int crop() const { return int(std::lround(360.0 * width / 640.0)); }  // the reference's 360 x 360 at 640
  double sensor_x() const { return 0.5 * width; }                        // the nominal sensor pixel (crop centre)
  double sensor_y() const { return 0.5 * height(); }
  double frame_rate(double rate_hz) const { return fps > 0 ? fps : rate_hz / 7.5; }
};
// plies::UsageError naming --camera-width or --camera-fps.
void check_camera_options(const CameraOptions& cam, double rate_hz);

// What `plies simulate` asks for.
struct SimOptions {
  std::string cloth = "gray_towel";
  std::vector<int> layers = {0, 1, 2, 3};  // classes, in this order (indices 0..K-1)
  int episodes_per_class = 0;              // > 0: this many per class
  long long readings = 0;                  // > 0: enough episodes for this many readings in total
  // Neither: the reference work's scale, kDefaultEpisodes per layer count.
  double rate_hz = 400.0;
  uint64_t seed = 1;
  int sensor_instances = 1;  // episodes cycle over boards 0 .. n-1
  double sweep_tau_s = 0.0;  // GraspSpec::sweep_tau_s of every episode
  int threads = 0;           // 0 = hardware_concurrency
  bool progress = true;
  std::string command;       // recorded in Dataset::source after "simulated: "
  bool camera = false;       // also render the webcam's frames of every labelled grasp (Dataset::frames)
  CameraOptions camera_options;
};

// Default episodes per layer count 0..3 (far more class-0 readings, ~19k
// labelled readings in all, like the reference data set).
inline constexpr int kDefaultEpisodes[4] = {20, 12, 11, 11};

// Checks `opt` (plies::UsageError naming the option), plans the episodes and
// simulates them in parallel. Output is identical for any thread count.
// Labels follow what a final lift would carry: an episode whose top layer
// was swept out of the pinch is labelled with EpisodeSignal::layers_held;
// the planned pinch stays in the `layers` column. A held count that
// opt.layers lacks gets a class after the requested ones.
Dataset simulate_dataset(const SimConfig& cfg, const SimOptions& opt);

// Episodes of a simulated data set whose label differs from the planned
// pinch (the `layers` column): the relabelled swept grasps. 0 for other data.
std::size_t count_relabelled(const Dataset& ds);

}  // namespace plies
