// The simulator's front half: the cloth table (cloths.json), planning the
// episodes of a data set, running them in parallel and assembling the Dataset.
// The physics of one grasp is in sim_physics.cpp.
#include "datasets/simulator.hpp"

#include "datasets/camera.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>
#include <set>
#include <thread>

#include "src/error.hpp"
#include "src/number_text.hpp"
#include "src/progress.hpp"

namespace plies {

const char* builtin_cloths_json() {
  return
#include "cloths_builtin.inc"
      ;
}

std::string default_cloths_path() { return ""; }

const Cloth& SimConfig::cloth(const std::string& name) const {
  for (const auto& c : cloths)
    if (c.name == name) return c;
  std::string known;
  for (const auto& c : cloths) known += (known.empty() ? "" : ", ") + c.name;
  throw UsageError("unknown cloth '" + name + "' (known: " + known + "; table " + path + ")");
}

SimConfig load_sim_config(const std::string& file) {
  const bool builtin = file.empty();
  const std::string path = builtin ? std::string("datasets/cloths.json (built into plies)") : file;
  nlohmann::json j;
  try {
    if (builtin) {
      j = nlohmann::json::parse(builtin_cloths_json());
    } else {
      std::ifstream f(file);
      if (!f) throw Error(path + ": cannot open the cloth table");
      j = nlohmann::json::parse(f);
    }
  } catch (const nlohmann::json::exception& e) {
    throw Error(path + ": not valid JSON: " + e.what());
  }
  if (!j.is_object() || !j.contains("cloths") || !j["cloths"].is_array() || j["cloths"].empty())
    throw Error(path + ": expected an object with a non-empty array \"cloths\"");
  SimConfig cfg;
  cfg.path = path;
  for (std::size_t i = 0; i < j["cloths"].size(); ++i) {
    const auto& e = j["cloths"][i];
    const std::string where = path + ": cloths[" + std::to_string(i) + "]";
    if (!e.is_object() || !e.contains("name") || !e["name"].is_string() || e["name"].get<std::string>().empty())
      throw Error(where + ": expected an object with a non-empty string \"name\"");
    Cloth c;
    c.name = e["name"].get<std::string>();
    const std::string at = path + ": cloth '" + c.name + "'";
    struct Field {
      const char* key;
      double* dst;
      double lo, hi;
      bool required;  // the physics' fields: a default would simulate a cloth nobody described
    };
    const Field fields[] = {
        {"layer_thickness_mm", &c.layer_thickness_mm, 0.1, 20, true},
        {"thickness_cv", &c.thickness_cv, 0, 0.5, true},
        {"min_thickness_mm", &c.min_thickness_mm, 0.01, 20, true},
        {"compression_kpa", &c.compression_kpa, 0.1, 1000, true},
        {"creep", &c.creep, 0, 0.5, true},
        {"creep_tau_s", &c.creep_tau_s, 0.01, 100, true},
        {"friction", &c.friction, 0.05, 3, true},
        {"shear_stiffness_n_mm", &c.shear_stiffness_n_mm, 0.01, 100, true},
        {"texture_wavelength_mm", &c.texture_wavelength_mm, 0.05, 50, true},
        {"texture_amplitude", &c.texture_amplitude, 0, 0.5, true},
        {"edge_stagger_mm", &c.edge_stagger_mm, 0, 5, true},
        {"damping", &c.damping, 0, 5, true},
        {"texture_contrast", &c.texture_contrast, 0, 1, false},
        {"pattern_period_mm", &c.pattern_period_mm, 0.5, 200, false},
        {"sheen", &c.sheen, 0, 1, false},
    };
    for (auto it = e.begin(); it != e.end(); ++it) {
      if (it.key() == "name") continue;
      if (it.key() == "description") {
        if (!it->is_string()) throw Error(at + ": \"description\" must be a string");
        c.description = it->get<std::string>();
        continue;
      }
      if (it.key() == "texture") {
        const char* kinds[] = {"terry", "weave", "print"};
        if (!it->is_string() || std::find(std::begin(kinds), std::end(kinds), it->get<std::string>()) == std::end(kinds))
          throw Error(at + ": \"texture\" must be one of \"terry\", \"weave\", \"print\", got " + it->dump());
        c.texture = it->get<std::string>();
        continue;
      }
      if (it.key() == "colour_rgb" || it.key() == "pattern_rgb") {
        auto& dst = it.key() == "colour_rgb" ? c.colour_rgb : c.pattern_rgb;
        bool ok = it->is_array() && it->size() == 3;
        for (std::size_t k = 0; ok && k < 3; ++k) ok = (*it)[k].is_number() && (*it)[k].get<double>() >= 0 && (*it)[k].get<double>() <= 255;
        if (!ok) throw Error(at + ": \"" + it.key() + "\" must be [red, green, blue] with each in [0, 255], got " + it->dump());
        for (std::size_t k = 0; k < 3; ++k) dst[k] = (*it)[k].get<double>();
        continue;
      }
      const Field* fd = nullptr;
      for (const auto& fl : fields)
        if (it.key() == fl.key) fd = &fl;
      if (!fd) throw Error(at + ": unknown field \"" + it.key() + "\"");
      if (!it->is_number()) throw Error(at + ": \"" + it.key() + "\" must be a number");
      const double v = it->get<double>();
      if (!(v >= fd->lo && v <= fd->hi))
        throw Error(at + ": \"" + it.key() + "\" = " + number_text(v) + " outside [" + number_text(fd->lo) + ", " +
                    number_text(fd->hi) + "]");
      *fd->dst = v;
    }
    for (const auto& fl : fields)
      if (fl.required && !e.contains(fl.key))
        throw Error(at + ": \"" + fl.key + "\" is missing (every physical field is required; docs/simulator.md)");
    if (c.min_thickness_mm >= c.layer_thickness_mm)
      throw Error(at + ": min_thickness_mm must be below layer_thickness_mm");
    for (const auto& o : cfg.cloths)
      if (o.name == c.name) throw Error(at + ": defined twice");
    cfg.cloths.push_back(c);
  }
  return cfg;
}

namespace {

std::string class_name(int layers) { return std::to_string(layers) + (layers == 1 ? " layer" : " layers"); }

int default_episodes(int layers) { return layers >= 0 && layers < 4 ? kDefaultEpisodes[layers] : kDefaultEpisodes[3]; }

// The per-episode draws of the data-collection protocol (REFERENCE.md):
// approach height uniform in +-2 mm, edge depth up to 1.5 mm, a compliant
// squeeze whose force limit varies by ~12 %, ~350 grasp readings.
GraspSpec plan_episode(const SimOptions& opt, uint64_t episode, int layers) {
  Rng r(derive_seed(opt.seed, episode));
  GraspSpec g;
  g.cloth = opt.cloth;
  g.layers_pinched = layers;
  g.rate_hz = opt.rate_hz;
  g.approach_height_mm = r.uniform(-2.0, 2.0);
  g.edge_depth_mm = r.uniform(0.0, 1.5);
  g.squeeze_scale = std::exp(r.normal(0.0, 0.12));
  g.sensor_instance = int(episode % uint64_t(opt.sensor_instances));
  g.approach_s = r.uniform(1.8, 2.2);
  g.grasp_s = std::round(r.uniform(340.0, 360.0)) / 400.0;
  g.release_s = r.uniform(0.9, 1.1);
  g.lift_mm_s = r.uniform(1.0, 2.0);
  g.sweep_tau_s = opt.sweep_tau_s;
  g.session_time_s = double(episode) * 15.0;  // one grasp + reset every ~15 s
  g.session_seed = derive_seed(opt.seed, 0xD41F7ull);
  // Drawn last, so every draw above is what it always was: 2 to 4 layers
  // below the lower finger whatever the class, so that the stack's height in
  // a camera frame says nothing of the label.
  g.stack_layers = layers + 2 + int(r.below(3));
  return g;
}

void check_options(const SimOptions& opt) {
  if (opt.layers.empty()) throw UsageError("--layers: give at least one layer count");
  std::set<int> seen;
  for (int l : opt.layers) {
    if (l < 0 || l > 6) throw UsageError("--layers: layer counts must be 0..6, got " + std::to_string(l));
    if (!seen.insert(l).second) throw UsageError("--layers: " + std::to_string(l) + " given twice");
  }
  if (opt.episodes_per_class < 0) throw UsageError("--episodes-per-class must be positive, got " + std::to_string(opt.episodes_per_class));
  if (opt.readings < 0) throw UsageError("--readings must be positive, got " + std::to_string(opt.readings));
  if (opt.episodes_per_class > 0 && opt.readings > 0) throw UsageError("give --episodes-per-class or --readings, not both");
  if (opt.readings > 2'000'000'000LL) throw UsageError("--readings: at most 2e9");
  if (opt.episodes_per_class > 1'000'000) throw UsageError("--episodes-per-class: at most 1e6");
  if (!(opt.rate_hz >= 10 && opt.rate_hz <= 10000)) throw UsageError("--rate must be 10..10000 Hz");
  if (opt.sensor_instances < 1) throw UsageError("--sensor-instances must be at least 1");
  if (!(opt.sweep_tau_s >= 0 && opt.sweep_tau_s <= 10))
    throw UsageError("--sweep-tau must be in [0, 10] s, got " + number_text(opt.sweep_tau_s));
  if (opt.threads < 0) throw UsageError("--threads must be >= 0");
  if (opt.camera) check_camera_options(opt.camera_options, opt.rate_hz);
}

// Class (index into opt.layers) of episode e for --readings: a smooth
// weighted round robin in the default proportions, so any prefix is balanced.
std::vector<int> weighted_sequence(const SimOptions& opt, std::size_t n) {
  const std::size_t K = opt.layers.size();
  std::vector<double> w(K), cur(K, 0.0);
  double total = 0;
  for (std::size_t k = 0; k < K; ++k) total += (w[k] = default_episodes(opt.layers[k]));
  std::vector<int> seq(n);
  for (std::size_t e = 0; e < n; ++e) {
    std::size_t best = 0;
    for (std::size_t k = 0; k < K; ++k) {
      cur[k] += w[k];
      if (cur[k] > cur[best]) best = k;
    }
    cur[best] -= total;
    seq[e] = int(best);
  }
  return seq;
}

// The camera's stream of episode e (its nuisances and noise).
uint64_t camera_seed(const SimOptions& opt, std::size_t e) { return derive_seed(derive_seed(opt.seed, e), 2); }

void run_parallel(const SimConfig& cfg, const std::vector<GraspSpec>& specs, const SimOptions& opt,
                  std::size_t first, std::vector<EpisodeSignal>& out, std::vector<RenderedFrames>* frames,
                  Progress* bar) {
  const std::size_t E = specs.size();
  out.resize(E);
  if (frames) frames->resize(E);
  std::atomic<std::size_t> next{first};
  std::exception_ptr err;
  std::mutex err_mu;
  auto work = [&] {
    for (std::size_t e; (e = next.fetch_add(1)) < E;) {
      try {
        Rng rng(derive_seed(derive_seed(opt.seed, e), 1));
        out[e] = simulate_grasp(cfg, specs[e], rng);
        if (frames) {
          CameraOptions cam = opt.camera_options;
          cam.keep_images = false;  // a dataset stores the encoded files
          (*frames)[e] = render_grasp_frames(cfg, specs[e], out[e], out[e].grasp_begin, out[e].grasp_end, cam,
                                             camera_seed(opt, e));
        }
      } catch (...) {
        std::lock_guard lk(err_mu);
        if (!err) err = std::current_exception();
        next = E;
      }
      if (bar) bar->advance();
    }
  };
  unsigned T = opt.threads > 0 ? unsigned(opt.threads) : std::max(1u, std::thread::hardware_concurrency());
  T = unsigned(std::min<std::size_t>(T, E - std::min(E, first)));
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < T; ++t) pool.emplace_back(work);
  work();
  for (auto& th : pool) th.join();
  if (err) std::rethrow_exception(err);
}

}  // namespace

Dataset simulate_dataset(const SimConfig& cfg, const SimOptions& opt) {
  check_options(opt);
  cfg.cloth(opt.cloth);  // unknown cloth: UsageError before any work
  const std::size_t K = opt.layers.size();

  std::vector<int> cls;  // class index per episode, in session (file) order
  if (opt.readings > 0) {
    // Episodes are ~4.6 s; plan a little more than needed, extend if short.
    const double est_len = 4.6 * opt.rate_hz;
    cls = weighted_sequence(opt, std::size_t(std::ceil(double(opt.readings) / est_len * 1.02)) + 1);
  } else {
    for (std::size_t k = 0; k < K; ++k) {
      const int n = opt.episodes_per_class > 0 ? opt.episodes_per_class : default_episodes(opt.layers[k]);
      cls.insert(cls.end(), std::size_t(n), int(k));
    }
    Rng order(derive_seed(opt.seed, 0xC1A55E5ull));
    shuffle(cls.begin(), cls.end(), order);
  }

  std::vector<GraspSpec> specs;
  for (std::size_t e = 0; e < cls.size(); ++e) specs.push_back(plan_episode(opt, e, opt.layers[std::size_t(cls[e])]));
  std::vector<EpisodeSignal> sig;
  std::vector<RenderedFrames> frames;
  std::vector<RenderedFrames>* fr = opt.camera ? &frames : nullptr;
  {
    std::unique_ptr<Progress> bar;
    if (opt.progress) bar = std::make_unique<Progress>(opt.camera ? "simulate + camera" : "simulate", specs.size(), "episodes");
    run_parallel(cfg, specs, opt, 0, sig, fr, bar.get());
  }
  if (opt.readings > 0) {
    auto total = [&] {
      long long s = 0;
      for (const auto& x : sig) s += (long long)x.size();
      return s;
    };
    while (total() < opt.readings) {  // rare: episodes came out shorter than estimated
      const std::size_t first = specs.size(), more = std::max<std::size_t>(8, first / 20);
      cls = weighted_sequence(opt, first + more);
      for (std::size_t e = first; e < cls.size(); ++e) specs.push_back(plan_episode(opt, e, opt.layers[std::size_t(cls[e])]));
      run_parallel(cfg, specs, opt, first, sig, fr, nullptr);
    }
    // Keep the shortest prefix reaching the requested count.
    long long s = 0;
    std::size_t keep = 0;
    while (keep < sig.size() && s < opt.readings) s += (long long)sig[keep++].size();
    sig.resize(keep);
    specs.resize(keep);
    cls.resize(keep);
    if (fr) frames.resize(keep);
  }

  // Labels follow what a final lift would carry (EpisodeSignal::layers_held):
  // a grasp whose top layer was swept out of the pinch holds one layer
  // fewer. The classes are those asked for, in that order, then any held
  // count they lack (ascending).
  std::vector<int> class_layers = opt.layers;
  {
    std::set<int> extra;
    for (const auto& x : sig)
      if (std::find(class_layers.begin(), class_layers.end(), x.layers_held) == class_layers.end()) extra.insert(x.layers_held);
    class_layers.insert(class_layers.end(), extra.begin(), extra.end());
  }
  for (std::size_t e = 0; e < sig.size(); ++e)
    cls[e] = int(std::find(class_layers.begin(), class_layers.end(), sig[e].layers_held) - class_layers.begin());

  Dataset ds;
  for (int l : class_layers) ds.classes.push_back(class_name(l));
  for (int k = 0; k < kSimChips; ++k)
    for (const char* a : {"x", "y", "z"}) {
      std::string name = "m";  // built by appends: GCC 12 false -Wrestrict on "literal" + string&&
      name += std::to_string(k);
      name += '_';
      name += a;
      ds.channels.push_back(name);
    }
  ds.rate_hz = opt.rate_hz;
  ds.source = "simulated: " + (opt.command.empty() ? "plies simulate --cloth " + opt.cloth + " --seed " +
                                                        std::to_string(opt.seed)
                                                  : opt.command);
  std::size_t total = 0;
  for (const auto& s : sig) total += s.size();
  ds.readings.reserve(total * kSimChannels);
  ds.timestamps.reserve(total);
  ds.reading_labels.reserve(total);
  MetaColumn m_cloth{"cloth", false, {}, {}}, m_layers{"layers", true, {}, {}}, m_h{"approach_height_mm", true, {}, {}},
      m_edge{"edge_depth_mm", true, {}, {}}, m_f{"squeeze_force_n", true, {}, {}},
      m_skin{"layers_on_skin", true, {}, {}}, m_held{"layers_held", true, {}, {}}, m_below{"stack_layers", true, {}, {}},
      m_inst{"sensor_instance", true, {}, {}}, m_seed{"seed", true, {}, {}};
  std::vector<int32_t> rl;
  for (std::size_t e = 0; e < sig.size(); ++e) {
    const auto& s = sig[e];
    rl.assign(s.size(), kUnlabelled);
    for (std::size_t i = s.grasp_begin; i < s.grasp_end; ++i) rl[i] = cls[e];
    ds.add_episode(s.readings.data(), s.size(), cls[e], s.timestamps.data(), rl.data());
    m_cloth.texts.push_back(specs[e].cloth);
    m_layers.numbers.push_back(specs[e].layers_pinched);
    m_h.numbers.push_back(specs[e].approach_height_mm);
    m_edge.numbers.push_back(specs[e].edge_depth_mm);
    m_f.numbers.push_back(s.squeeze_force_n);
    m_skin.numbers.push_back(s.layers_on_skin);
    m_held.numbers.push_back(s.layers_held);
    m_below.numbers.push_back(specs[e].stack_layers);
    m_inst.numbers.push_back(specs[e].sensor_instance);
    m_seed.numbers.push_back(double(opt.seed));
  }
  ds.episode_meta = {m_cloth, m_layers, m_h, m_edge, m_f, m_skin, m_held, m_below, m_inst, m_seed};
  if (fr) {
    Frames& F = ds.frames;
    const CameraOptions& cam = opt.camera_options;
    F.width = cam.width;
    F.height = cam.height();
    F.fps = cam.frame_rate(opt.rate_hz);
    F.sensor_x = cam.sensor_x();
    F.sensor_y = cam.sensor_y();
    F.crop = cam.crop();
    std::size_t bytes = 0, count = 0;
    for (const auto& f : frames) {
      count += f.size();
      for (const auto& b : f.encoded) bytes += b.size();
    }
    F.encoded.reserve(bytes);
    F.byte_offsets.reserve(count + 1);
    F.byte_offsets.push_back(0);
    F.episode_offsets.push_back(0);
    for (std::size_t e = 0; e < frames.size(); ++e) {
      for (std::size_t f = 0; f < frames[e].size(); ++f) {
        F.encoded.insert(F.encoded.end(), frames[e].encoded[f].begin(), frames[e].encoded[f].end());
        F.byte_offsets.push_back(int64_t(F.encoded.size()));
        F.reading.push_back(ds.episode_offsets[e] + int64_t(frames[e].reading[f]));
        F.timestamps.push_back(frames[e].timestamps[f]);
      }
      F.episode_offsets.push_back(int64_t(F.reading.size()));
    }
  }
  ds.validate("simulate");
  return ds;
}

std::size_t count_relabelled(const Dataset& ds) {
  const MetaColumn *planned = ds.meta("layers"), *held = ds.meta("layers_held");
  if (!ds.is_simulated() || !planned || !held || !planned->is_numeric || !held->is_numeric) return 0;
  std::size_t n = 0;
  for (std::size_t e = 0; e < planned->numbers.size() && e < held->numbers.size(); ++e) n += planned->numbers[e] != held->numbers[e];
  return n;
}

}  // namespace plies
