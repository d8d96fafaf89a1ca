#include "src/splits.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>
#include <numeric>
#include <set>

#include "src/error.hpp"
#include "src/metrics.hpp"
#include "src/number_text.hpp"
#include "src/rng.hpp"

namespace plies {

SplitScheme parse_split_scheme(const std::string& name) {
  if (name == "paper") return SplitScheme::Paper;
  if (name == "group-kfold") return SplitScheme::GroupKFold;
  if (name == "stratified-group-kfold") return SplitScheme::StratifiedGroupKFold;
  throw UsageError("unknown split scheme '" + name + "' (known: paper, group-kfold, stratified-group-kfold)");
}

const char* split_scheme_name(SplitScheme s) {
  switch (s) {
    case SplitScheme::Paper: return "paper";
    case SplitScheme::GroupKFold: return "group-kfold";
    case SplitScheme::StratifiedGroupKFold: return "stratified-group-kfold";
  }
  return "?";
}

void require_two_classes(const Dataset& ds) {
  if (ds.num_classes() > kMostClassesLearned)
    throw Error(in_file(ds, std::to_string(ds.num_classes()) + " classes; plies learns at most " +
                                std::to_string(kMostClassesLearned) +
                                " (what the engine's predictions and the episode vote hold)"));
  const ClassCounts c = count_classes(ds);
  std::vector<std::string> seen;
  for (std::size_t k = 0; k < c.readings.size(); ++k)
    if (c.readings[k]) seen.push_back(ds.classes[k]);
  if (seen.size() >= 2) return;
  throw Error(in_file(ds, seen.empty() ? std::string("no labelled reading: nothing to learn from")
                                       : "every labelled reading is of class '" + seen[0] +
                                             "'; a classifier needs labelled readings of at least 2 classes"));
}

Split train_split(const Dataset& ds, const std::vector<std::size_t>& sizes, double train_frac, uint64_t seed,
                  const std::string& column) {
  require_two_classes(ds);
  if (train_frac >= 1.0) {
    Split split;
    for (std::size_t e = 0; e < ds.num_episodes(); ++e)
      if (sizes[e]) split.train.push_back(e);
    return split;
  }
  SplitOptions so;
  so.scheme = SplitScheme::Paper;
  so.folds = 1;
  so.train_frac = train_frac;
  so.seed = seed;
  try {
    return dataset_splits(ds, episode_groups(ds, column), sizes, so)[0];
  } catch (const Error& e) {  // what to do instead: train without a held-out share
    throw Error(std::string(e.what()) + "; --train-frac 1 trains on every episode, with no held-out score");
  }
}

std::vector<Split> dataset_splits(const Dataset& ds, const std::vector<int64_t>& groups,
                                  const std::vector<std::size_t>& sizes, const SplitOptions& opt) {
  try {
    return make_splits(ds.labels, groups, sizes, ds.classes, opt);
  } catch (const Error& e) {
    throw Error(in_file(ds, e.what()));
  }
}

std::vector<std::size_t> labelled_sizes(const Dataset& ds) {
  std::vector<std::size_t> s(ds.num_episodes(), 0);
  for (std::size_t e = 0; e < ds.num_episodes(); ++e)
    for (int64_t i = ds.episode_offsets[e]; i < ds.episode_offsets[e + 1]; ++i)
      if (ds.reading_label(std::size_t(i), e) >= 0) ++s[e];
  return s;
}

std::vector<std::size_t> unlabelled_episodes(const std::vector<std::size_t>& sizes) {
  std::vector<std::size_t> out;
  for (std::size_t e = 0; e < sizes.size(); ++e)
    if (sizes[e] == 0) out.push_back(e);
  return out;
}

std::string episode_list(const std::vector<std::size_t>& episodes) {
  std::string s;
  for (std::size_t i = 0; i < episodes.size() && i < 10; ++i) s += (i ? ", " : "") + std::to_string(episodes[i]);
  return episodes.size() > 10 ? s + ", ..." : s;
}

std::string grouping_name(const Dataset& ds, const std::string& column) {
  if (!column.empty()) return column;
  return ds.groups.empty() ? "episode" : "groups";
}

std::vector<std::string> classes_in_one_group(const Dataset& ds, const std::vector<int64_t>& groups,
                                              const std::vector<std::size_t>& sizes) {
  std::vector<std::set<int64_t>> in(ds.num_classes());
  std::vector<std::size_t> labelled(in.size(), 0);
  for (std::size_t e = 0; e < ds.num_episodes(); ++e)
    if (sizes[e] > 0 && ds.labels[e] >= 0 && std::size_t(ds.labels[e]) < in.size()) {
      in[std::size_t(ds.labels[e])].insert(groups[e]);
      ++labelled[std::size_t(ds.labels[e])];
    }
  std::vector<std::string> notes;
  for (std::size_t k = 0; k < in.size(); ++k)
    if (in[k].size() == 1)
      notes.push_back("class '" + ds.classes[k] + "' has all its episodes (" + std::to_string(labelled[k]) +
                      ") in one group: a fold that tests them trains on none of the class, so they cannot be decided "
                      "right there");
  return notes;
}

std::vector<int64_t> episode_groups(const Dataset& ds, const std::string& column) {
  const std::size_t E = ds.num_episodes();
  std::vector<int64_t> g(E);
  if (column.empty() && !ds.groups.empty()) return ds.groups;
  if (column.empty() || column == "episode") {
    std::iota(g.begin(), g.end(), int64_t(0));
    return g;
  }
  if (column == "groups" || column == "group") {
    if (ds.groups.empty()) throw UsageError("--group-column " + column + ": the dataset stores no groups");
    return ds.groups;
  }
  const MetaColumn* m = ds.meta(column);
  if (!m) {
    std::string known = "episode";
    if (!ds.groups.empty()) known += ", groups";
    for (const auto& c : ds.episode_meta) known += ", " + c.name;
    throw UsageError("--group-column '" + column + "': no such per-episode column (known: " + known + ")");
  }
  std::map<std::string, int64_t> ids;
  for (std::size_t e = 0; e < E; ++e) {
    const auto it = ids.emplace(m->text(e), int64_t(ids.size())).first;
    g[e] = it->second;
  }
  return g;
}

namespace {

std::string class_name(const std::vector<std::string>& classes, int32_t k) {
  return std::size_t(k) < classes.size() ? "'" + classes[std::size_t(k)] + "'" : std::to_string(k);
}

// Dense group ids 0..G-1 over the episodes that take part, in order of first appearance.
struct GroupTable {
  std::vector<std::vector<std::size_t>> episodes;  // [G] episode lists
  std::vector<std::vector<int64_t>> class_counts;  // [G, K] labelled readings per class
  std::vector<int64_t> size;                       // [G] labelled readings
  std::vector<std::set<int32_t>> classes;          // [G]
};

GroupTable group_table(const std::vector<int32_t>& labels, const std::vector<int64_t>& groups,
                       const std::vector<std::size_t>& sizes, std::size_t K) {
  GroupTable t;
  std::map<int64_t, std::size_t> dense;
  for (std::size_t e = 0; e < labels.size(); ++e) {
    if (sizes[e] == 0) continue;
    const auto [it, fresh] = dense.emplace(groups[e], t.episodes.size());
    if (fresh) {
      t.episodes.emplace_back();
      t.class_counts.emplace_back(K, 0);
      t.size.push_back(0);
      t.classes.emplace_back();
    }
    const std::size_t g = it->second;
    t.episodes[g].push_back(e);
    t.class_counts[g][std::size_t(labels[e])] += int64_t(sizes[e]);
    t.size[g] += int64_t(sizes[e]);
    t.classes[g].insert(labels[e]);
  }
  return t;
}

Split split_from_folds(const GroupTable& t, const std::vector<std::size_t>& fold_of, std::size_t f) {
  Split s;
  for (std::size_t g = 0; g < t.episodes.size(); ++g)
    for (std::size_t e : t.episodes[g]) (fold_of[g] == f ? s.test : s.train).push_back(e);
  std::sort(s.train.begin(), s.train.end());
  std::sort(s.test.begin(), s.test.end());
  return s;
}

}  // namespace

std::vector<Split> make_splits(const std::vector<int32_t>& labels, const std::vector<int64_t>& groups,
                               const std::vector<std::size_t>& sizes, const std::vector<std::string>& classes,
                               const SplitOptions& opt) {
  if (labels.size() != groups.size() || labels.size() != sizes.size())
    throw Error("splits: labels, groups and sizes differ in length");
  if (opt.folds < 1 || opt.folds > kMaxFolds)
    throw UsageError("--folds must be in [1, " + std::to_string(kMaxFolds) + "], not " + std::to_string(opt.folds));
  std::size_t K = classes.size();
  for (auto l : labels) K = std::max(K, std::size_t(l) + 1);
  const GroupTable t = group_table(labels, groups, sizes, K);
  const std::size_t G = t.episodes.size();
  if (G < 2) throw Error("splits: " + std::to_string(G) + " group(s) with labelled readings; at least 2 are needed");
  std::vector<Split> out;

  if (opt.scheme == SplitScheme::Paper) {
    if (!(opt.train_frac > 0.0 && opt.train_frac < 1.0))
      throw UsageError("--train-frac must be in (0, 1), got " + number_text(opt.train_frac));
    bool pure = true;
    for (const auto& c : t.classes) pure &= c.size() == 1;
    // Per class: its groups (pure groups) or, when groups mix classes, one pool.
    std::vector<std::vector<std::size_t>> pools;
    std::vector<int32_t> pool_class;
    if (pure) {
      std::map<int32_t, std::vector<std::size_t>> by_class;
      for (std::size_t g = 0; g < G; ++g) by_class[*t.classes[g].begin()].push_back(g);
      for (auto& [k, gs] : by_class) {
        if (gs.size() < 2)
          throw Error("class " + class_name(classes, k) + " has " + std::to_string(gs.size()) +
                      " episode group; the paper split needs at least 2 per class (one to train, one to test)");
        pools.push_back(gs);
        pool_class.push_back(k);
      }
    } else {
      std::vector<std::size_t> all(G);
      std::iota(all.begin(), all.end(), std::size_t(0));
      pools.push_back(all);
      pool_class.push_back(-1);
    }
    for (std::size_t f = 0; f < opt.folds; ++f) {
      Rng rng(derive_seed(opt.seed, f));
      std::vector<std::size_t> fold_of(G, 0);  // 0 test, 1 train
      for (auto pool : pools) {
        shuffle(pool.begin(), pool.end(), rng);
        const long n = long(pool.size());
        const long n_train = std::clamp(std::lround(opt.train_frac * double(n)), 1L, n - 1);
        for (long i = 0; i < n_train; ++i) fold_of[pool[std::size_t(i)]] = 1;
      }
      Split s;
      for (std::size_t g = 0; g < G; ++g)
        for (std::size_t e : t.episodes[g]) (fold_of[g] ? s.train : s.test).push_back(e);
      std::sort(s.train.begin(), s.train.end());
      std::sort(s.test.begin(), s.test.end());
      out.push_back(std::move(s));
    }
    return out;
  }

  if (opt.folds < 2) throw UsageError("--folds must be at least 2 for " + std::string(split_scheme_name(opt.scheme)));
  if (opt.folds > G)
    throw UsageError("--folds " + std::to_string(opt.folds) + " is more than the " + std::to_string(G) +
                     " groups with labelled readings");
  std::vector<std::size_t> fold_of(G, 0);
  if (opt.scheme == SplitScheme::GroupKFold) {
    std::vector<std::size_t> order(G);
    std::iota(order.begin(), order.end(), std::size_t(0));
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return t.size[a] > t.size[b]; });
    std::vector<int64_t> load(opt.folds, 0);
    for (std::size_t g : order) {
      const std::size_t f = std::size_t(std::min_element(load.begin(), load.end()) - load.begin());
      load[f] += t.size[g];
      fold_of[g] = f;
    }
  } else {
    // StratifiedGroupKFold (scikit-learn 1.2), groups in a seeded order, then
    // stably sorted by the spread of their class counts, largest first.
    std::vector<double> y_cnt(K, 0.0);
    for (std::size_t g = 0; g < G; ++g)
      for (std::size_t k = 0; k < K; ++k) y_cnt[k] += double(t.class_counts[g][k]);
    std::vector<std::size_t> order(G);
    std::iota(order.begin(), order.end(), std::size_t(0));
    Rng rng(derive_seed(opt.seed, 0x5367));
    shuffle(order.begin(), order.end(), rng);
    auto spread = [&](std::size_t g) {
      const MeanStd ms = [&] {
        double m = 0;
        for (auto v : t.class_counts[g]) m += double(v);
        m /= double(K);
        double ss = 0;
        for (auto v : t.class_counts[g]) ss += (double(v) - m) * (double(v) - m);
        return MeanStd{m, std::sqrt(ss / double(K))};
      }();
      return ms.std;
    };
    std::vector<double> sp(G);
    for (std::size_t g = 0; g < G; ++g) sp[g] = spread(g);
    std::stable_sort(order.begin(), order.end(), [&](std::size_t a, std::size_t b) { return sp[a] > sp[b]; });
    std::vector<std::vector<double>> per_fold(opt.folds, std::vector<double>(K, 0.0));
    for (std::size_t g : order) {
      std::size_t best = 0;
      double min_eval = std::numeric_limits<double>::infinity(), min_samples = min_eval;
      for (std::size_t f = 0; f < opt.folds; ++f) {
        for (std::size_t k = 0; k < K; ++k) per_fold[f][k] += double(t.class_counts[g][k]);
        double eval = 0.0;
        std::size_t used = 0;
        for (std::size_t k = 0; k < K; ++k) {
          if (y_cnt[k] == 0) continue;
          double m = 0, ss = 0;
          for (std::size_t q = 0; q < opt.folds; ++q) m += per_fold[q][k] / y_cnt[k];
          m /= double(opt.folds);
          for (std::size_t q = 0; q < opt.folds; ++q) ss += std::pow(per_fold[q][k] / y_cnt[k] - m, 2);
          eval += std::sqrt(ss / double(opt.folds));
          ++used;
        }
        for (std::size_t k = 0; k < K; ++k) per_fold[f][k] -= double(t.class_counts[g][k]);
        eval /= double(std::max<std::size_t>(used, 1));
        double samples = 0;
        for (std::size_t k = 0; k < K; ++k) samples += per_fold[f][k];
        const bool close = std::abs(eval - min_eval) <= 1e-8 + 1e-5 * std::abs(min_eval);
        if (eval < min_eval || (close && samples < min_samples)) {
          min_eval = eval;
          min_samples = samples;
          best = f;
        }
      }
      for (std::size_t k = 0; k < K; ++k) per_fold[best][k] += double(t.class_counts[g][k]);
      fold_of[g] = best;
    }
  }
  for (std::size_t f = 0; f < opt.folds; ++f) {
    Split s = split_from_folds(t, fold_of, f);
    if (s.test.empty()) throw Error("split: fold " + std::to_string(f) + " received no group");
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace plies
