// engine_check: a small C++ user of the installed engine (tests/install).
//
//   engine_check MODEL run EPISODE.csv   one row per reading: index,label,p_0..p_K-1
//                                        (as `plies predict` writes them), then
//                                        "decision RULE NAME" for each rule, voted
//                                        over every reading of the episode
//   engine_check MODEL synth N           the N readings controller.c synthesises,
//                                        as an episode CSV under the model's channel names
//
// run picks its columns by the model's channel names from the CSV's header,
// so a raw recording with extra columns (eFlesh: two boards) reads as is.
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <plies/infer/engine.hpp>
#include <plies/infer/vote.hpp>
#include <plies/src/error.hpp>

namespace {

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string cell;
  while (std::getline(ss, cell, ',')) out.push_back(cell);
  return out;
}

int run(plies::Engine& eng, const std::string& path) {
  std::ifstream in(path);
  std::string line;
  if (!in || !std::getline(in, line)) {
    std::fprintf(stderr, "engine_check: %s: cannot read a header row\n", path.c_str());
    return 1;
  }
  const std::vector<std::string> header = split(line);
  std::vector<std::size_t> cols;
  for (const std::string& ch : eng.model().channels) {
    std::size_t c = 0;
    while (c < header.size() && header[c] != ch) ++c;
    if (c == header.size()) {
      std::fprintf(stderr, "engine_check: %s: no column '%s' (a channel of the model)\n", path.c_str(), ch.c_str());
      return 1;
    }
    cols.push_back(c);
  }
  std::vector<std::vector<float>> rows;
  for (std::size_t r = 2; std::getline(in, line); ++r) {
    if (line.empty()) continue;
    const std::vector<std::string> cells = split(line);
    std::vector<float> v;
    for (std::size_t c : cols) {
      float x = 0;
      // from_chars, as plies' CSV importer parses, so both see the same floats.
      const auto res = c < cells.size() ? std::from_chars(cells[c].data(), cells[c].data() + cells[c].size(), x)
                                        : std::from_chars_result{nullptr, std::errc::invalid_argument};
      if (res.ec != std::errc()) {
        std::fprintf(stderr, "engine_check: %s: line %zu, column %zu: not a number\n", path.c_str(), r, c + 1);
        return 1;
      }
      v.push_back(x);
    }
    rows.push_back(std::move(v));
  }
  if (rows.empty()) {
    std::fprintf(stderr, "engine_check: %s: no readings\n", path.c_str());
    return 1;
  }
  plies::Vote vote(rows.size(), eng.classes());  // the whole episode, as `plies predict --episodes`
  plies::Prediction p;
  eng.reset();
  vote.reset();
  for (std::size_t i = 0; i < rows.size(); ++i) {
    eng.push(rows[i].data(), rows[i].size(), p);
    std::printf("%zu,%d", i, p.valid ? p.label : -1);
    for (std::size_t k = 0; k < eng.classes(); ++k) std::printf(",%.6g", double(p.proba[k]));
    std::printf("\n");
    vote.add(p);
  }
  for (plies::EpisodeRule rule : plies::kAllEpisodeRules) {
    const int d = vote.decide(rule);
    std::printf("decision %s %s\n", plies::episode_rule_name(rule), d >= 0 ? eng.class_names()[std::size_t(d)].c_str() : "(none)");
  }
  return 0;
}

// The readings of controller.c's read_sensor(), same arithmetic.
int synth(const plies::Engine& eng, long n) {
  const auto& names = eng.model().channels;
  for (std::size_t c = 0; c < names.size(); ++c) std::printf("%s%s", c ? "," : "", names[c].c_str());
  std::printf("\n");
  for (long t = 0; t < n; ++t) {
    for (std::size_t c = 0; c < names.size(); ++c) {
      const float r = 1000.0f + 40.0f * (float)std::sin(0.02 * (double)t + double(c)) + (float)(int(c) * 10);
      std::printf("%s%.9g", c ? "," : "", double(r));  // 9 digits: reads back as the same float
    }
    std::printf("\n");
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc != 4) {
    std::fprintf(stderr, "usage: engine_check MODEL run EPISODE.csv | engine_check MODEL synth N\n");
    return 2;
  }
  try {
    plies::Engine eng = plies::Engine::open(argv[1]);
    const std::string what = argv[2];
    if (what == "run") return run(eng, argv[3]);
    if (what == "synth") return synth(eng, std::atol(argv[3]));
    std::fprintf(stderr, "engine_check: '%s': expected run or synth\n", argv[2]);
    return 2;
  } catch (const plies::Error& e) {
    std::fprintf(stderr, "engine_check: %s\n", e.what());
    return 1;
  }
}
