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
};

// The simulator's configuration: the cloth table. Sensor constants are
// compiled in (docs/simulator.md) and vary per sensor instance.
struct SimConfig {
  std::vector<Cloth> cloths;
  std::string path;  // where the table came from
  // The cloth of that name; throws plies::UsageError listing the known names.
  const Cloth& cloth(const std::string& name) const;
};

// The cloth table compiled in (PLIES_CLOTHS_JSON = datasets/cloths.json).
std::string default_cloths_path();
// Reads and checks a cloth table. Throws plies::Error naming the file, the
// cloth and the field on any problem.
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
  // least one skin cell. Below layers_pinched when a thick stack's top
  // layer was swept distally past the skin (docs/simulator.md, folded edges).
  int layers_on_skin = 0;
  std::size_t size() const { return timestamps.size(); }
};

// Synthesises one episode (approach, close, grasp, release) for `spec`.
// Deterministic in (spec, rng state). Throws plies::UsageError for an unknown
// cloth or an out-of-range spec.
EpisodeSignal simulate_grasp(const SimConfig& cfg, const GraspSpec& spec, Rng& rng);

// Nominal force limit of the compliant squeeze at squeeze_scale 1.
inline constexpr double kSqueezeForceN = 3.0;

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
};

// Default episodes per layer count 0..3 (far more class-0 readings, ~19k
// labelled readings in all, like the reference data set).
inline constexpr int kDefaultEpisodes[4] = {20, 12, 11, 11};

// Checks `opt` (plies::UsageError naming the option), plans the episodes and
// simulates them in parallel. Output is identical for any thread count.
Dataset simulate_dataset(const SimConfig& cfg, const SimOptions& opt);

}  // namespace plies
