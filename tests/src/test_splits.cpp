// Episode-grouped splits: no group on both sides, the paper protocol's
// per-class fractions, scikit-learn's GroupKFold assignment, determinism,
// and clear errors for impossible requests.
#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include "src/error.hpp"
#include "src/splits.hpp"

using namespace plies;

namespace {

struct Episodes {
  std::vector<int32_t> labels;
  std::vector<int64_t> groups;
  std::vector<std::size_t> sizes;
  std::vector<std::string> classes{"0", "1", "2", "3"};
};

// Episodes per class 20/12/11/11 (the reference data set), one group each.
Episodes reference_like() {
  Episodes s;
  const int per[4] = {20, 12, 11, 11};
  for (int k = 0; k < 4; ++k)
    for (int i = 0; i < per[k]; ++i) {
      s.labels.push_back(k);
      s.groups.push_back(int64_t(s.labels.size() - 1));
      s.sizes.push_back(300 + std::size_t(i));
    }
  return s;
}

void expect_disjoint_groups(const Episodes& s, const Split& sp) {
  std::set<int64_t> tr, te;
  for (auto e : sp.train) tr.insert(s.groups[e]);
  for (auto e : sp.test) te.insert(s.groups[e]);
  for (auto g : te) EXPECT_EQ(tr.count(g), 0u) << "group " << g << " on both sides";
}

}  // namespace

TEST(Splits, PaperDrawsTrainFracPerClass) {
  const Episodes s = reference_like();
  SplitOptions o;
  o.folds = 50;
  o.seed = 3;
  const auto splits = make_splits(s.labels, s.groups, s.sizes, s.classes, o);
  ASSERT_EQ(splits.size(), 50u);
  const std::size_t want[4] = {16, 10, 9, 9};  // round(0.8 n)
  std::set<std::vector<std::size_t>> distinct;
  for (const auto& sp : splits) {
    expect_disjoint_groups(s, sp);
    EXPECT_EQ(sp.train.size() + sp.test.size(), s.labels.size());
    std::size_t per[4] = {};
    for (auto e : sp.train) ++per[s.labels[e]];
    for (int k = 0; k < 4; ++k) EXPECT_EQ(per[k], want[k]);
    distinct.insert(sp.test);
  }
  EXPECT_GT(distinct.size(), 45u);  // the folds differ
  EXPECT_EQ(make_splits(s.labels, s.groups, s.sizes, s.classes, o)[7].test, splits[7].test);  // deterministic
}

TEST(Splits, GroupsNeverStraddle) {
  Episodes s = reference_like();
  for (std::size_t e = 0; e < s.groups.size(); ++e) s.groups[e] = int64_t(e / 3);  // sessions of 3 episodes
  for (auto scheme : {SplitScheme::Paper, SplitScheme::GroupKFold, SplitScheme::StratifiedGroupKFold}) {
    SplitOptions o;
    o.scheme = scheme;
    o.folds = scheme == SplitScheme::Paper ? 20 : 5;
    const auto splits = make_splits(s.labels, s.groups, s.sizes, s.classes, o);
    std::vector<int> tested(s.labels.size(), 0);
    for (const auto& sp : splits) {
      expect_disjoint_groups(s, sp);
      for (auto e : sp.test) ++tested[e];
    }
    if (scheme != SplitScheme::Paper) {  // k-fold: every episode tested exactly once
      for (int t : tested) EXPECT_EQ(t, 1);
    }
  }
}

TEST(Splits, GroupKFoldMatchesScikitLearn) {
  // sklearn GroupKFold(3) with group sizes {0:10, 1:8, 2:6, 3:5, 4:3}: groups
  // largest first onto the lightest fold: 0->f0, 1->f1, 2->f2, 3->f2, 4->f1.
  Episodes s;
  s.labels = {0, 1, 0, 1, 0};
  s.groups = {0, 1, 2, 3, 4};
  s.sizes = {10, 8, 6, 5, 3};
  SplitOptions o;
  o.scheme = SplitScheme::GroupKFold;
  o.folds = 3;
  const auto sp = make_splits(s.labels, s.groups, s.sizes, {"a", "b"}, o);
  EXPECT_EQ(sp[0].test, (std::vector<std::size_t>{0}));
  EXPECT_EQ(sp[1].test, (std::vector<std::size_t>{1, 4}));
  EXPECT_EQ(sp[2].test, (std::vector<std::size_t>{2, 3}));
}

TEST(Splits, StratifiedGroupKFoldBalancesClasses) {
  const Episodes s = reference_like();
  SplitOptions o;
  o.scheme = SplitScheme::StratifiedGroupKFold;
  o.folds = 5;
  const auto sp = make_splits(s.labels, s.groups, s.sizes, s.classes, o);
  for (const auto& f : sp) {
    std::size_t per[4] = {};
    for (auto e : f.test) ++per[s.labels[e]];
    EXPECT_GE(per[0], 3u);  // 20 episodes over 5 folds: about 4 each
    EXPECT_LE(per[0], 5u);
    for (int k = 1; k < 4; ++k) EXPECT_GE(per[k], 1u);
  }
}

TEST(Splits, ImpossibleRequestsAreClearErrors) {
  Episodes s = reference_like();
  SplitOptions o;
  o.train_frac = 1.0;
  EXPECT_THROW(make_splits(s.labels, s.groups, s.sizes, s.classes, o), UsageError);
  o.train_frac = 0.8;
  o.folds = 0;
  EXPECT_THROW(make_splits(s.labels, s.groups, s.sizes, s.classes, o), UsageError);
  o.scheme = SplitScheme::GroupKFold;
  o.folds = 1000;
  EXPECT_THROW(make_splits(s.labels, s.groups, s.sizes, s.classes, o), UsageError);
  // A class with a single episode cannot be both trained and tested.
  s.labels.push_back(3);
  for (auto& l : s.labels)
    if (l == 3) l = 2;
  s.labels.back() = 3;
  s.groups.push_back(999);
  s.sizes.push_back(10);
  o = SplitOptions{};
  try {
    make_splits(s.labels, s.groups, s.sizes, s.classes, o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("class '3' has 1 episode"), std::string::npos) << e.what();
  }
}

TEST(Splits, EpisodesWithoutLabelledReadingsTakeNoPart) {
  Episodes s = reference_like();
  s.sizes[0] = 0;
  const auto sp = make_splits(s.labels, s.groups, s.sizes, s.classes, SplitOptions{});
  for (const auto& f : sp) {
    EXPECT_EQ(std::count(f.train.begin(), f.train.end(), 0u), 0);
    EXPECT_EQ(std::count(f.test.begin(), f.test.end(), 0u), 0);
  }
}

// Stored groups are what an unspecified grouping means (docs/dataset-format.md:
// "Absent: one group per episode"); cv had grouped by episode unless told
// --group-column groups, so sessions straddled folds without a word.
TEST(Splits, StoredGroupsAreTheDefaultGrouping) {
  Dataset ds;
  ds.channels = {"x"};
  ds.classes = {"a", "b"};
  const float r[2] = {0, 1};
  for (int e = 0; e < 4; ++e) ds.add_episode(r, 2, e % 2);
  EXPECT_EQ(episode_groups(ds, ""), (std::vector<int64_t>{0, 1, 2, 3}));
  EXPECT_EQ(grouping_name(ds, ""), "episode");
  ds.groups = {7, 7, 9, 9};
  EXPECT_EQ(episode_groups(ds, ""), ds.groups);
  EXPECT_EQ(grouping_name(ds, ""), "groups");
  EXPECT_EQ(episode_groups(ds, "episode"), (std::vector<int64_t>{0, 1, 2, 3}));
  EXPECT_EQ(grouping_name(ds, "episode"), "episode");
}

// A class in one group is legal but can never be decided right where it is
// tested: cv and sweep say so.
TEST(Splits, AClassInOneGroupIsNamed) {
  Dataset ds;
  ds.channels = {"x"};
  ds.classes = {"a", "b", "c"};
  const float r[2] = {0, 1};
  for (int e = 0; e < 6; ++e) ds.add_episode(r, 2, e < 2 ? 0 : e < 4 ? 1 : 2);  // a a b b c c
  const auto sizes = labelled_sizes(ds);
  EXPECT_TRUE(classes_in_one_group(ds, episode_groups(ds, "episode"), sizes).empty());
  ds.groups = {0, 1, 0, 1, 5, 5};  // c: both episodes in group 5
  const auto notes = classes_in_one_group(ds, episode_groups(ds, "groups"), sizes);
  ASSERT_EQ(notes.size(), 1u);
  EXPECT_EQ(notes[0], "class 'c' has all its episodes (2) in one group: a fold that tests them trains on none of the "
                      "class, so they cannot be decided right there");
}

// More classes than the engine and the vote hold: refused before training
// (a 42-class set had trained, then the engine refused the model).
TEST(Splits, MoreClassesThanTheEngineHoldsAreRefused) {
  Dataset ds;
  ds.channels = {"x"};
  for (std::size_t k = 0; k <= kMostClassesLearned; ++k) {
    ds.classes.push_back("c" + std::to_string(k));
    const float v = float(k);
    ds.add_episode(&v, 1, int32_t(k));
  }
  try {
    require_two_classes(ds);
    FAIL() << "33 classes accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("33 classes; plies learns at most 32"), std::string::npos) << e.what();
  }
  ds.classes.pop_back();
  ds.labels.back() = 0;
  EXPECT_NO_THROW(require_two_classes(ds));
}
