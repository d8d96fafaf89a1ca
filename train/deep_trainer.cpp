#include "train/deep_trainer.hpp"

#include <dlfcn.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <thread>

#include "datasets/sequences.hpp"
#include "models/deep_net.hpp"
#include "src/error.hpp"
#include "src/interrupt.hpp"
#include "src/metrics.hpp"
#include "src/number_text.hpp"
#include "src/progress.hpp"
#include "src/rng.hpp"
#include "src/splits.hpp"
#include "train/trainer_detail.hpp"

namespace plies {
namespace {

using detail::Progressed;

namespace F = torch::nn::functional;
using Clock = std::chrono::steady_clock;

// Per-step logits [T, K] of one standardised sequence z [T, C] from onset.
torch::Tensor sequence_logits(TactileNet& net, const DeepArch& a, const float* z, std::size_t T) {
  torch::NoGradGuard no_grad;
  const auto C = int64_t(a.channels);
  auto x = torch::from_blob(const_cast<float*>(z), {1, int64_t(T), C}, torch::kFloat32);
  if (a.causal()) return net->forward(x)[0];
  // bilstm: step t sees the trailing window [t-W+1, t] (the engine's semantics).
  const int64_t W = a.window;
  std::vector<torch::Tensor> rows;
  for (int64_t t = 0; t < std::min<int64_t>(W - 1, int64_t(T)); ++t)
    rows.push_back(net->forward(x.slice(1, 0, t + 1)).select(1, t));  // [1, K]
  if (int64_t(T) >= W) {
    auto win = x[0].unfold(0, W, 1).permute({0, 2, 1}).contiguous();  // [T-W+1, W, C]
    rows.push_back(net->forward(win).select(1, W - 1));                // [T-W+1, K]
  }
  return torch::cat(rows, 0);
}

struct SegmentData {
  Segment seg;
  std::vector<float> z;        // [T, C] standardised
  std::vector<int64_t> y;      // [T] per-step labels, -1 = not labelled
};

Scaler fit_scaler(const Dataset& ds, const std::vector<Segment>& segs) {
  const std::size_t C = ds.num_channels();
  std::vector<double> sum(C, 0.0), sq(C, 0.0);
  std::size_t n = 0;
  for (const auto& s : segs)
    for (std::size_t i = s.begin; i < s.end; ++i) {
      if (ds.reading_label(i, s.episode) < 0) continue;
      for (std::size_t c = 0; c < C; ++c) sum[c] += ds.reading(i)[c];
      ++n;
    }
  Scaler sc;
  sc.mean.resize(C);
  sc.scale.resize(C);
  for (std::size_t c = 0; c < C; ++c) sc.mean[c] = float(sum[c] / double(std::max<std::size_t>(n, 1)));
  for (const auto& s : segs)
    for (std::size_t i = s.begin; i < s.end; ++i) {
      if (ds.reading_label(i, s.episode) < 0) continue;
      for (std::size_t c = 0; c < C; ++c) {
        const double d = double(ds.reading(i)[c]) - double(sc.mean[c]);
        sq[c] += d * d;
      }
    }
  for (std::size_t c = 0; c < C; ++c) {
    const double sd = std::sqrt(sq[c] / double(std::max<std::size_t>(n, 1)));
    sc.scale[c] = sd > 0 ? float(sd) : 1.0f;  // a constant channel passes through (as scikit-learn)
  }
  return sc;
}

std::vector<SegmentData> prepare(const Dataset& ds, const std::vector<Segment>& segs, const Scaler& sc) {
  const std::size_t C = ds.num_channels();
  std::vector<SegmentData> out;
  for (const auto& s : segs) {
    SegmentData d{s, std::vector<float>(s.length() * C), std::vector<int64_t>(s.length())};
    for (std::size_t i = s.begin; i < s.end; ++i) {
      sc.apply(ds.reading(i), d.z.data() + (i - s.begin) * C);
      d.y[i - s.begin] = ds.reading_label(i, s.episode);
    }
    out.push_back(std::move(d));
  }
  return out;
}

double balanced_accuracy_of(TactileNet& net, const DeepArch& a, const std::vector<SegmentData>& segs) {
  ConfusionMatrix cm(std::size_t(a.classes));
  for (const auto& s : segs) {
    const auto pred = sequence_logits(net, a, s.z.data(), s.seg.length()).argmax(1);
    const auto* p = pred.data_ptr<int64_t>();
    for (std::size_t t = 0; t < s.seg.length(); ++t)
      if (s.y[t] >= 0) cm.add(int(s.y[t]), int(p[t]));
  }
  return cm.balanced_accuracy();
}

// Jitters one standardised window [T, C] in place (DeepTrainOptions::aug_*).
void augment_window(float* x, std::size_t T, std::size_t C, const DeepTrainOptions& o, Rng& rng) {
  float offset[64], gain[64];
  for (std::size_t c0 = 0; c0 < C; c0 += 64) {
    const std::size_t n = std::min<std::size_t>(64, C - c0);
    for (std::size_t c = 0; c < n; ++c) {
      offset[c] = float(o.aug_offset * rng.normal());
      gain[c] = float(1.0 + o.aug_gain * rng.normal());
    }
    for (std::size_t t = 0; t < T; ++t)
      for (std::size_t c = 0; c < n; ++c) {
        float& v = x[t * C + c0 + c];
        v = v * gain[c] + offset[c] + (o.aug_noise > 0 ? float(o.aug_noise * rng.normal()) : 0.0f);
      }
  }
}

}  // namespace

// ---- shared with train/image_trainer.cpp (train/trainer_detail.hpp)

namespace detail {

// The validation split of the training episodes (trainer_detail.hpp).
namespace {

// split_validation over groups of several episodes (see trainer_detail.hpp).
void split_validation_by_group(const Dataset& ds, const std::vector<std::size_t>& episodes, double frac,
                               uint64_t seed, const std::vector<int64_t>& groups, std::vector<std::size_t>& fit,
                               std::vector<std::size_t>& val) {
  std::map<int64_t, std::vector<std::size_t>> members;
  std::vector<int64_t> order;
  std::vector<std::size_t> left(ds.num_classes(), 0);  // episodes of each class still on the fit side
  for (auto e : episodes) {
    auto& m = members[groups[e]];
    if (m.empty()) order.push_back(groups[e]);
    m.push_back(e);
    ++left[std::size_t(ds.labels[e])];
  }
  Rng rng(derive_seed(seed, 0x7661));
  shuffle(order.begin(), order.end(), rng);
  std::size_t target = std::size_t(std::lround(frac * double(episodes.size())));
  if (frac > 0 && target == 0 && episodes.size() >= 4) target = 1;
  std::vector<bool> to_val(order.size(), false);
  std::size_t taken = 0;
  // Group i to validation if it leaves every class 2 episodes to fit.
  const auto take_if_it_keeps_two = [&](std::size_t i) {
    std::vector<std::size_t> take(left.size(), 0);
    for (auto e : members[order[i]]) ++take[std::size_t(ds.labels[e])];
    for (std::size_t k = 0; k < left.size(); ++k)
      if (take[k] > 0 && left[k] < take[k] + 2) return false;
    for (std::size_t k = 0; k < left.size(); ++k) left[k] -= take[k];
    to_val[i] = true;
    taken += members[order[i]].size();
    return true;
  };
  // Groups that fit in the share, in the seeded order; if none does (every
  // group is larger than it), the smallest that keeps two and is at most
  // twice the share (4 sessions: one, 25 % for 15 %); else none, and the
  // last epoch is kept. Two sessions must not give half the training
  // episodes to validation.
  for (std::size_t i = 0; i < order.size() && taken < target; ++i)
    if (taken + members[order[i]].size() <= target) take_if_it_keeps_two(i);
  if (taken == 0 && target > 0) {
    std::vector<std::size_t> by_size(order.size());
    for (std::size_t i = 0; i < by_size.size(); ++i) by_size[i] = i;
    std::stable_sort(by_size.begin(), by_size.end(),
                     [&](std::size_t a, std::size_t b) { return members[order[a]].size() < members[order[b]].size(); });
    for (std::size_t i : by_size)
      if (members[order[i]].size() <= 2 * target && take_if_it_keeps_two(i)) break;
  }
  for (std::size_t i = 0; i < order.size(); ++i) {
    auto& side = to_val[i] ? val : fit;
    side.insert(side.end(), members[order[i]].begin(), members[order[i]].end());
  }
  std::sort(fit.begin(), fit.end());
  std::sort(val.begin(), val.end());
}

}  // namespace

void split_validation(const Dataset& ds, const std::vector<std::size_t>& episodes, double frac, uint64_t seed,
                      std::vector<std::size_t>& fit, std::vector<std::size_t>& val,
                      const std::vector<int64_t>* groups) {
  if (groups) {
    std::set<int64_t> distinct;
    for (auto e : episodes) distinct.insert((*groups)[e]);
    if (distinct.size() < episodes.size())  // some group holds several episodes
      return split_validation_by_group(ds, episodes, frac, seed, *groups, fit, val);
  }
  // One episode per group: per class, as the split has always been drawn.
  std::vector<std::vector<std::size_t>> by_class(ds.num_classes());
  for (auto e : episodes) by_class[std::size_t(ds.labels[e])].push_back(e);
  Rng rng(derive_seed(seed, 0x7661));
  for (auto& eps : by_class) {
    shuffle(eps.begin(), eps.end(), rng);
    // Keep at least 2 episodes of a class for fitting; validate on the rest of the share.
    std::size_t nv = eps.size() >= 3 ? std::size_t(std::lround(frac * double(eps.size()))) : 0;
    nv = std::min(nv, eps.size() >= 2 ? eps.size() - 2 : 0);
    if (frac > 0 && nv == 0 && eps.size() >= 4) nv = 1;
    val.insert(val.end(), eps.begin(), eps.begin() + long(nv));
    fit.insert(fit.end(), eps.begin() + long(nv), eps.end());
  }
  std::sort(fit.begin(), fit.end());
  std::sort(val.begin(), val.end());
}

// ---- checkpoints: model, optimizer, best weights and progress, atomically.

void save_checkpoint(const std::string& path, torch::nn::Module& net, torch::optim::Adam& opt, torch::nn::Module& best,
                     const Progressed& p, const nlohmann::json& identity) {
  torch::serialize::OutputArchive ar;
  torch::serialize::OutputArchive model, optim, best_ar;
  net.save(model);
  opt.save(optim);
  best.save(best_ar);
  ar.write("model", model);
  ar.write("optim", optim);
  ar.write("best", best_ar);
  nlohmann::json meta = {{"identity", identity}, {"epoch", p.epoch},      {"best", p.best},
                         {"best_epoch", p.best_epoch}, {"since_best", p.since_best}, {"history", p.history}};
  ar.write("meta", c10::IValue(meta.dump()));
  const std::string tmp = path + ".tmp";
  try {
    ar.save_to(tmp);
    std::filesystem::rename(tmp, path);
  } catch (const std::exception& e) {  // LibTorch's message carries a stack trace: keep its first line
    std::error_code ec;
    std::filesystem::remove(tmp, ec);
    const std::string what = e.what();
    throw Error(path + ": cannot write the checkpoint (" + what.substr(0, what.find('\n')) + ")");
  }
}

// A resumed run's metrics log keeps the rows of the checkpoint's epochs and
// drops any after them: a run killed after logging an epoch but before that
// epoch's checkpoint was in place reruns the epoch, and would log it twice. A
// torn last line goes too. A log that is not a regular file (a pipe) is left alone.
void cut_metrics_log(const std::string& path, int epochs) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return;
  std::ifstream in(path, std::ios::binary);
  const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  std::size_t keep = 0;
  for (std::size_t pos = 0; pos < text.size();) {
    const std::size_t nl = text.find('\n', pos);
    if (nl == std::string::npos) break;
    const auto row = nlohmann::json::parse(text.substr(pos, nl - pos), nullptr, false);
    if (!row.is_object() || !row.contains("epoch") || !row["epoch"].is_number_integer() || row["epoch"].get<int>() > epochs)
      break;
    pos = keep = nl + 1;
  }
  if (keep < text.size()) std::filesystem::resize_file(path, keep, ec);
}

bool load_checkpoint(const std::string& path, torch::nn::Module& net, torch::optim::Adam& opt, torch::nn::Module& best,
                     Progressed& p, const nlohmann::json& identity) {
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) return false;
  nlohmann::json meta;
  try {
    torch::serialize::InputArchive ar, model, optim, best_ar;
    ar.load_from(path);
    c10::IValue m;
    ar.read("meta", m);
    meta = nlohmann::json::parse(m.toStringRef());
    if (const auto& was = meta.at("identity"); was != identity) {
      // Name what differs: a resumed run must be the run that was cut short
      // (the learning-rate schedule, for one, depends on the epoch count).
      std::string diff;
      for (auto it = identity.begin(); it != identity.end(); ++it)
        if (!was.contains(it.key()) || was[it.key()] != it.value())
          diff += (diff.empty() ? "" : ", ") + it.key() + " " +
                  (was.contains(it.key()) ? was[it.key()].dump() : "unset") + " in the checkpoint, " +
                  it.value().dump() + " now";
      for (auto it = was.begin(); it != was.end(); ++it)
        if (!identity.contains(it.key()))
          diff += (diff.empty() ? "" : ", ") + it.key() + " " + it.value().dump() + " in the checkpoint, unset now";
      throw Error(path + ": checkpoint is of another run (" + diff +
                  "); resume with the same settings, or delete it or choose another --checkpoint");
    }
    ar.read("model", model);
    ar.read("optim", optim);
    ar.read("best", best_ar);
    net.load(model);
    opt.load(optim);
    best.load(best_ar);
  } catch (const Error&) {
    throw;
  } catch (const std::exception& e) {
    std::string what = e.what();
    what = what.substr(0, what.find('\n'));
    throw Error(path + ": checkpoint is damaged (" + what + "); delete it to start over");
  }
  p.epoch = meta.value("epoch", 0);
  p.best = meta.value("best", -1.0);
  p.best_epoch = meta.value("best_epoch", -1);
  p.since_best = meta.value("since_best", 0);
  p.history = meta.value("history", nlohmann::json::array());
  return true;
}

}  // namespace detail

int set_torch_threads(int threads) {
  const int n = threads > 0 ? threads : int(std::max(1u, std::thread::hardware_concurrency()));
  torch::set_num_threads(n);
  // OpenBLAS (libopenblas0-pthread) has its own thread pool beside LibTorch's
  // OpenMP one, whose idle threads spin: with both at n threads they fight
  // for the cores. Measured on the 2-core machine (bench_deep_train, 2
  // threads): OpenBLAS at 2 threads trains CNN+LSTM at 2,775 readings/s and
  // the GRU at 3,039; at 1 thread, 7,699 and 14,270 (faster than 1 LibTorch
  // thread too: 6,281 and 12,239). So BLAS calls run on the calling thread
  // and LibTorch parallelises everything else.
  using SetThreads = void (*)(int);
  if (auto* f = reinterpret_cast<SetThreads>(::dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) f(1);
  return n;
}

void check_deep_train_options(const DeepTrainOptions& o, bool config_keys) {
  const auto name = [config_keys](std::string key) {
    if (config_keys) return "train." + key;
    std::replace(key.begin(), key.end(), '_', '-');
    return "--" + key;
  };
  const auto fail = [&](const std::string& key, const std::string& want, const std::string& got) {
    throw UsageError(name(key) + " must be " + want + ", not " + got);
  };
  const auto whole = [&](const char* key, int v, int lo) {
    if (v < lo) fail(key, "at least " + std::to_string(lo), std::to_string(v));
  };
  whole("epochs", o.epochs, 1);
  whole("batch", o.batch, 1);
  for (const auto& [key, v] : {std::pair{"window", o.window}, std::pair{"stride", o.stride}})
    if (v < 0) fail(key, "at least 1 (or 0: from the episodes' lengths)", std::to_string(v));
  whole("patience", o.patience, 0);
  whole("threads", o.threads, 0);
  if (o.burn_in < 0 || (o.window > 0 && o.burn_in >= o.window))
    fail("burn_in", "in [0, " + name("window") + ") readings", std::to_string(o.burn_in));
  if (!(std::isfinite(o.lr) && o.lr > 0)) fail("lr", "a positive finite number", number_text(o.lr));
  if (!(std::isfinite(o.weight_decay) && o.weight_decay >= 0))
    fail("weight_decay", "a finite number >= 0", number_text(o.weight_decay));
  if (!(std::isfinite(o.clip) && o.clip >= 0)) fail("clip", "a finite number >= 0 (0 = off)", number_text(o.clip));
  if (!(o.val_frac >= 0 && o.val_frac < 1)) fail("val_frac", "in [0, 1)", number_text(o.val_frac));
  for (const auto& [key, v] : {std::pair{"aug_offset", o.aug_offset}, std::pair{"aug_gain", o.aug_gain},
                               std::pair{"aug_noise", o.aug_noise}})
    if (!(v >= 0 && v <= 10)) fail(key, "in [0, 10] (standardised units)", number_text(v));
}

void record_left_out(DeepModel& m, const std::vector<std::size_t>& episodes) {
  std::vector<std::size_t> all = m.training.value("episodes_left_out", std::vector<std::size_t>{});
  all.insert(all.end(), episodes.begin(), episodes.end());
  std::sort(all.begin(), all.end());
  all.erase(std::unique(all.begin(), all.end()), all.end());
  m.training["episodes_left_out"] = all;
}

DeepModel train_deep(const Dataset& ds, const std::vector<std::size_t>& train_episodes, const DeepArch& arch,
                     const DeepTrainOptions& opt, const std::string& spec) {
  check_deep_train_options(opt);
  // Checked before the first epoch, not after it (LibTorch's own error would
  // come with a stack trace).
  for (const std::string* file : {&opt.checkpoint, &opt.metrics_log}) {
    if (file->empty()) continue;
    const auto dir = std::filesystem::path(*file).parent_path();
    std::error_code ec;
    if (!dir.empty() && !std::filesystem::is_directory(dir, ec))
      throw Error(*file + ": folder " + dir.string() + " does not exist");
  }
  const int threads = set_torch_threads(opt.threads);
  const std::size_t C = ds.num_channels(), K = ds.num_classes();
  if (arch.channels != int(C) || arch.classes != int(K))
    throw Error("architecture expects " + std::to_string(arch.channels) + " channels and " +
                std::to_string(arch.classes) + " classes; the data has " + std::to_string(C) + " and " +
                std::to_string(K));

  std::vector<std::size_t> fit_eps, val_eps;
  const std::vector<int64_t> groups = episode_groups(ds, opt.group_column);
  detail::split_validation(ds, train_episodes, opt.val_frac, opt.seed, fit_eps, val_eps, &groups);
  const auto fit_segs = labelled_segments(ds, fit_eps);
  if (fit_segs.empty()) throw Error("no labelled readings in the training episodes");
  const Scaler scaler = fit_scaler(ds, fit_segs);
  const auto fit = prepare(ds, fit_segs, scaler);
  const auto val = prepare(ds, labelled_segments(ds, val_eps), scaler);
  const Windowing wn = choose_windowing(fit_segs, std::size_t(opt.window), std::size_t(opt.stride));
  if (opt.burn_in > 0 && std::size_t(opt.burn_in) >= wn.window)
    throw UsageError("--burn-in must be in [0, --window) readings, not " + std::to_string(opt.burn_in) +
                     " (the window is " + std::to_string(wn.window) + ")");
  const auto windows = cut_windows(fit_segs, wn.window, wn.stride, wn.min_length);
  // What this run leaves out, said rather than dropped silently: episodes
  // with no labelled reading have nothing to learn from.
  std::vector<std::size_t> left_out;
  {
    std::vector<bool> has(ds.num_episodes(), false);
    for (const auto& sg : fit_segs) has[sg.episode] = true;
    for (const auto& v : val) has[v.seg.episode] = true;
    for (auto e : train_episodes) if (!has[e]) left_out.push_back(e);
  }
  const std::string who = opt.label.empty() ? "train " + arch.name() : opt.label;
  if (opt.progress) std::fprintf(stderr, "%s: %s\n", who.c_str(), wn.why.c_str());
  // A bilstm is deployed over its trailing `window` readings (the engine, and
  // evaluation here), but trains bidirectionally over the windows above: say
  // so when the two differ (give --window equal to it to train on that length).
  if (opt.progress && arch.bidirectional() && wn.window != std::size_t(arch.window))
    std::fprintf(stderr,
                 "%s: note: trains on windows of up to %zu readings; evaluation and the engine run it over its "
                 "trailing window=%d (--window %d trains on that length)\n",
                 who.c_str(), wn.window, arch.window, arch.window);
  if (!left_out.empty())  // said even without a progress bar (sweeps): nothing is dropped silently
    std::fprintf(stderr, "%s: %s\n", who.c_str(),
                 left_out_message(left_out, train_episodes.size(), "no labelled reading").c_str());

  // Class weights: inverse frequency of labelled steps in the training windows.
  std::vector<double> freq(K, 0.0);
  std::size_t window_steps = 0;
  for (const auto& w : windows) {
    window_steps += w.length;
    for (std::size_t t = 0; t < w.length; ++t) {
      const int64_t y = fit[w.segment].y[w.begin - fit[w.segment].seg.begin + t];
      if (y >= 0) freq[std::size_t(y)] += 1;
    }
  }
  double total = 0;
  for (double f : freq) total += f;
  auto class_weight = torch::ones({int64_t(K)});
  if (opt.balanced)
    for (std::size_t k = 0; k < K; ++k)
      class_weight[int64_t(k)] = freq[k] > 0 ? float(total / (double(K) * freq[k])) : 0.0f;

  // One generator per run (init + dropout), never LibTorch's global one.
  at::Generator gen = at::detail::createCPUGenerator(derive_seed(opt.seed, 0x1417));
  TactileNet net(arch), best(arch);
  net->init_parameters(gen);
  torch::optim::Adam adam(net->parameters(), torch::optim::AdamOptions(opt.lr).weight_decay(opt.weight_decay));
  Progressed prog;
  const nlohmann::json identity = {{"spec", spec}, {"arch", arch.to_json()}, {"seed", opt.seed},
                                   {"episodes", train_episodes.size()}, {"window", wn.window},
                                   {"stride", wn.stride}, {"batch", opt.batch}, {"epochs", opt.epochs},
                                   {"augment", {opt.aug_offset, opt.aug_gain, opt.aug_noise}},
                                   {"burn_in", opt.burn_in}};
  {
    torch::NoGradGuard g;
    auto bp = best->named_parameters();
    for (auto& p : net->named_parameters()) bp[p.key()].copy_(p.value());
  }
  if (opt.resume && !opt.checkpoint.empty()) detail::load_checkpoint(opt.checkpoint, *net, adam, *best, prog, identity);

  std::ofstream log;
  if (!opt.metrics_log.empty()) {
    if (prog.epoch > 0) detail::cut_metrics_log(opt.metrics_log, prog.epoch);
    log.open(opt.metrics_log, prog.epoch > 0 ? std::ios::app : std::ios::trunc);
    if (!log) throw Error(opt.metrics_log + ": cannot open the metrics log for writing");
  }
  // Batches hold windows of one length; how many there are does not depend
  // on the order (each length's windows fill ceil(n / batch) of them).
  std::size_t batches = 0;
  {
    std::vector<std::size_t> ident(windows.size());
    for (std::size_t i = 0; i < ident.size(); ++i) ident[i] = i;
    batches = batches_by_length(windows, ident, std::size_t(opt.batch)).size();
  }
  Progress bar(opt.label.empty() ? "train " + arch.name() : opt.label, batches * std::size_t(opt.epochs - prog.epoch),
               " batch");
  if (!opt.progress) bar.finish();
  std::vector<float> xb;
  std::vector<int64_t> yb;
  const int last = opt.stop_after > 0 ? std::min(opt.epochs, prog.epoch + opt.stop_after) : opt.epochs;
  for (int epoch = prog.epoch; epoch < last && (val.empty() || prog.since_best < opt.patience); ++epoch) {
    const auto t0 = Clock::now();
    const double lr_min = opt.lr / 20.0;
    const double lr = lr_min + 0.5 * (opt.lr - lr_min) * (1.0 + std::cos(M_PI * epoch / opt.epochs));
    for (auto& g : adam.param_groups()) static_cast<torch::optim::AdamOptions&>(g.options()).lr(lr);
    gen.set_current_seed(derive_seed(opt.seed, 0x10000 + uint64_t(epoch)));  // dropout masks: resumable
    net->set_generator(gen);
    std::vector<std::size_t> order(windows.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    Rng rng(derive_seed(opt.seed, 0x20000 + uint64_t(epoch)));
    shuffle(order.begin(), order.end(), rng);
    Rng aug_rng(derive_seed(opt.seed, 0x30000 + uint64_t(epoch)));
    const bool augment = opt.aug_offset > 0 || opt.aug_gain > 0 || opt.aug_noise > 0;
    net->train();
    double loss_sum = 0;
    std::size_t correct = 0, counted = 0;
    for (const auto& batch : batches_by_length(windows, order, std::size_t(opt.batch))) {
      throw_if_stop_requested();  // Python's Ctrl-C (src/interrupt.hpp)
      const std::size_t B = batch.size(), T = windows[batch[0]].length;
      xb.resize(B * T * C);
      yb.resize(B * T);
      for (std::size_t b = 0; b < B; ++b) {
        const Window& w = windows[batch[b]];
        const SegmentData& s = fit[w.segment];
        const std::size_t off = w.begin - s.seg.begin;
        std::copy_n(s.z.data() + off * C, T * C, xb.data() + b * T * C);
        std::copy_n(s.y.data() + off, T, yb.data() + b * T);
        if (off > 0) std::fill_n(yb.data() + b * T, std::min<std::size_t>(T, std::size_t(opt.burn_in)), int64_t(-1));
        if (augment) augment_window(xb.data() + b * T * C, T, C, opt, aug_rng);
      }
      auto x = torch::from_blob(xb.data(), {int64_t(B), int64_t(T), int64_t(C)}, torch::kFloat32);
      auto y = torch::from_blob(yb.data(), {int64_t(B * T)}, torch::kInt64);
      auto logits = net->forward(x).reshape({int64_t(B * T), int64_t(K)});
      auto loss = F::cross_entropy(logits, y, F::CrossEntropyFuncOptions().weight(class_weight).ignore_index(-1));
      adam.zero_grad();
      loss.backward();
      if (opt.clip > 0) torch::nn::utils::clip_grad_norm_(net->parameters(), opt.clip);
      adam.step();
      loss_sum += loss.item<double>() * double(B);
      {
        torch::NoGradGuard g;
        auto mask = y >= 0;
        correct += std::size_t((logits.argmax(1) == y).logical_and(mask).sum().item<int64_t>());
        counted += std::size_t(mask.sum().item<int64_t>());
      }
      bar.advance();
    }
    net->eval();
    const double secs = std::chrono::duration<double>(Clock::now() - t0).count();
    const double train_loss = loss_sum / double(order.size());
    if (!std::isfinite(train_loss))
      throw Error("training diverged in epoch " + std::to_string(prog.epoch + 1) +
                  ": the loss is not finite; lower --lr (now " + number_text(opt.lr) + ")" +
                  (opt.clip > 0 ? std::string() : " or keep --clip on") + "; no model was written");
    const double train_acc = counted ? double(correct) / double(counted) : 0.0;
    const double val_bacc = val.empty() ? -1.0 : balanced_accuracy_of(net, arch, val);
    const double rps = double(window_steps) / secs;
    ++prog.epoch;
    if (val.empty() || val_bacc > prog.best) {
      prog.best = val_bacc;
      prog.best_epoch = prog.epoch;
      prog.since_best = 0;
      torch::NoGradGuard g;
      auto bp = best->named_parameters();
      for (auto& p : net->named_parameters()) bp[p.key()].copy_(p.value());
    } else {
      ++prog.since_best;
    }
    const nlohmann::json row = {{"epoch", prog.epoch},   {"lr", lr},       {"loss", train_loss},
                                {"train_acc", train_acc}, {"val_bacc", val_bacc}, {"readings_per_s", rps},
                                {"seconds", secs},        {"threads", threads}};
    prog.history.push_back(row);
    if (log.is_open()) log << row.dump() << "\n" << std::flush;
    char suffix[160];
    std::snprintf(suffix, sizeof suffix, "epoch %d/%d loss %.3f acc %.3f val %.3f %.0f rd/s", prog.epoch,
                  opt.epochs, train_loss, train_acc, val_bacc, rps);
    bar.set_suffix(suffix);
    if (!opt.checkpoint.empty()) detail::save_checkpoint(opt.checkpoint, *net, adam, *best, prog, identity);
  }
  bar.finish();

  {
    torch::NoGradGuard g;
    for (const auto& p : best->parameters())
      if (!torch::isfinite(p).all().item<bool>())
        throw Error("training diverged: the kept weights hold NaN or inf; lower --lr (now " + number_text(opt.lr) +
                    "); no model was written");
  }
  DeepModel m;
  m.arch = arch;
  m.scaler = scaler;
  m.classes = ds.classes;
  m.channels = ds.channels;
  m.spec = spec;
  store_weights(best, m);
  m.training = {{"epochs_run", prog.epoch},   {"best_epoch", prog.best_epoch}, {"best_val_bacc", prog.best},
                {"seed", opt.seed},           {"threads", threads},           {"window", wn.window},
                {"stride", wn.stride},        {"min_window", wn.min_length}, {"windowing", wn.why},
                {"episodes_left_out", left_out}, {"batch", opt.batch},      {"lr", opt.lr},
                {"burn_in", opt.burn_in},
                {"augment", {{"offset", opt.aug_offset}, {"gain", opt.aug_gain}, {"noise", opt.aug_noise}}},
                {"train_episodes", fit_eps.size()}, {"val_episodes", val_eps.size()},
                {"val_grouped_by", grouping_name(ds, opt.group_column)},
                {"source", ds.source}, {"history", prog.history}};
  // Throughput of this call's epochs (median), for benchmarks and logs.
  std::vector<double> rates;
  for (const auto& row : prog.history) rates.push_back(row.value("readings_per_s", 0.0));
  std::sort(rates.begin(), rates.end());
  m.training["readings_per_s"] = rates.empty() ? 0.0 : rates[rates.size() / 2];
  return m;
}

// ---- sequence prediction

struct DeepSequencePredictor::Impl {
  DeepModel model;
  mutable TactileNet net;
  explicit Impl(const DeepModel& m) : model(m), net(m.arch) {
    load_weights(net, model);
    net->eval();
  }
  torch::Tensor run(const float* raw, std::size_t T) const {
    const std::size_t C = std::size_t(model.arch.channels);
    std::vector<float> z(T * C);
    for (std::size_t t = 0; t < T; ++t) model.scaler.apply(raw + t * C, z.data() + t * C);
    return sequence_logits(net, model.arch, z.data(), T).contiguous();
  }
};

DeepSequencePredictor::DeepSequencePredictor(const DeepModel& m) : impl_(std::make_unique<Impl>(m)) {}
DeepSequencePredictor::~DeepSequencePredictor() = default;
const DeepModel& DeepSequencePredictor::model() const { return impl_->model; }

void DeepSequencePredictor::logits(const float* raw, std::size_t T, float* out) const {
  const auto l = impl_->run(raw, T);
  std::copy_n(l.data_ptr<float>(), l.numel(), out);
}

void DeepSequencePredictor::predict(const float* raw, std::size_t T, float* proba) const {
  const auto p = torch::softmax(impl_->run(raw, T), 1).contiguous();
  std::copy_n(p.data_ptr<float>(), p.numel(), proba);
}

}  // namespace plies
