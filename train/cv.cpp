#include "train/cv.hpp"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <exception>
#include <map>
#include <mutex>
#include <numeric>
#include <thread>

#include "infer/engine.hpp"
#include "models/classical.hpp"
#include "models/scaler.hpp"
#include "src/error.hpp"
#include "src/interrupt.hpp"
#include "src/progress.hpp"
#include "src/rng.hpp"

namespace plies {

static_assert(kMostClassesLearned == kMaxClasses, "train only what the engine streams");

namespace {
double seconds_since(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
}  // namespace

ReadingSet gather_readings(const Dataset& ds, const std::vector<std::size_t>& episodes) {
  const std::size_t C = ds.num_channels();
  ReadingSet s;
  std::size_t n = 0;
  for (std::size_t e : episodes) n += ds.episode_length(e);
  s.X.reserve(n * C);
  s.y.reserve(n);
  s.episode.reserve(n);
  for (std::size_t e : episodes)
    for (int64_t i = ds.episode_offsets[e]; i < ds.episode_offsets[e + 1]; ++i) {
      const int32_t l = ds.reading_label(std::size_t(i), e);
      if (l < 0) continue;
      const float* r = ds.reading(std::size_t(i));
      s.X.insert(s.X.end(), r, r + C);
      s.y.push_back(l);
      s.episode.push_back(e);
    }
  return s;
}

ClassicalModel fit_classical_model(const Dataset& ds, const std::vector<std::size_t>& train_episodes,
                                   const std::string& spec_text, uint64_t seed, int threads) {
  const ModelSpec spec = ModelSpec::parse(spec_text);
  check_classical_spec(spec);
  ReadingSet tr = gather_readings(ds, train_episodes);
  if (tr.size() == 0) throw Error("training split holds no labelled reading");
  const std::size_t C = ds.num_channels(), K = ds.num_classes();
  ClassicalModel m;
  m.spec = spec.str();
  m.classes = ds.classes;
  m.channels = ds.channels;
  m.scaler = fit_scaler(tr.X.data(), tr.size(), C);
  apply_scaler(m.scaler, tr.X.data(), tr.size(), tr.X.data());
  m.predictor = fit_classical(spec, tr.X.data(), tr.y.data(), tr.size(), C, K, seed, std::max(1, threads));
  return m;
}

void check_model_matches(const ClassicalModel& m, const Dataset& ds, const std::string& model_path,
                         const std::string& data_path) {
  check_channel_names(m.channels, ds, model_path, data_path);
  check_class_names(m.classes, ds, model_path, data_path);
}

nlohmann::json episode_outcomes_json(const std::vector<EpisodeOutcome>& outcomes) {
  nlohmann::json out = nlohmann::json::array();
  for (const auto& o : outcomes) {
    nlohmann::json by_rule;
    for (EpisodeRule r : kAllEpisodeRules) by_rule[episode_rule_name(r)] = o.decisions[std::size_t(r)];
    out.push_back({{"episode", o.episode},
                   {"label", o.label},
                   {"vote", o.vote},
                   {"decisions", by_rule},
                   {"reading_accuracy", o.reading_accuracy()}});
  }
  return out;
}

Evaluation start_evaluation(std::size_t K, EpisodeRule rule) {
  Evaluation ev{ConfusionMatrix(K), ConfusionMatrix(K), {}, rule, {}};
  for (auto& c : ev.episode_by_rule) c = ConfusionMatrix(K);
  return ev;
}

nlohmann::json vote_span_json(std::size_t vote_window) {
  return vote_window ? nlohmann::json(vote_window) : nlohmann::json("episode");
}

Vote episode_vote(std::size_t vote_window, std::size_t longest, std::size_t K) {
  return Vote(vote_window ? std::min(vote_window, longest) : longest, K);
}

void close_episode(Evaluation& ev, std::size_t episode, int label, const Vote& vote) {
  if (vote.size() == 0) return;
  EpisodeOutcome o{episode, label, 0, {}, vote.count(label), vote.size()};
  for (EpisodeRule r : kAllEpisodeRules) {
    o.decisions[std::size_t(r)] = vote.decide(r);
    ev.episode_by_rule[std::size_t(r)].add(label, o.decisions[std::size_t(r)]);
  }
  o.vote = o.decisions[std::size_t(ev.rule)];
  ev.episode.add(label, o.vote);
  ev.episodes.push_back(o);
}

Evaluation evaluate_classical(const ClassicalModel& m, const Dataset& ds, const std::vector<std::size_t>& episodes,
                              EpisodeRule rule, std::size_t vote_window) {
  const std::size_t C = ds.num_channels(), K = ds.num_classes();
  if (m.scaler.mean.size() != C || m.predictor->num_features() != C)
    throw Error("model has " + std::to_string(m.predictor->num_features()) + " channels, the data " +
                std::to_string(C));
  Evaluation ev = start_evaluation(K, rule);
  // Standardise every labelled reading, predict them in one batch (the kNN
  // passes over its training set once per 8 readings), then decide per episode.
  ReadingSet te = gather_readings(ds, episodes);
  if (te.size() == 0) return ev;
  apply_scaler(m.scaler, te.X.data(), te.size(), te.X.data());
  std::vector<int> pred(te.size());
  std::vector<float> proba(te.size() * K);
  m.predictor->predict_batch(te.X.data(), te.size(), pred.data());
  m.predictor->predict_proba_batch(te.X.data(), te.size(), proba.data());
  std::size_t longest = 0;
  for (std::size_t i = 0, run = 0; i < te.size(); ++i) {
    run = i > 0 && te.episode[i] == te.episode[i - 1] ? run + 1 : 1;
    longest = std::max(longest, run);
  }
  Vote vote = episode_vote(vote_window, longest, K);
  for (std::size_t i = 0; i < te.size(); ++i) {
    ev.reading.add(te.y[i], pred[i]);
    vote.add(pred[i], proba.data() + i * K);
    if (i + 1 == te.size() || te.episode[i + 1] != te.episode[i]) {
      close_episode(ev, te.episode[i], ds.labels[te.episode[i]], vote);
      vote.reset();
    }
  }
  return ev;
}

CvResult run_cv(const Dataset& ds, const CvOptions& opt) {
  const auto t0 = std::chrono::steady_clock::now();
  const ModelSpec spec = ModelSpec::parse(opt.spec);
  if (!opt.fold_fn) check_classical_spec(spec);
  require_two_classes(ds);
  const std::size_t K = ds.num_classes();
  const auto groups = episode_groups(ds, opt.group_column);
  const auto sizes = labelled_sizes(ds);
  // The samples the folds count: labelled readings, or labelled frames for the image model.
  std::vector<std::size_t> samples = sizes;
  if (opt.sample == "frame") {
    samples.assign(ds.num_episodes(), 0);
    if (!ds.frames.empty())
      for (std::size_t e = 0; e < ds.num_episodes(); ++e)
        for (int64_t f = ds.frames.episode_offsets[e]; f < ds.frames.episode_offsets[e + 1]; ++f)
          samples[e] += ds.reading_label(std::size_t(ds.frames.reading[std::size_t(f)]), e) >= 0;
  }
  std::vector<Split> splits;
  try {
    splits = dataset_splits(ds, groups, sizes, opt.split);
  } catch (const UsageError&) {
    throw;
  } catch (const Error& e) {  // too few groups: say what was grouped by
    throw Error(std::string(e.what()) + " (grouped by " +
                (opt.group_column.empty() ? grouping_name(ds, "") : "--group-column " + opt.group_column) + ")");
  }

  CvResult r;
  r.options = opt;
  r.options.group_column = grouping_name(ds, opt.group_column);  // what the report says it grouped by
  r.options.spec = spec.str();
  // kNN folds use the spec's algorithm (auto: the tree from 4,096 training
  // readings). Both searches are exact, so the neighbours are the same; the
  // tree, built per fold, still makes the 100-fold reference protocol ~18 %
  // faster than the 8-query brute force (1.48 s against 1.80 s, 1 thread).
  const std::string fold_spec_text = spec.str();
  r.simulated = ds.is_simulated();
  r.classes = ds.classes;
  r.folds.resize(splits.size());
  int threads = opt.threads > 0 ? opt.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  if (!opt.fold_fn) threads = std::min<int>(threads, int(splits.size()));
  r.threads = threads;
  if (opt.fold_fn) threads = 1;  // one fold at a time: a fold_fn fold uses r.threads inside

  Progress bar("cv " + r.options.spec, splits.size(), "folds");
  std::atomic<std::size_t> next{0};
  std::mutex err_mu;
  std::exception_ptr err;
  auto worker = [&] {
    for (;;) {
      const std::size_t f = next.fetch_add(1);
      if (f >= splits.size()) return;
      {
        std::lock_guard<std::mutex> lk(err_mu);
        if (err) return;
      }
      try {
        throw_if_stop_requested();  // Python's Ctrl-C (src/interrupt.hpp)
        CvFold& fold = r.folds[f];
        const Split& s = splits[f];
        const auto tf = std::chrono::steady_clock::now();
        Evaluation ev;
        if (opt.fold_fn) {
          ev = opt.fold_fn(s, derive_seed(opt.split.seed, f));
          fold.fit_seconds = seconds_since(tf);
        } else {
          const ClassicalModel m = fit_classical_model(ds, s.train, fold_spec_text, derive_seed(opt.split.seed, f), 1);
          fold.fit_seconds = seconds_since(tf);
          const auto tp = std::chrono::steady_clock::now();
          ev = evaluate_classical(m, ds, s.test, opt.rule, opt.vote_window);
          fold.predict_seconds = seconds_since(tp);
        }
        fold.train_episodes = s.train.size();
        fold.test_episodes = s.test.size();
        fold.test_episode_ids = s.test;
        fold.episodes = ev.episodes;
        for (std::size_t e : s.train) fold.train_readings += samples[e];
        for (std::size_t e : s.test) fold.test_readings += samples[e];
        fold.balanced_accuracy = ev.reading.balanced_accuracy();
        fold.episode_balanced_accuracy = ev.episode.balanced_accuracy();
        for (std::size_t k = 0; k < kEpisodeRules; ++k)
          fold.episode_balanced_accuracy_by_rule[k] = ev.episode_by_rule[k].balanced_accuracy();
        fold.accuracy = ev.reading.accuracy();
        fold.reading = std::move(ev.reading);
        fold.episode = std::move(ev.episode);
        if (opt.progress) bar.advance();
      } catch (...) {
        std::lock_guard<std::mutex> lk(err_mu);
        if (!err) err = std::current_exception();
        return;
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& th : pool) th.join();
  bar.finish();
  if (err) std::rethrow_exception(err);

  std::vector<double> ba, eba, acc;
  std::vector<ConfusionMatrix> cms, ecms;
  r.pooled = ConfusionMatrix(K);
  r.episode_pooled = ConfusionMatrix(K);
  for (const auto& f : r.folds) {
    ba.push_back(f.balanced_accuracy);
    eba.push_back(f.episode_balanced_accuracy);
    acc.push_back(f.accuracy);
    cms.push_back(f.reading);
    ecms.push_back(f.episode);
    r.pooled += f.reading;
    r.episode_pooled += f.episode;
  }
  r.balanced_accuracy = mean_std(ba);
  r.episode_balanced_accuracy = mean_std(eba);
  r.accuracy = mean_std(acc);
  for (std::size_t k = 0; k < kEpisodeRules; ++k) {
    std::vector<double> v;
    for (const auto& f : r.folds) v.push_back(f.episode_balanced_accuracy_by_rule[k]);
    r.episode_by_rule[k] = mean_std(v);
  }
  r.confusion = mean_normalised(cms);
  r.episode_confusion = mean_normalised(ecms);
  r.unscored = unlabelled_episodes(sizes);
  r.elapsed_seconds = seconds_since(t0);
  return r;
}

nlohmann::json cv_json(const CvResult& r) {
  const std::size_t K = r.classes.size();
  auto matrix = [&](const std::vector<double>& m) {
    nlohmann::json rows = nlohmann::json::array();
    for (std::size_t t = 0; t < K; ++t) rows.push_back(std::vector<double>(m.begin() + long(t * K), m.begin() + long((t + 1) * K)));
    return rows;
  };
  auto counts = [&](const ConfusionMatrix& c) {
    nlohmann::json rows = nlohmann::json::array();
    for (std::size_t t = 0; t < K; ++t) rows.push_back(std::vector<int64_t>(c.counts.begin() + long(t * K), c.counts.begin() + long((t + 1) * K)));
    return rows;
  };
  auto per_class = [&](const ConfusionMatrix& c) {
    nlohmann::json a = nlohmann::json::array();
    for (std::size_t k = 0; k < K; ++k)
      a.push_back({{"class", r.classes[k]}, {"index", k}, {"correct", c.at(k, k)}, {"total", c.support(k)},
                   {"accuracy", c.support(k) ? double(c.at(k, k)) / double(c.support(k)) : 0.0}});
    return a;
  };
  nlohmann::json j;
  j["data"] = r.data;
  j["simulated"] = r.simulated;
  j["model"] = r.options.spec;
  j["scheme"] = split_scheme_name(r.options.split.scheme);
  j["folds"] = r.folds.size();
  j["train_frac"] = r.options.split.train_frac;
  j["seed"] = r.options.split.seed;
  j["group_column"] = r.options.group_column;  // run_cv resolved it (grouping_name)
  j["classes"] = r.classes;
  j["sample"] = r.options.sample;  // what "reading" (the first level) and train/test_readings count
  j["threads"] = r.threads;
  j["elapsed_seconds"] = r.elapsed_seconds;
  j["episodes_not_scored"] = r.unscored;
  j["reading"] = {{"balanced_accuracy", {{"mean", r.balanced_accuracy.mean}, {"std", r.balanced_accuracy.std}}},
                  {"accuracy", {{"mean", r.accuracy.mean}, {"std", r.accuracy.std}}},
                  {"confusion_normalised_mean", matrix(r.confusion)},
                  {"confusion_counts", counts(r.pooled)},
                  {"per_class", per_class(r.pooled)}};
  nlohmann::json by_rule;
  for (EpisodeRule rule : kAllEpisodeRules) {
    const MeanStd& m = r.episode_by_rule[std::size_t(rule)];
    by_rule[episode_rule_name(rule)] = {{"mean", m.mean}, {"std", m.std}};
  }
  j["episode"] = {{"rule", episode_rule_name(r.options.rule)},
                  {"vote", vote_span_json(r.options.vote_window)},
                  {"balanced_accuracy",
                   {{"mean", r.episode_balanced_accuracy.mean}, {"std", r.episode_balanced_accuracy.std}}},
                  {"balanced_accuracy_by_rule", by_rule},
                  {"confusion_normalised_mean", matrix(r.episode_confusion)},
                  {"confusion_counts", counts(r.episode_pooled)},
                  {"per_class", per_class(r.episode_pooled)}};
  nlohmann::json folds = nlohmann::json::array();
  for (const auto& f : r.folds)
    folds.push_back({{"balanced_accuracy", f.balanced_accuracy},
                     {"episode_balanced_accuracy", f.episode_balanced_accuracy},
                     {"episode_balanced_accuracy_by_rule",
                      [&] {
                        nlohmann::json b;
                        for (EpisodeRule rule : kAllEpisodeRules)
                          b[episode_rule_name(rule)] = f.episode_balanced_accuracy_by_rule[std::size_t(rule)];
                        return b;
                      }()},
                     {"accuracy", f.accuracy},
                     {"train_episodes", f.train_episodes},
                     {"test_episodes", f.test_episodes},
                     {"train_readings", f.train_readings},
                     {"test_readings", f.test_readings},
                     {"fit_seconds", f.fit_seconds},
                     {"predict_seconds", f.predict_seconds},
                     {"test_episode_ids", f.test_episode_ids},
                     {"episodes", episode_outcomes_json(f.episodes)}});
  j["per_fold"] = folds;
  return j;
}

namespace {

// The episodes whose vote was wrong in at least one fold, most often wrong
// first: which grasps a model cannot get, not only how many.
std::string episodes_voted_wrong_markdown(const CvResult& r) {
  struct Tally {
    int label = 0;
    std::size_t tested = 0, wrong = 0;
    double reading_accuracy = 0;
    std::map<int, std::size_t> votes;
  };
  std::map<std::size_t, Tally> by_episode;
  for (const auto& f : r.folds)
    for (const auto& o : f.episodes) {
      Tally& t = by_episode[o.episode];
      t.label = o.label;
      ++t.tested;
      t.wrong += o.vote != o.label;
      t.reading_accuracy += o.reading_accuracy();
      ++t.votes[o.vote];
    }
  std::vector<std::pair<std::size_t, Tally>> wrong;
  for (const auto& [e, t] : by_episode)
    if (t.wrong > 0) wrong.emplace_back(e, t);
  std::stable_sort(wrong.begin(), wrong.end(), [](const auto& a, const auto& b) {
    return double(a.second.wrong) / double(a.second.tested) > double(b.second.wrong) / double(b.second.tested);
  });
  const auto name = [&](int k) { return k >= 0 && std::size_t(k) < r.classes.size() ? r.classes[std::size_t(k)] : "?"; };
  std::string s = "\n## Episodes voted wrong (" + std::to_string(wrong.size()) + " of " +
                  std::to_string(by_episode.size()) + " tested)\n\n";
  if (wrong.empty()) return s + "None.\n";
  s += "| episode | class | folds wrong / tested | votes | mean reading accuracy |\n|---|---|---|---|---|\n";
  const std::size_t shown = std::min<std::size_t>(wrong.size(), 20);
  for (std::size_t i = 0; i < shown; ++i) {
    const auto& [e, t] = wrong[i];
    std::string votes;
    for (const auto& [k, n] : t.votes) votes += (votes.empty() ? "" : ", ") + name(k) + " x" + std::to_string(n);
    char buf[160];
    std::snprintf(buf, sizeof buf, " | %zu / %zu | %s | %.3f |\n", t.wrong, t.tested, votes.c_str(),
                  t.reading_accuracy / double(t.tested));
    s += "| " + std::to_string(e) + " | " + name(t.label) + buf;
  }
  if (wrong.size() > shown) s += "\n... and " + std::to_string(wrong.size() - shown) + " more (all in `--json`).\n";
  return s;
}

}  // namespace

std::string cv_markdown(const CvResult& r) {
  const std::size_t K = r.classes.size();
  std::string s;
  char buf[512];
  s += "# Cross-validation: " + r.options.spec + "\n\n";
  if (r.simulated) s += "**SIMULATED DATA** (not a recording).\n\n";
  std::snprintf(buf, sizeof buf,
                "- data: `%s`\n- scheme: %s, %zu folds%s, groups: %s, seed %llu\n- threads: %d, elapsed %.2f s\n\n",
                r.data.c_str(), split_scheme_name(r.options.split.scheme), r.folds.size(),
                r.options.split.scheme == SplitScheme::Paper
                    ? (", train fraction " + std::to_string(r.options.split.train_frac).substr(0, 4) + " per class").c_str()
                    : "",
                r.options.group_column.c_str(),
                static_cast<unsigned long long>(r.options.split.seed), r.threads, r.elapsed_seconds);
  s += buf;
  if (r.options.vote_window)
    s += "Episodes are decided over their last " + std::to_string(r.options.vote_window) +
         " labelled predictions, as `plies run --vote " + std::to_string(r.options.vote_window) + "` decides.\n\n";
  if (!r.unscored.empty()) {
    s += "Not scored: " + std::to_string(r.unscored.size()) + " episodes have no labelled reading (" +
         episode_list(r.unscored) + ").\n\n";
  }
  s += "| level | balanced accuracy (mean +- std over folds) | accuracy |\n|---|---|---|\n";
  const std::string& unit = r.options.sample;  // "reading" or "frame"
  std::snprintf(buf, sizeof buf, "| %s | %.3f +- %.3f | %.3f +- %.3f |\n", unit.c_str(), r.balanced_accuracy.mean,
                r.balanced_accuracy.std, r.accuracy.mean, r.accuracy.std);
  s += buf;
  for (EpisodeRule rule : kAllEpisodeRules) {
    const MeanStd& m = r.episode_by_rule[std::size_t(rule)];
    std::snprintf(buf, sizeof buf, "| episode (%s)%s | %.3f +- %.3f | |\n", episode_rule_name(rule),
                  rule == r.options.rule ? ", reported" : "", m.mean, m.std);
    s += buf;
  }
  s += "\n";
  s += "## Average normalised confusion matrix, " + unit + "s\n\n" + confusion_markdown(r.confusion, r.classes) + "\n";
  s += std::string("## Average normalised confusion matrix, episodes (") + episode_rule_name(r.options.rule) +
       ")\n\n" + confusion_markdown(r.episode_confusion, r.classes) +
       "\n";
  s += "## Per class (pooled over folds)\n\n| class | " + unit + "s correct / total | accuracy | episodes correct / "
       "total | accuracy |\n|---|---|---|---|---|\n";
  for (std::size_t k = 0; k < K; ++k) {
    const auto rs = r.pooled.support(k), es = r.episode_pooled.support(k);
    std::snprintf(buf, sizeof buf, "| %s | %lld / %lld | %.3f | %lld / %lld | %.3f |\n", r.classes[k].c_str(),
                  static_cast<long long>(r.pooled.at(k, k)), static_cast<long long>(rs),
                  rs ? double(r.pooled.at(k, k)) / double(rs) : 0.0, static_cast<long long>(r.episode_pooled.at(k, k)),
                  static_cast<long long>(es), es ? double(r.episode_pooled.at(k, k)) / double(es) : 0.0);
    s += buf;
  }
  s += episodes_voted_wrong_markdown(r);
  return s;
}

}  // namespace plies
