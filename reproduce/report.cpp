#include "reproduce/report.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <sstream>

namespace plies::reproduce {

namespace {

using RefCell = policy::ReferenceCell;

std::string ref_success_text(const RefCell* rc) { return rc ? interval_text(rc->successes, kRefTrials) : "-"; }

std::string ref_detail_text(const RefCell* rc) {
  if (!rc) return "- | - | -";
  std::string s = rc->prediction_failures < 0 ? "-" : std::to_string(rc->prediction_failures) + "/10";
  const std::string att = rc->attempts_std < 0 ? std::string("1 (fixed)")
                                                : fmt2("%.1f +- %.1f", rc->attempts_mean, rc->attempts_std);
  return s + " | " + std::to_string(rc->grasp_failures) + "/10 | " + att;
}

std::string layers_text(int k) { return std::to_string(k) + (k == 1 ? " layer" : " layers"); }

}  // namespace

const std::vector<std::string>& reproduce_cloths() {
  static const std::vector<std::string> c = {"gray_towel", "white_towel", "patterned_cloth"};
  return c;
}

std::string fmt(const char* f, double a) {
  char b[64];
  std::snprintf(b, sizeof b, f, a);
  return b;
}

std::string fmt2(const char* f, double a, double c) {
  char b[96];
  std::snprintf(b, sizeof b, f, a, c);
  return b;
}

std::string interval_text(int k, int n) {
  const Interval w = wilson_interval(k, n);
  char b[96];
  std::snprintf(b, sizeof b, "%d/%d (%.2f-%.2f)", k, n, w.lo, w.hi);
  return b;
}

double mcnemar_p(int b, int c) {
  const int n = b + c, m = std::min(b, c);
  if (n == 0) return 1.0;
  double tail = 0.0;
  for (int i = 0; i <= m; ++i) tail += std::exp(std::lgamma(n + 1.0) - std::lgamma(i + 1.0) - std::lgamma(n - i + 1.0) -
                                                n * std::log(2.0));
  return std::min(1.0, 2.0 * tail);
}

const policy::CellResult* TrialTable::find(const std::string& cloth, const std::string& method) const {
  for (const auto& r : cells)
    if (r.spec.cloth == cloth && r.spec.method == method) return &r;
  return nullptr;
}

std::string trial_table_markdown(const TrialTable& t, const std::vector<std::string>& methods,
                                 const std::string& why_not_run) {
  std::ostringstream s;
  s << "| cloth | method | success (95 % Wilson) | prediction failure | grasp failure | attempts | "
       "reference success (of 10, 95 % Wilson) | ref. prediction failure | ref. grasp failure | ref. attempts |\n"
       "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : t.cells) {
    const RefCell* rc = policy::reference_cell(r.spec.cloth, r.spec.method, t.layers);
    s << policy::cell_markdown_row(r, ref_success_text(rc) + " | " + ref_detail_text(rc)) << "\n";
  }
  std::ostringstream only;
  for (const auto& rc : policy::kReferenceCells) {
    if (rc.layers != t.layers || std::find(methods.begin(), methods.end(), rc.method) != methods.end()) continue;
    only << "| " << rc.cloth << " | " << rc.method << " | " << ref_success_text(&rc) << " | " << ref_detail_text(&rc)
         << " |\n";
  }
  if (!only.str().empty())
    s << "\nReference rows not run here (" << why_not_run << "):\n\n"
      << "| cloth | method | reference success (of 10) | prediction failure | grasp failure | attempts |\n"
         "|---|---|---|---|---|---|\n"
      << only.str();
  return s.str();
}

plot::Panel interval_panel(const TrialTable& t, const std::vector<std::string>& methods, bool from_reference) {
  const auto& cloths = reproduce_cloths();
  plot::Panel p;
  p.title = from_reference ? "reference work, " + std::to_string(t.layers) + " layer" + (t.layers > 1 ? "s" : "") +
                                 " (10 real trials per cell)"
                           : "plies, " + std::to_string(t.layers) + " layer" + (t.layers > 1 ? "s" : "") + " (" +
                                 std::to_string(t.cells.empty() ? 0 : t.cells[0].spec.trials) +
                                 " SIMULATED trials per cell)";
  p.xlabel = "1 gray_towel (train)   2 white_towel   3 patterned_cloth";
  p.ylabel = "success rate, 95 % Wilson";
  const double nan = std::nan("");
  const double span = 0.6, tick = 0.03;
  for (std::size_t m = 0; m < methods.size(); ++m) {
    plot::Series s;
    s.name = methods[m];
    const double dx = methods.size() > 1 ? -span / 2 + span * double(m) / double(methods.size() - 1) : 0.0;
    bool any = false;
    for (std::size_t ci = 0; ci < cloths.size(); ++ci) {
      int k = -1, n = 0;
      if (from_reference) {
        if (const RefCell* rc = policy::reference_cell(cloths[ci], methods[m], t.layers)) k = rc->successes, n = kRefTrials;
      } else if (const auto* r = t.find(cloths[ci], methods[m])) {
        k = r->successes, n = r->spec.trials;
      }
      if (k < 0) continue;
      any = true;
      const Interval w = wilson_interval(k, n);
      const double x = double(ci + 1) + dx, rate = double(k) / n;
      s.x.insert(s.x.end(), {x, x, nan, x - tick, x + tick, nan});
      s.y.insert(s.y.end(), {w.lo, w.hi, nan, rate, rate, nan});
    }
    if (!any) s.name += from_reference ? " (not in ref.)" : " (not in plies)";
    p.series.push_back(std::move(s));
  }
  // Lines at 0 and 1: both panels on the same scale.
  const double x0 = 1.0 - span / 2 - 0.1, x1 = double(cloths.size()) + span / 2 + 0.1;
  p.series.push_back({"0 and 100 %", {x0, x1, nan, x0, x1}, {0.0, 0.0, nan, 1.0, 1.0}});
  return p;
}

PairedComparison compare_cells(const policy::CellResult& a, const policy::CellResult& b) {
  PairedComparison c;
  c.a_successes = a.successes;
  c.b_successes = b.successes;
  c.trials_a = a.spec.trials;
  c.trials_b = b.spec.trials;
  c.a_ci = wilson_interval(a.successes, a.spec.trials);
  c.b_ci = wilson_interval(b.successes, b.spec.trials);
  c.a_above = c.a_ci.lo > c.b_ci.hi;
  c.b_above = c.b_ci.lo > c.a_ci.hi;
  c.paired = a.trials.size() == b.trials.size() && !a.trials.empty();
  if (c.paired)
    for (std::size_t i = 0; i < a.trials.size(); ++i) {
      const bool sa = a.trials[i].outcome == policy::Outcome::Success;
      const bool sb = b.trials[i].outcome == policy::Outcome::Success;
      c.only_a += sa && !sb;
      c.only_b += sb && !sa;
    }
  c.p = mcnemar_p(c.only_a, c.only_b);
  return c;
}

nlohmann::json PairedComparison::json(const std::string& a_name, const std::string& b_name) const {
  return {{a_name, {{"successes", a_successes}, {"trials", trials_a}, {"ci", {a_ci.lo, a_ci.hi}}}},
          {b_name, {{"successes", b_successes}, {"trials", trials_b}, {"ci", {b_ci.lo, b_ci.hi}}}},
          {"mcnemar", {{a_name + "_only", only_a}, {b_name + "_only", only_b}, {"p", p}, {"paired", paired}}}};
}

Verdict belief_verdict(const std::vector<TrialTable>& tables) {
  Verdict v;
  v.json = nlohmann::json::array();
  const TrialTable* two = nullptr;
  for (const auto& t : tables)
    if (t.layers == 2) two = &t;
  std::ostringstream s;
  std::vector<std::string> outside, inside;
  for (const std::string cloth : {"white_towel", "patterned_cloth"}) {
    const auto* b = two ? two->find(cloth, "belief-tactile") : nullptr;
    const auto* f = two ? two->find(cloth, "feedback-tactile") : nullptr;
    if (!b || !f) {
      s << "- " << cloth << ": belief-tactile or feedback-tactile was not run; no comparison.\n";
      continue;
    }
    const PairedComparison c = compare_cells(*b, *f);
    const Interval &wb = c.a_ci, &wf = c.b_ci;
    s << "- **" << cloth << "**, 2 layers: belief-tactile " << interval_text(b->successes, b->spec.trials)
      << " vs feedback-tactile " << interval_text(f->successes, f->spec.trials) << ". ";
    if (c.a_above)
      s << "Belief-tactile is better by a margin **outside** the 95 % intervals (its lower end " << fmt("%.2f", wb.lo)
        << " is above feedback-tactile's upper end " << fmt("%.2f", wf.hi) << ").";
    else if (c.b_above)
      s << "Belief-tactile is **worse**: feedback-tactile's interval lies wholly above it.";
    else if (b->successes > f->successes)
      s << "Belief-tactile succeeds more often, but the intervals **overlap** (" << fmt2("%.2f-%.2f", wb.lo, wb.hi)
        << " and " << fmt2("%.2f-%.2f", wf.lo, wf.hi) << "): not a margin outside the confidence intervals.";
    else if (b->successes == f->successes)
      s << "The two succeed equally often: **no** margin.";
    else
      s << "Belief-tactile succeeds **less** often, within the intervals.";
    if (c.paired)
      s << " Paired on the same " << b->trials.size() << " stacks: belief-only successes " << c.only_a
        << ", feedback-only " << c.only_b << ", exact McNemar p = " << fmt("%.2g", c.p) << ".";
    s << "\n";
    (c.a_above ? outside : inside).push_back(cloth);
    v.json.push_back({{"cloth", cloth},
                      {"belief", {{"successes", b->successes}, {"trials", b->spec.trials}, {"ci", {wb.lo, wb.hi}}}},
                      {"feedback", {{"successes", f->successes}, {"trials", f->spec.trials}, {"ci", {wf.lo, wf.hi}}}},
                      {"intervals_separate", c.a_above},
                      {"belief_worse_outside_intervals", c.b_above},
                      {"mcnemar", {{"belief_only", c.only_a}, {"feedback_only", c.only_b}, {"p", c.p}}}});
  }
  std::ostringstream head;
  head << "**Does belief-tactile beat feedback-tactile on 2-layer grasps of the unseen cloths by a margin outside "
          "the confidence intervals?** ";
  if (!outside.empty() && inside.empty())
    head << "Yes, on both unseen cloths (simulated trials).";
  else if (!outside.empty())
    head << "Only on " << outside[0] << "; on " << inside[0] << " it does not.";
  else
    head << "No: on neither unseen cloth do the 95 % Wilson intervals separate in belief-tactile's favour.";
  head << "\n\n";
  v.markdown = head.str() + s.str();
  return v;
}

Verdict image_verdict(const std::vector<TrialTable>& tables) {
  static const char* kTactile = "feedback-tactile";
  static const char* kImage = "feedback-image";
  const std::string train_cloth = reproduce_cloths().front();
  Verdict v;
  v.json = {{"question", "does tactile feedback generalise to the unseen cloths better than images?"},
            {"methods", {kTactile, kImage}},
            {"alpha", kVerdictAlpha},
            {"data", "simulated"},
            {"cells", nlohmann::json::array()}};
  std::ostringstream s;
  std::vector<std::string> tactile_wins, image_wins, unclear, missing;
  for (const auto& t : tables) {
    for (std::size_t ci = 1; ci < reproduce_cloths().size(); ++ci) {
      const std::string& cloth = reproduce_cloths()[ci];
      const std::string where = cloth + ", " + layers_text(t.layers);
      const auto* ft = t.find(cloth, kTactile);
      const auto* fi = t.find(cloth, kImage);
      if (!ft || !fi) {
        missing.push_back(where);
        s << "- " << where << ": " << (ft ? kImage : kTactile) << " was not run; no comparison.\n";
        continue;
      }
      const PairedComparison c = compare_cells(*ft, *fi);
      const bool tactile_better = ft->successes > fi->successes && (c.a_above || (c.paired && c.p < kVerdictAlpha));
      const bool image_better = fi->successes > ft->successes && (c.b_above || (c.paired && c.p < kVerdictAlpha));
      s << "- **" << where << "**: feedback-tactile " << interval_text(ft->successes, ft->spec.trials)
        << " vs feedback-image " << interval_text(fi->successes, fi->spec.trials) << ". ";
      if (tactile_better)
        s << "Tactile is **better**" << (c.a_above ? ", outside the 95 % intervals." : " (the intervals overlap; the paired test decides).");
      else if (image_better)
        s << "Images are **better**" << (c.b_above ? ", outside the 95 % intervals." : " (the intervals overlap; the paired test decides).");
      else if (ft->successes == fi->successes)
        s << "They succeed equally often: **no difference**.";
      else
        s << (ft->successes > fi->successes ? "Tactile" : "Images") << " succeed more often, but **not by more than "
          << "chance** (intervals overlap, p >= " << fmt("%.2g", kVerdictAlpha) << ").";
      if (c.paired)
        s << " Paired on the same " << ft->trials.size() << " stacks: tactile-only successes " << c.only_a
          << ", image-only " << c.only_b << ", exact McNemar p = " << fmt("%.2g", c.p) << ".";
      // How much each loses from the training cloth (the generalisation gap).
      const auto* gt = t.find(train_cloth, kTactile);
      const auto* gi = t.find(train_cloth, kImage);
      nlohmann::json drop = nullptr;
      if (gt && gi) {
        s << " From " << train_cloth << ": tactile " << fmt("%.2f", gt->rate()) << " -> " << fmt("%.2f", ft->rate())
          << ", images " << fmt("%.2f", gi->rate()) << " -> " << fmt("%.2f", fi->rate()) << ".";
        drop = {{"tactile", gt->rate() - ft->rate()}, {"image", gi->rate() - fi->rate()}};
      }
      s << "\n";
      (tactile_better ? tactile_wins : image_better ? image_wins : unclear).push_back(where);
      nlohmann::json j = c.json("tactile", "image");
      j["cloth"] = cloth;
      j["layers"] = t.layers;
      j["intervals_separate"] = c.a_above || c.b_above;
      j["better"] = tactile_better ? "tactile" : image_better ? "image" : "neither";
      j["drop_from_training_cloth"] = drop;
      v.json["cells"].push_back(j);
    }
  }
  auto list = [](const std::vector<std::string>& v) {
    std::string out;
    for (std::size_t i = 0; i < v.size(); ++i) out += (i ? (i + 1 == v.size() ? " and " : ", ") : "") + v[i];
    return out;
  };
  const std::size_t judged = tactile_wins.size() + image_wins.size() + unclear.size();
  std::ostringstream head;
  std::string answer;
  head << "**Does tactile feedback generalise to the unseen cloths better than images?** ";
  if (judged == 0) {
    answer = "not answered";
    head << "Not answered: feedback-tactile and feedback-image were not both run on the unseen cloths.";
  } else if (tactile_wins.size() == judged) {
    answer = "yes";
    head << "**Yes** (SIMULATED trials): feedback-tactile beats feedback-image in every unseen cell ("
         << judged << " of " << judged << "), each by more than chance (paired exact McNemar p < "
         << fmt("%.2g", kVerdictAlpha) << " or separate 95 % intervals).";
  } else if (tactile_wins.empty()) {
    answer = "no";
    head << "**No** (SIMULATED trials): in none of the " << judged
         << " unseen cells does feedback-tactile beat feedback-image by more than chance";
    if (!image_wins.empty()) head << "; images are better in " << list(image_wins);
    head << ".";
  } else {
    answer = "partly";
    head << "**Partly** (SIMULATED trials): tactile is better in " << tactile_wins.size() << " of " << judged
         << " unseen cells (" << list(tactile_wins) << ")";
    if (!image_wins.empty()) head << ", images in " << list(image_wins);
    if (!unclear.empty()) head << "; no difference beyond chance in " << list(unclear);
    head << ".";
  }
  if (!missing.empty() && judged > 0) head << " Not compared: " << list(missing) << ".";
  head << "\n\n";
  v.json["answer"] = answer;
  v.markdown = head.str() + s.str();
  return v;
}

}  // namespace plies::reproduce
