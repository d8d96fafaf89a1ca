// The ReSkin + cloth-grasp simulator: determinism, physical sanity, the data
// set it writes, and the CLI's handling of bad arguments.
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <numeric>

#include <nlohmann/json.hpp>

#include "datasets/sim_physics.hpp"
#include "datasets/simulator.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"

namespace fs = std::filesystem;
using namespace plies;

namespace {

const SimConfig& config() {
  static const SimConfig cfg = load_sim_config();
  return cfg;
}

fs::path temp_dir() {
  auto d = fs::temp_directory_path() / ("plies_test_sim_" + std::to_string(::getpid()));
  fs::create_directories(d);
  return d;
}

SimOptions small_options(uint64_t seed) {
  SimOptions o;
  o.seed = seed;
  o.episodes_per_class = 2;
  o.progress = false;
  return o;
}

// Mean over readings [b, e) of channel block `chip` (3 channels) as a vector.
std::array<double, 3> chip_mean(const EpisodeSignal& s, std::size_t b, std::size_t e, int chip) {
  std::array<double, 3> m{};
  for (std::size_t i = b; i < e; ++i)
    for (int a = 0; a < 3; ++a) m[a] += s.readings[i * kSimChannels + chip * 3 + a] / double(e - b);
  return m;
}

// Per-chip |B(grasp) - B(approach)| (uT): the contact-induced change.
std::array<double, 5> contact_change(const EpisodeSignal& s) {
  std::array<double, 5> d{};
  const std::size_t nb = std::min<std::size_t>(200, s.grasp_begin / 2);
  for (int k = 0; k < 5; ++k) {
    const auto b0 = chip_mean(s, 0, nb, k), b1 = chip_mean(s, s.grasp_begin, s.grasp_end, k);
    d[k] = std::hypot(b1[0] - b0[0], b1[1] - b0[1], b1[2] - b0[2]);
  }
  return d;
}

EpisodeSignal grasp(int layers, double squeeze = 1.0, uint64_t seed = 7, const std::string& cloth = "gray_towel") {
  GraspSpec g;
  g.cloth = cloth;
  g.layers_pinched = layers;
  g.squeeze_scale = squeeze;
  Rng rng(seed);
  return simulate_grasp(config(), g, rng);
}

// Runs the plies binary; returns exit status and combined output.
std::pair<int, std::string> run_plies(const std::string& args) {
  const std::string cmd = std::string(PLIES_BINARY_DIR) + "/plies " + args + " 2>&1";
  FILE* p = ::popen(cmd.c_str(), "r");
  if (!p) return {-1, "popen failed"};
  std::string out;
  char buf[512];
  while (std::fgets(buf, sizeof buf, p)) out += buf;
  const int st = ::pclose(p);
  return {WIFEXITED(st) ? WEXITSTATUS(st) : -1, out};
}

}  // namespace

// ---- configuration -------------------------------------------------------------

TEST(SimConfig, ShippedTableHasTheReferenceCloths) {
  for (const char* name : {"gray_towel", "white_towel", "patterned_cloth"}) {
    const Cloth& c = config().cloth(name);
    EXPECT_GE(c.layer_thickness_mm, 3.0) << name;  // REFERENCE.md: cloths are 3-5 mm thick
    EXPECT_LE(c.layer_thickness_mm, 5.0) << name;
  }
  EXPECT_THROW(config().cloth("silk"), UsageError);
}

TEST(SimConfig, BadTableNamesFileClothAndField) {
  const auto p = (temp_dir() / "cloths.json").string();
  {
    std::ofstream(p) << R"({"cloths": [{"name": "x", "layer_thickness_mm": 3, "fluffiness": 2}]})";
  }
  try {
    load_sim_config(p);
    FAIL() << "no error for an unknown field";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find(p), std::string::npos) << m;
    EXPECT_NE(m.find("'x'"), std::string::npos) << m;
    EXPECT_NE(m.find("fluffiness"), std::string::npos) << m;
  }
  { std::ofstream(p) << R"({"cloths": [{"name": "x", "friction": -1}]})"; }
  EXPECT_THROW(load_sim_config(p), Error);
  // The value and the range as given, not std::to_string's 309 digits for 1e308.
  { std::ofstream(p) << R"({"cloths": [{"name": "x", "friction": 1e308}]})"; }
  try {
    load_sim_config(p);
    FAIL() << "no error for friction 1e308";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), p + ": cloth 'x': \"friction\" = 1e+308 outside [0.05, 3]");
  }
  { std::ofstream(p) << "{not json"; }
  EXPECT_THROW(load_sim_config(p), Error);
  EXPECT_THROW(load_sim_config((temp_dir() / "missing.json").string()), Error);
  // A physical field left out is refused, not filled in with a default (the
  // shipped gray_towel without its friction simulated another cloth).
  nlohmann::json table = nlohmann::json::parse(builtin_cloths_json());
  nlohmann::json towel = table["cloths"][0];
  towel.erase("friction");
  { std::ofstream(p) << nlohmann::json{{"cloths", {towel}}}.dump(); }
  try {
    load_sim_config(p);
    FAIL() << "no error for a missing field";
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), p + ": cloth '" + towel["name"].get<std::string>() +
                                         "': \"friction\" is missing (every physical field is required; "
                                         "docs/simulator.md)");
  }
  // The appearance fields stay optional.
  for (const char* look : {"texture", "texture_contrast", "colour_rgb", "pattern_rgb", "sheen", "pattern_period_mm"})
    towel.erase(look);
  towel["friction"] = 0.6;
  { std::ofstream(p) << nlohmann::json{{"cloths", {towel}}}.dump(); }
  EXPECT_NO_THROW(load_sim_config(p));
}

// ---- determinism ------------------------------------------------------------------

TEST(SimDeterminism, SameSeedSameReadingsWhateverTheThreadCount) {
  SimOptions a = small_options(42), b = small_options(42);
  a.threads = 1;
  b.threads = 3;
  const Dataset da = simulate_dataset(config(), a), db = simulate_dataset(config(), b);
  EXPECT_EQ(da.readings, db.readings);
  EXPECT_EQ(da.labels, db.labels);
  EXPECT_EQ(da.reading_labels, db.reading_labels);
  EXPECT_EQ(da.timestamps, db.timestamps);
  const Dataset dc = simulate_dataset(config(), small_options(43));
  EXPECT_NE(da.readings, dc.readings);
}

TEST(SimDeterminism, SameGraspSpecAndRngStateSameSignal) {
  const auto s1 = grasp(2, 1.0, 99), s2 = grasp(2, 1.0, 99), s3 = grasp(2, 1.0, 100);
  EXPECT_EQ(s1.readings, s2.readings);
  EXPECT_NE(s1.readings, s3.readings);
}

// ---- physical sanity ------------------------------------------------------------------

TEST(SimPhysics, NoContactIsBaselinePlusNoise) {
  const auto s = grasp(1);
  // The first 0.5 s: the approach, no contact. Per channel: white noise of a
  // few uT (eflesh: 1.4-5.2 uT) on a baseline of hundreds to ~10^4 uT.
  const std::size_t n = 200;
  double max_sd = 0, max_abs = 0;
  for (int c = 0; c < kSimChannels; ++c) {
    double m = 0, v = 0;
    for (std::size_t i = 0; i < n; ++i) m += s.readings[i * kSimChannels + c] / double(n);
    for (std::size_t i = 0; i < n; ++i) v += std::pow(s.readings[i * kSimChannels + c] - m, 2) / double(n);
    // Exclude the slow pose-dependent ambient change by differencing neighbours.
    double dv = 0;
    for (std::size_t i = 1; i < n; ++i)
      dv += std::pow(s.readings[i * kSimChannels + c] - s.readings[(i - 1) * kSimChannels + c], 2) / double(n - 1);
    const double white_sd = std::sqrt(dv / 2.0);
    EXPECT_GT(white_sd, 1.0) << "channel " << c;
    EXPECT_LT(white_sd, 8.0) << "channel " << c;
    max_sd = std::max(max_sd, std::sqrt(v));
    max_abs = std::max(max_abs, std::abs(m));
  }
  EXPECT_LT(max_sd, 30.0);  // noise + spikes + a little ambient change, no contact signal
  EXPECT_GT(max_abs, 5000.0);  // Bz baselines sit near 10^4 uT
  for (std::size_t i = 0; i < n; ++i) EXPECT_EQ(s.force_n[i], 0.0f);
  // And the contact changes the field by far more than the noise.
  const auto d = contact_change(s);
  EXPECT_GT(*std::max_element(d.begin(), d.end()), 100.0);
}

TEST(SimPhysics, MoreSqueezeGivesALargerFieldChange) {
  for (int layers : {0, 1, 2}) {
    const auto soft = contact_change(grasp(layers, 0.5)), hard = contact_change(grasp(layers, 1.5));
    const double s = std::accumulate(soft.begin(), soft.end(), 0.0), h = std::accumulate(hard.begin(), hard.end(), 0.0);
    EXPECT_GT(h, 1.15 * s) << layers << " layers";
  }
}

TEST(SimPhysics, ClothSpreadsTheLoadThatBareTipsConcentrate) {
  // Class 0 (tips touch): a stiff, concentrated contact over the center chip.
  // Cloth cushions and spreads the same squeeze: the center's share falls.
  auto center_share = [](const std::array<double, 5>& d) { return d[0] / std::accumulate(d.begin(), d.end(), 0.0); };
  const double bare = center_share(contact_change(grasp(0)));
  for (int layers : {1, 2, 3}) {
    double share = 0;
    for (uint64_t seed = 1; seed <= 3; ++seed) share += center_share(contact_change(grasp(layers, 1.0, seed))) / 3;
    EXPECT_LT(share, bare - 0.1) << layers << " layers";
  }
  // The center change itself falls with every layer (a thicker cushion).
  double prev = 1e9;
  for (int layers : {0, 1, 2, 3}) {
    double c = 0;
    for (uint64_t seed = 1; seed <= 4; ++seed) c += contact_change(grasp(layers, 1.0, seed))[0] / 4;
    EXPECT_LT(c, prev) << layers << " layers";
    prev = c;
  }
}

TEST(SimPhysics, GraspCarriesTimeStructure) {
  // Creep and the pull change a cloth grasp's reading over the grasp: its last
  // 50 readings differ from its first 50 by far more than the noise.
  const auto s = grasp(2);
  const auto a = chip_mean(s, s.grasp_begin, s.grasp_begin + 50, 0);
  const auto b = chip_mean(s, s.grasp_end - 50, s.grasp_end, 0);
  EXPECT_GT(std::hypot(a[0] - b[0], a[1] - b[1], a[2] - b[2]), 10.0);
  // The force settles at the squeeze force with the close's transient first.
  EXPECT_GT(s.force_n[s.grasp_end - 1], 0.5 * s.squeeze_force_n);
  EXPECT_EQ(s.force_n.back(), 0.0f);  // released
}

TEST(SimPhysics, TimedSweepShowsTheFoldLeavingDuringTheGrasp) {
  // A 3-layer grasp whose top fold ends up swept past the skin.
  GraspSpec g;
  g.layers_pinched = 3;
  uint64_t seed = 1;
  for (;; ++seed) {
    Rng rng(seed);
    if (simulate_grasp(config(), g, rng).layers_on_skin < 3) break;
    ASSERT_LT(seed, 500u) << "no swept 3-layer grasp found";
  }
  Rng r0(seed), r1(seed);
  const EpisodeSignal at_contact = simulate_grasp(config(), g, r0);
  g.sweep_tau_s = 0.15;
  const EpisodeSignal timed = simulate_grasp(config(), g, r1);
  // Same draws: identical before contact, and the same ground truth. Swept
  // by contact, the layer was never pinched: the tips closed on two layers
  // and met them later (a thinner stack), so the untimed episode is longer.
  EXPECT_EQ(timed.layers_on_skin, at_contact.layers_on_skin);
  EXPECT_EQ(timed.layers_held, at_contact.layers_held);
  EXPECT_EQ(at_contact.layers_held, at_contact.layers_on_skin);
  EXPECT_GT(at_contact.geometry.t_contact, timed.geometry.t_contact);
  EXPECT_EQ(at_contact.size() - at_contact.grasp_begin, timed.size() - timed.grasp_begin);
  for (std::size_t i = 0; i < 200 * kSimChannels; ++i) ASSERT_EQ(timed.readings[i], at_contact.readings[i]) << i;
  // The distal chip (1, +y) still feels the third layer at grasp onset, and
  // by the grasp's end the two nearly agree (the sweep is done; what is left
  // is the creep and pull of a stack that was three layers at contact).
  // Readings are compared grasp-aligned.
  const std::size_t shift = at_contact.grasp_begin - timed.grasp_begin;
  auto gap = [&](std::size_t b, std::size_t e) {
    const auto a = chip_mean(timed, b, e, 1), c = chip_mean(at_contact, b + shift, e + shift, 1);
    return std::hypot(a[0] - c[0], a[1] - c[1], a[2] - c[2]);
  };
  const double early = gap(timed.grasp_begin, timed.grasp_begin + 20);
  const double late = gap(timed.grasp_end - 50, timed.grasp_end);
  std::printf("distal chip, timed vs untimed sweep: %.1f uT over the first 20 grasp readings, %.1f uT over the last 50\n",
              early, late);
  EXPECT_GT(early, 20.0);
  EXPECT_LT(late, 0.3 * early);  // seed 1: 96.7 and 17.7 uT
  // Out of range: a usage error.
  g.sweep_tau_s = -0.1;
  Rng r2(seed);
  EXPECT_THROW(simulate_grasp(config(), g, r2), UsageError);
}

// ---- the data set ---------------------------------------------------------------------

TEST(SimDataset, DefaultMatchesTheReferenceScaleAndLabelsEverything) {
  SimOptions o;
  o.progress = false;
  const Dataset ds = simulate_dataset(config(), o);
  ASSERT_EQ(ds.num_classes(), 4u);
  EXPECT_EQ(ds.classes, (std::vector<std::string>{"0 layers", "1 layer", "2 layers", "3 layers"}));
  EXPECT_EQ(ds.num_channels(), 15u);
  EXPECT_EQ(ds.channels.front(), "m0_x");
  EXPECT_EQ(ds.channels.back(), "m4_z");
  EXPECT_TRUE(ds.is_simulated());
  const auto counts = count_classes(ds);
  // Planned: 20 / 12 / 11 / 11 (the `layers` column). Labelled: what a lift
  // would carry, so the 3-layer grasps whose top layer was swept past the
  // skin count as 2 layers (seed 1: 4 of 11).
  std::array<std::size_t, 4> planned{};
  for (double l : ds.meta("layers")->numbers) ++planned[std::size_t(l)];
  EXPECT_EQ(planned, (std::array<std::size_t, 4>{20, 12, 11, 11}));
  const std::size_t relabelled = count_relabelled(ds);
  EXPECT_EQ(relabelled, 4u);
  EXPECT_EQ(counts.episodes, (std::vector<std::size_t>{20, 12, 11 + relabelled, 11 - relabelled}));
  std::size_t labelled = 0;
  for (auto n : counts.readings) labelled += n;
  EXPECT_NEAR(double(labelled), 18838.0, 600.0);  // REFERENCE.md: 18,838 readings
  EXPECT_GT(counts.readings[0], counts.readings[1] + counts.readings[2] / 2);
  // Per episode: approach and release unlabelled, one contiguous grasp of ~350 readings.
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
    const auto b = std::size_t(ds.episode_offsets[e]), n = ds.episode_length(e);
    EXPECT_EQ(ds.reading_labels[b], kUnlabelled);
    EXPECT_EQ(ds.reading_labels[b + n - 1], kUnlabelled);
    std::size_t lab = 0;
    for (std::size_t i = b; i < b + n; ++i) {
      if (ds.reading_labels[i] >= 0) {
        EXPECT_EQ(ds.reading_labels[i], ds.labels[e]);
      }
      lab += ds.reading_labels[i] >= 0;
    }
    EXPECT_NEAR(double(lab), 350.0, 12.0);
    EXPECT_EQ(ds.timestamps[b], 0.0);
  }
  for (const char* m : {"cloth", "layers", "approach_height_mm", "edge_depth_mm", "squeeze_force_n",
                        "layers_on_skin", "layers_held", "stack_layers", "sensor_instance", "seed"})
    ASSERT_NE(ds.meta(m), nullptr) << m;
  for (double h : ds.meta("approach_height_mm")->numbers) EXPECT_LE(std::abs(h), 2.0);
  // What the skin can feel: never more than is pinched, every layer of a
  // thin stack, and some 3-layer grasps whose top layer was swept past it.
  const auto& pinched = ds.meta("layers")->numbers;
  const auto& felt = ds.meta("layers_on_skin")->numbers;
  const auto& held = ds.meta("layers_held")->numbers;
  const auto& stack = ds.meta("stack_layers")->numbers;
  int swept = 0;
  for (std::size_t e = 0; e < pinched.size(); ++e) {
    EXPECT_LE(felt[e], pinched[e]);
    EXPECT_EQ(held[e], felt[e]);  // no timed sweep: held = on the skin
    if (pinched[e] <= 1) {
      EXPECT_EQ(felt[e], pinched[e]);
    }
    swept += pinched[e] == 3 && felt[e] < 3;
    // The label is what is held; 2 to 4 layers lie below the finger.
    EXPECT_EQ(ds.classes[std::size_t(ds.labels[e])], std::to_string(int(held[e])) + (held[e] == 1 ? " layer" : " layers"));
    EXPECT_GE(stack[e] - pinched[e], 2.0);
    EXPECT_LE(stack[e] - pinched[e], 4.0);
  }
  EXPECT_EQ(swept, int(relabelled));
}

TEST(SimDataset, LayerSubsetAndReadingCount) {
  SimOptions o;
  o.progress = false;
  o.layers = {2, 0};
  o.readings = 30000;
  const Dataset ds = simulate_dataset(config(), o);
  EXPECT_EQ(ds.classes, (std::vector<std::string>{"2 layers", "0 layers"}));
  EXPECT_GE(ds.num_readings(), 30000u);
  EXPECT_LT(ds.num_readings(), 30000u + 2500u);  // the shortest prefix reaching it
  const auto* layers = ds.meta("layers");
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) EXPECT_EQ(layers->numbers[e], ds.labels[e] == 0 ? 2.0 : 0.0);
}

// A held count that --layers did not ask for gets a class after the asked ones.
TEST(SimDataset, HeldCountsOutsideTheRequestedLayersGetAClassAfterThem) {
  SimOptions o = small_options(1);
  o.layers = {3};
  o.episodes_per_class = 8;
  const Dataset ds = simulate_dataset(config(), o);
  ASSERT_GT(count_relabelled(ds), 0u);
  EXPECT_EQ(ds.classes, (std::vector<std::string>{"3 layers", "2 layers"}));
  const auto& held = ds.meta("layers_held")->numbers;
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
    EXPECT_EQ(ds.labels[e], held[e] == 3 ? 0 : 1);
    EXPECT_EQ(ds.meta("layers")->numbers[e], 3.0);
  }
}

TEST(SimDataset, BadOptionsAreUsageErrors) {
  SimOptions o = small_options(1);
  o.cloth = "velvet";
  EXPECT_THROW(simulate_dataset(config(), o), UsageError);
  o = small_options(1);
  o.episodes_per_class = -1;
  EXPECT_THROW(simulate_dataset(config(), o), UsageError);
  o = small_options(1);
  o.layers = {1, 1};
  EXPECT_THROW(simulate_dataset(config(), o), UsageError);
  GraspSpec g;
  g.layers_pinched = -1;
  Rng rng(1);
  EXPECT_THROW(simulate_grasp(config(), g, rng), UsageError);
}

// ---- the CLI --------------------------------------------------------------------------

TEST(SimCli, WritesAReadableSimulatedDataset) {
  const auto out = (temp_dir() / "cli.h5").string();
  const auto [rc, text] = run_plies("simulate --episodes-per-class 1 --seed 5 -q -o " + out);
  ASSERT_EQ(rc, 0) << text;
  const Dataset ds = read_dataset(out);
  EXPECT_EQ(ds.num_episodes(), 4u);
  EXPECT_EQ(ds.source.rfind("simulated: plies simulate --cloth gray_towel --seed 5", 0), 0u) << ds.source;
  EXPECT_EQ(ds.meta("cloth")->texts[0], "gray_towel");
  // A timed sweep is part of the recorded command.
  const auto [rc2, text2] = run_plies("simulate --episodes-per-class 1 --seed 5 --sweep-tau 0.15 -q -o " + out);
  ASSERT_EQ(rc2, 0) << text2;
  EXPECT_NE(read_dataset(out).source.find(" --sweep-tau 0.15"), std::string::npos);
}

TEST(SimCli, BadArgumentsGiveOneLineAndExit2) {
  const auto out = (temp_dir() / "never.h5").string();
  struct Case {
    std::string args, needle;
  };
  const Case cases[] = {
      {"--cloth velvet", "unknown cloth 'velvet'"},
      {"--episodes-per-class -3", "--episodes-per-class"},
      {"--episodes-per-class 0", "--episodes-per-class"},
      {"--readings -5", "--readings"},
      {"--layers 0,9", "--layers"},
      {"--episodes-per-class 2 --readings 100", "readings"},
      {"--rate 0", "--rate"},
      {"--sweep-tau -1", "--sweep-tau"},
      {"--sweep-tau nan", "--sweep-tau must be in [0, 10] s, got nan"},  // JSON's dump had said 'null'
  };
  for (const auto& c : cases) {
    const auto [rc, text] = run_plies("simulate " + c.args + " -q -o " + out);
    EXPECT_EQ(rc, 2) << c.args << ": " << text;
    EXPECT_EQ(std::count(text.begin(), text.end(), '\n'), 1) << c.args << ": " << text;
    EXPECT_NE(text.find(c.needle), std::string::npos) << c.args << ": " << text;
  }
  EXPECT_FALSE(fs::exists(out));
  // A broken cloth table is a runtime failure: exit 1, naming the file.
  const auto bad = (temp_dir() / "bad_cloths.json").string();
  { std::ofstream(bad) << "[]"; }
  const auto [rc, text] = run_plies("simulate --cloths " + bad + " -q -o " + out);
  EXPECT_EQ(rc, 1) << text;
  EXPECT_NE(text.find(bad), std::string::npos) << text;
}
