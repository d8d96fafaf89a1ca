#include "datasets/importers.hpp"

#include <fnmatch.h>

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <map>
#include <set>

#include "src/csv.hpp"
#include "src/error.hpp"

namespace fs = std::filesystem;

namespace plies {
namespace {

std::vector<fs::path> sorted_entries(const fs::path& dir, bool directories) {
  std::vector<fs::path> out;
  for (const auto& e : fs::directory_iterator(dir)) {
    if (directories ? e.is_directory() : e.is_regular_file()) out.push_back(e.path());
  }
  std::sort(out.begin(), out.end());
  return out;
}

void require_dir(const std::string& dir) {
  std::error_code ec;
  if (!fs::is_directory(dir, ec)) throw Error(dir + ": no such directory");
}

std::string layer_name(int k) { return std::to_string(k) + (k == 1 ? " layer" : " layers"); }

bool is_integer(const std::string& s, long long& v) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return !s.empty() && r.ec == std::errc() && r.ptr == s.data() + s.size();
}

bool is_number(const std::string& s, double& v) {
  const auto r = std::from_chars(s.data(), s.data() + s.size(), v);
  return !s.empty() && r.ec == std::errc() && r.ptr == s.data() + s.size();
}

}  // namespace

Dataset import_reskin_dir(const std::string& dir, const ReskinDirOptions& opt) {
  require_dir(dir);
  constexpr std::size_t kChannels = 15;
  Dataset ds;
  for (int chip = 0; chip < 5; ++chip)
    for (const char* axis : {"x", "y", "z"}) ds.channels.push_back("m" + std::to_string(chip) + "_" + axis);
  ds.rate_hz = opt.rate_hz;
  ds.source = "imported: reskin-dir " + dir;
  MetaColumn class_folder{"class_folder", false, {}, {}}, episode{"episode", false, {}, {}};
  int max_class = -1;
  std::vector<float> rows;
  std::vector<int32_t> row_labels;
  for (const auto& cls : sorted_entries(dir, true)) {
    for (const auto& ep : sorted_entries(cls, true)) {
      const fs::path file = ep / opt.file_name;
      std::error_code ec;
      if (!fs::is_regular_file(file, ec)) throw Error(file.string() + ": missing episode file");
      CsvFile csv(file.string());
      if (opt.files_read) opt.files_read->push_back(file.string());
      if (csv.rows() == 0) throw Error(file.string() + ": empty episode (no readings)");
      rows.clear();
      row_labels.clear();
      int32_t episode_class = kUnlabelled;
      for (std::size_t r = 0; r < csv.rows(); ++r) {
        if (csv.row(r).size() != kChannels + 2)
          throw Error(csv.where(r) + "has " + std::to_string(csv.row(r).size()) +
                      " columns, expected 17 (15 magnetometer values, label, one more)");
        for (std::size_t c = 0; c < kChannels; ++c) rows.push_back(csv.number_f(r, c, ds.channels[c]));
        const long long label = csv.integer(r, kChannels, "label");
        if (label < 0 || label > 64)
          throw Error(csv.where(r) + "column 16 (label): " + std::to_string(label) +
                      " is not a layer count + 1 (expected 0..64)");
        const int32_t y = label == 0 ? kUnlabelled : int32_t(label - 1);
        if (y != kUnlabelled) {
          if (episode_class == kUnlabelled) episode_class = y;
          if (y != episode_class)
            throw Error(csv.where(r) + "column 16 (label): " + std::to_string(label) +
                        " differs from the episode's earlier label " + std::to_string(episode_class + 1));
        }
        row_labels.push_back(y);
      }
      if (episode_class == kUnlabelled)
        throw Error(file.string() + ": no labelled reading (every label is 0)");
      max_class = std::max(max_class, int(episode_class));
      ds.add_episode(rows.data(), csv.rows(), episode_class, nullptr, row_labels.data());
      class_folder.texts.push_back(cls.filename().string());
      episode.texts.push_back(ep.filename().string());
    }
  }
  if (ds.num_episodes() == 0) throw Error(dir + ": no episode folders found (expected DIR/<class>/<episode>/" + opt.file_name + ")");
  for (int k = 0; k <= max_class; ++k) ds.classes.push_back(layer_name(k));
  // Keep per-reading labels only where they carry information.
  if (std::none_of(ds.reading_labels.begin(), ds.reading_labels.end(), [](int32_t y) { return y == kUnlabelled; }))
    ds.reading_labels.clear();
  ds.episode_meta = {std::move(class_folder), std::move(episode)};
  ds.validate(dir);
  return ds;
}

Dataset import_csv_dir(const std::string& dir, const CsvDirOptions& opt) {
  require_dir(dir);
  if (!(opt.rate_hz > 0)) throw Error("--rate must be positive");
  CsvFile labels(opt.labels_file);
  if (opt.files_read) opt.files_read->push_back(opt.labels_file);
  if (labels.rows() < 2) throw Error(opt.labels_file + ": expected a header row and at least one label row");
  const auto& head = labels.row(0);
  auto column_of = [&](const std::string& name) -> std::size_t {
    for (std::size_t c = 0; c < head.size(); ++c)
      if (head[c] == name) return c;
    std::string have;
    for (auto h : head) have += (have.empty() ? "" : ", ") + std::string(h);
    throw Error(opt.labels_file + ":" + std::to_string(labels.line(0)) + ": no column '" + name +
                "' (columns: " + have + ")");
  };
  const std::size_t file_col = column_of(opt.file_column);
  const std::size_t label_col = column_of(opt.label_column);

  // Label strings per episode, in the labels file's order.
  std::vector<std::string> files, label_text;
  std::set<std::string> seen;
  for (std::size_t r = 1; r < labels.rows(); ++r) {
    const auto& row = labels.row(r);
    if (row.size() != head.size())
      throw Error(labels.where(r) + "has " + std::to_string(row.size()) + " columns, expected " +
                  std::to_string(head.size()));
    std::string f(row[file_col]), y(row[label_col]);
    if (f.empty()) throw Error(labels.where(r) + "column " + std::to_string(file_col + 1) + " (" + opt.file_column + "): empty file name");
    if (y.empty()) throw Error(labels.where(r) + "column " + std::to_string(label_col + 1) + " (" + opt.label_column + "): empty label");
    if (!seen.insert(f).second) throw Error(labels.where(r) + "file '" + f + "' is listed twice");
    files.push_back(f);
    label_text.push_back(y);
  }

  // Every episode CSV in DIR must have a label (the labels file itself excepted).
  const fs::path labels_abs = fs::weakly_canonical(opt.labels_file);
  for (const auto& p : sorted_entries(dir, false)) {
    if (p.extension() != ".csv" || fs::weakly_canonical(p) == labels_abs) continue;
    if (!seen.count(p.filename().string()))
      throw Error(p.string() + ": no label for this episode in " + opt.labels_file);
  }

  // Classes: explicit, or the sorted distinct labels (numerically if all integers).
  Dataset ds;
  if (!opt.classes.empty()) {
    for (std::size_t i = 0; i < opt.classes.size(); ++i)
      for (std::size_t k = 0; k < i; ++k)
        if (opt.classes[i] == opt.classes[k])
          throw UsageError("--classes names '" + opt.classes[i] + "' twice; each class once, in order");
    ds.classes = opt.classes;
  } else {
    std::set<std::string> distinct(label_text.begin(), label_text.end());
    ds.classes.assign(distinct.begin(), distinct.end());
    long long a, b;
    if (std::all_of(ds.classes.begin(), ds.classes.end(), [&](const std::string& s) { return is_integer(s, a); }))
      std::sort(ds.classes.begin(), ds.classes.end(), [&](const std::string& x, const std::string& y) {
        is_integer(x, a);
        is_integer(y, b);
        return a < b;
      });
  }
  std::map<std::string, int32_t> class_index;
  for (std::size_t k = 0; k < ds.classes.size(); ++k) class_index[ds.classes[k]] = int32_t(k);

  ds.rate_hz = opt.rate_hz;
  ds.source = "imported: csv " + dir;
  std::vector<std::size_t> picked;  // header columns kept as channels
  std::vector<std::string> header;  // header of the first episode, every file must match
  std::vector<float> rows;
  for (std::size_t e = 0; e < files.size(); ++e) {
    const fs::path file = fs::path(dir) / files[e];
    const auto it = class_index.find(label_text[e]);
    if (it == class_index.end()) {
      std::string known;
      for (const auto& c : ds.classes) known += (known.empty() ? "" : ", ") + c;
      throw Error(labels.where(e + 1) + "unknown label '" + label_text[e] + "' (expected one of: " + known + ")");
    }
    std::error_code ec;
    if (!fs::is_regular_file(file, ec))
      throw Error(labels.where(e + 1) + "episode file '" + file.string() + "' does not exist");
    CsvFile csv(file.string());
    if (opt.files_read) opt.files_read->push_back(file.string());
    if (csv.rows() == 0) throw Error(file.string() + ": empty file, expected a header row");
    std::vector<std::string> h(csv.row(0).begin(), csv.row(0).end());
    if (e == 0) {
      header = h;
      for (std::size_t c = 0; c < h.size(); ++c) {
        bool keep = opt.channel_patterns.empty();
        for (const auto& pat : opt.channel_patterns) keep |= fnmatch(pat.c_str(), h[c].c_str(), 0) == 0;
        if (keep) picked.push_back(c);
      }
      if (picked.empty()) throw Error(file.string() + ": no header column matches --channels");
      for (auto c : picked) ds.channels.push_back(h[c]);
    } else if (h != header) {
      throw Error(csv.where(0) + "header differs from the first episode's (" + (fs::path(dir) / files[0]).string() + ")");
    }
    if (csv.rows() < 2) throw Error(file.string() + ": empty episode (a header but no readings)");
    rows.clear();
    for (std::size_t r = 1; r < csv.rows(); ++r) {
      if (csv.row(r).size() != header.size())
        throw Error(csv.where(r) + "has " + std::to_string(csv.row(r).size()) + " columns, expected " +
                    std::to_string(header.size()));
      for (auto c : picked) rows.push_back(csv.number_f(r, c, header[c]));
    }
    ds.add_episode(rows.data(), csv.rows() - 1, it->second);
  }

  // Remaining columns of the labels file: per-episode metadata, numeric when every value is.
  for (std::size_t c = 0; c < head.size(); ++c) {
    if (c == label_col) continue;
    MetaColumn m;
    m.name = std::string(head[c]);
    m.is_numeric = c != file_col;
    for (std::size_t r = 1; r < labels.rows(); ++r) {
      m.texts.emplace_back(labels.row(r)[c]);
      double v;
      if (m.is_numeric && is_number(m.texts.back(), v)) m.numbers.push_back(v);
      else m.is_numeric = false;
    }
    if (m.is_numeric) m.texts.clear();
    else m.numbers.clear();
    ds.episode_meta.push_back(std::move(m));
  }
  ds.validate(dir);
  return ds;
}

}  // namespace plies
