#include "datasets/importers.hpp"

#include <fnmatch.h>

#include <algorithm>
#include <cctype>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <map>
#include <string_view>
#include <set>

#include "datasets/frames.hpp"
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

std::string lower(std::string s) {
  for (auto& c : s) c = char(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// The number in a frame's name: after an optional non-numeric prefix, the
// rest of the stem ("0.125", "frame_0012", "t_1.5"). A '-' that starts the
// stem is the number's sign ("-0.01" is before the episode), one after a
// prefix is part of it ("frame-0012").
bool name_number(const std::string& stem, double& v) {
  std::size_t i = 0;
  while (i < stem.size() && !std::isdigit(static_cast<unsigned char>(stem[i])) &&
         !(stem[i] == '.' && i + 1 < stem.size() && std::isdigit(static_cast<unsigned char>(stem[i + 1]))))
    ++i;
  if (i == 1 && stem[0] == '-') i = 0;
  return i < stem.size() && is_number(stem.substr(i), v) && std::isfinite(v);
}

// Reads every episode's frames (FrameImportOptions) into ds.frames.
// `folders[e]`: episode e's frame folder; `what[e]`: how errors name the episode.
void attach_frames(Dataset& ds, const std::vector<fs::path>& folders, const std::vector<std::string>& what,
                   const FrameImportOptions& fo, std::vector<std::string>* files_read) {
  if (!(fo.fps >= 0) || !std::isfinite(fo.fps)) throw UsageError("--frames-fps must be a finite number >= 0");
  if (!std::isfinite(fo.start_s)) throw UsageError("--frames-start must be finite");
  Frames& F = ds.frames;
  F = Frames{};
  F.episode_offsets.push_back(0);
  F.byte_offsets.push_back(0);
  std::string first;  // the first frame: what every other must match
  std::vector<double> intervals;
  for (std::size_t e = 0; e < folders.size(); ++e) {
    std::error_code ec;
    if (!fs::is_directory(folders[e], ec))
      throw Error(folders[e].string() + ": no frames folder for " + what[e] + " (--frames " + fo.dir +
                  " expects a folder of PNG or JPEG files per episode)");
    struct Named {
      double number;
      fs::path path;
    };
    std::vector<Named> files;
    for (const auto& p : sorted_entries(folders[e], false)) {
      const std::string name = p.filename().string();
      if (!name.empty() && name[0] == '.') continue;  // hidden files (editors, file managers)
      const std::string ext = lower(p.extension().string());
      if (ext != ".png" && ext != ".jpg" && ext != ".jpeg")
        throw Error(p.string() + ": not a frame (frames are .png, .jpg or .jpeg files)");
      double v;
      if (!name_number(p.stem().string(), v))
        throw Error(p.string() + ": no number in the file name (expected e.g. 0.125.png, a time in s, or frame_0012.png "
                    "with --frames-fps)");
      files.push_back({v, p});
    }
    if (files.empty()) throw Error(folders[e].string() + ": no PNG or JPEG frames for " + what[e]);
    std::stable_sort(files.begin(), files.end(), [](const Named& a, const Named& b) { return a.number < b.number; });
    const std::size_t n = ds.episode_length(e);
    const double last = double(n - 1) / ds.rate_hz;
    double prev = -1e300;
    for (std::size_t k = 0; k < files.size(); ++k) {
      const std::string path = files[k].path.string();
      if (k > 0 && files[k].number == files[k - 1].number)
        throw Error(path + ": the same number as " + files[k - 1].path.filename().string() + " (two frames at one time)");
      const double t = fo.fps > 0 ? fo.start_s + double(k) / fo.fps : files[k].number;
      if (t < 0 || t > last + 1e-9) {
        char buf[160];
        std::snprintf(buf, sizeof buf, ": time %.6g s is outside the episode's readings (0 .. %.6g s at %g Hz)", t, last,
                      ds.rate_hz);
        throw Error(path + buf);
      }
      FrameFile ff = read_frame_file(path);
      if (files_read) files_read->push_back(path);
      if (first.empty()) {
        first = path;
        F.width = ff.image.width;
        F.height = ff.image.height;
      } else if (ff.image.width != F.width || ff.image.height != F.height) {
        throw Error(path + ": " + std::to_string(ff.image.width) + " x " + std::to_string(ff.image.height) + ", expected " +
                    std::to_string(F.width) + " x " + std::to_string(F.height) + " like " + first +
                    " (every frame of a data set has one size)");
      }
      if (k > 0) intervals.push_back(t - prev);
      prev = t;
      F.encoded.insert(F.encoded.end(), ff.bytes.begin(), ff.bytes.end());
      F.byte_offsets.push_back(int64_t(F.encoded.size()));
      const auto row = std::min<std::size_t>(n - 1, std::size_t(std::floor(t * ds.rate_hz + 1e-9)));
      F.reading.push_back(ds.episode_offsets[e] + int64_t(row));
      F.timestamps.push_back(t);
    }
    F.episode_offsets.push_back(int64_t(F.reading.size()));
  }
  if (fo.fps > 0) {
    F.fps = fo.fps;
  } else if (!intervals.empty()) {  // nominal rate: the median interval between frames
    std::nth_element(intervals.begin(), intervals.begin() + std::ptrdiff_t(intervals.size() / 2), intervals.end());
    F.fps = intervals[intervals.size() / 2] > 0 ? 1.0 / intervals[intervals.size() / 2] : 0.0;
  }
  F.sensor_x = fo.sensor_x >= 0 ? fo.sensor_x : 0.5 * F.width;
  F.sensor_y = fo.sensor_y >= 0 ? fo.sensor_y : 0.5 * F.height;
  if (F.sensor_x > F.width || F.sensor_y > F.height)
    throw UsageError("--sensor-x/--sensor-y: (" + std::to_string(F.sensor_x) + ", " + std::to_string(F.sensor_y) +
                     ") is outside the " + std::to_string(F.width) + " x " + std::to_string(F.height) + " frames");
  F.crop = fo.crop >= 0 ? fo.crop : int(std::lround(0.75 * F.height));
  if (F.crop < 1 || F.crop > 4 * std::max(F.width, F.height))
    throw UsageError("--crop must be 1 .. " + std::to_string(4 * std::max(F.width, F.height)) + " pixels for " +
                     std::to_string(F.width) + " x " + std::to_string(F.height) + " frames");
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
  std::vector<fs::path> frame_folders;
  std::vector<std::string> frame_what;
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
      frame_folders.push_back(fs::path(opt.frames.dir) / cls.filename() / ep.filename());
      frame_what.push_back("episode " + (cls.filename() / ep.filename()).string());
    }
  }
  if (ds.num_episodes() == 0) throw Error(dir + ": no episode folders found (expected DIR/<class>/<episode>/" + opt.file_name + ")");
  for (int k = 0; k <= max_class; ++k) ds.classes.push_back(layer_name(k));
  // Keep per-reading labels only where they carry information.
  if (std::none_of(ds.reading_labels.begin(), ds.reading_labels.end(), [](int32_t y) { return y == kUnlabelled; }))
    ds.reading_labels.clear();
  ds.episode_meta = {std::move(class_folder), std::move(episode)};
  if (!opt.frames.dir.empty()) {
    require_dir(opt.frames.dir);
    attach_frames(ds, frame_folders, frame_what, opt.frames, opt.files_read);
  }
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
    std::vector<std::size_t> at;
    for (std::size_t c = 0; c < head.size(); ++c)
      if (head[c] == name) at.push_back(c);
    if (at.size() > 1)  // which one is meant cannot be guessed
      throw Error(labels.where(0) + "column '" + name + "' appears twice in the header (columns " +
                  std::to_string(at[0] + 1) + " and " + std::to_string(at[1] + 1) + ")");
    if (at.size() == 1) return at[0];
    std::string have;
    for (auto h : head) have += (have.empty() ? "" : ", ") + std::string(h);
    // One column holding separators of another kind: a semicolon- or tab-separated file.
    const bool other_separator = head.size() == 1 && std::string(head[0]).find_first_of(";\t") != std::string::npos;
    throw Error(opt.labels_file + ":" + std::to_string(labels.line(0)) + ": no column '" + name +
                "' (columns: " + have + ")" +
                (other_separator ? "; the header is one column: plies reads comma-separated files" : ""));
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

  // Every episode CSV in DIR must have a label (the labels file itself and
  // --exclude's files excepted): a forgotten label is an error, not a
  // silently smaller data set.
  auto excluded = [&](const std::string& name) {
    for (const auto& pat : opt.exclude_patterns)
      if (fnmatch(pat.c_str(), name.c_str(), FNM_CASEFOLD) == 0) return true;  // any case, as *.csv is found
    return false;
  };
  for (std::size_t e = 0; e < files.size(); ++e)
    if (excluded(files[e]))
      throw Error(labels.where(e + 1) + "file '" + files[e] + "' is labelled here and matches --exclude");
  const fs::path labels_abs = fs::weakly_canonical(opt.labels_file);
  for (const auto& p : sorted_entries(dir, false)) {
    // Any case: an unlisted E12.CSV had been skipped without a word.
    if (lower(p.extension().string()) != ".csv" || fs::weakly_canonical(p) == labels_abs) continue;
    if (!seen.count(p.filename().string()) && !excluded(p.filename().string()))
      throw Error(p.string() + ": no label for this episode in " + opt.labels_file +
                  " (a CSV in the folder that is not an episode: --exclude '" + p.filename().string() + "')");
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
  std::size_t time_col = SIZE_MAX;  // --time-column's index in the header
  std::size_t mask_col = SIZE_MAX;  // --labelled-column's index in the header
  std::vector<int32_t> row_labels;
  std::vector<float> rows;
  std::vector<double> times;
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
      auto header_column = [&](const std::string& name, const char* flag) {
        const auto c = std::size_t(std::find(h.begin(), h.end(), name) - h.begin());
        if (c == h.size()) {
          std::string have;
          for (const auto& x : h) have += (have.empty() ? "" : ", ") + x;
          throw Error(csv.where(0) + "no column '" + name + "' (" + flag + "; columns: " + have + ")");
        }
        return c;
      };
      if (!opt.time_column.empty()) time_col = header_column(opt.time_column, "--time-column");
      if (!opt.labelled_column.empty()) mask_col = header_column(opt.labelled_column, "--labelled-column");
      if (mask_col != SIZE_MAX && mask_col == time_col)
        throw UsageError("--labelled-column and --time-column name the same column '" + opt.time_column + "'");
      for (std::size_t c = 0; c < h.size(); ++c) {
        if (c == time_col || c == mask_col) continue;
        bool keep = opt.channel_patterns.empty();
        for (const auto& pat : opt.channel_patterns) keep |= fnmatch(pat.c_str(), h[c].c_str(), 0) == 0;
        if (keep) picked.push_back(c);
      }
      if (picked.empty()) throw Error(file.string() + ": no header column matches --channels");
      for (auto c : picked) {
        if (h[c].empty())  // pandas' to_csv writes its index as an unnamed first column
          throw Error(csv.where(0) + "column " + std::to_string(c + 1) +
                      " has an empty name (a pandas index? write with index=False, or pick columns with --channels)");
        // Channels are found by name: two alike would be one (the dataset refuses them).
        if (std::find(ds.channels.begin(), ds.channels.end(), h[c]) != ds.channels.end())
          throw Error(csv.where(0) + "column '" + h[c] + "' appears twice in the header");
        ds.channels.push_back(h[c]);
      }
    } else if (h != header) {
      // Say how: the names one has and the other lacks, or their order.
      auto missing = [](const std::vector<std::string>& a, const std::vector<std::string>& b) {
        std::string s;
        for (const auto& x : a)
          if (std::find(b.begin(), b.end(), x) == b.end()) s += (s.empty() ? "'" : ", '") + x + "'";
        return s;
      };
      const std::string lacks = missing(header, h), extra = missing(h, header);
      std::string how = std::to_string(h.size()) + " columns, the first episode's " + std::to_string(header.size());
      if (!lacks.empty()) how += "; lacks " + lacks;
      if (!extra.empty()) how += "; has " + extra + " beside them";
      if (lacks.empty() && extra.empty()) {
        // The same names: some repeated a different number of times, or their order.
        std::string repeated;
        for (std::size_t c = 0; c < h.size(); ++c) {
          const auto here = std::count(h.begin(), h.end(), h[c]), first = std::count(header.begin(), header.end(), h[c]);
          if (here != first && std::find(h.begin(), h.begin() + c, h[c]) == h.begin() + c)
            repeated += (repeated.empty() ? "; '" : ", '") + h[c] + "' " + std::to_string(here) + " times against " +
                        std::to_string(first);
        }
        how = repeated.empty() ? "the same columns in another order" : how + repeated;
      }
      throw Error(csv.where(0) + "header differs from the first episode's (" + (fs::path(dir) / files[0]).string() +
                  "): " + how);
    }
    if (csv.rows() < 2) throw Error(file.string() + ": empty episode (a header but no readings)");
    rows.clear();
    times.clear();
    row_labels.clear();
    for (std::size_t r = 1; r < csv.rows(); ++r) {
      if (csv.row(r).size() != header.size())
        throw Error(csv.where(r) + "has " + std::to_string(csv.row(r).size()) + " columns, expected " +
                    std::to_string(header.size()));
      for (auto c : picked) rows.push_back(csv.number_f(r, c, header[c]));
      if (time_col != SIZE_MAX) {
        // Kept in double (Unix seconds lose their milliseconds in a float
        // channel) and stored from the episode's first reading, as the format says.
        const double t = csv.number(r, time_col, header[time_col]);
        if (!times.empty() && t < times.back())
          throw Error(csv.where(r) + "column " + std::to_string(time_col + 1) + " (" + header[time_col] + "): " +
                      std::string(csv.row(r)[time_col]) + " is before the previous reading's time (--time-column must not decrease)");
        times.push_back(t);
      }
      if (mask_col != SIZE_MAX) {
        // 1: inside the labelled grasp (the episode's label); 0: outside it.
        const std::string_view v = csv.row(r)[mask_col];
        if (v != "0" && v != "1")
          throw Error(csv.where(r) + "column " + std::to_string(mask_col + 1) + " (" + header[mask_col] + "): '" +
                      std::string(v) + "' is not 0 or 1 (--labelled-column: 1 marks a reading of the labelled grasp)");
        row_labels.push_back(v == "1" ? it->second : kUnlabelled);
      }
    }
    for (std::size_t i = 1; i < times.size(); ++i) times[i] -= times[0];
    if (!times.empty()) times[0] = 0;
    ds.add_episode(rows.data(), csv.rows() - 1, it->second, times.empty() ? nullptr : times.data(),
                   row_labels.empty() ? nullptr : row_labels.data());
  }
  // Every reading labelled: the episode labels say it all (as import reskin keeps it).
  if (std::none_of(ds.reading_labels.begin(), ds.reading_labels.end(), [](int32_t y) { return y == kUnlabelled; }))
    ds.reading_labels.clear();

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
  if (!opt.frames.dir.empty()) {
    require_dir(opt.frames.dir);
    std::vector<fs::path> folders;
    std::vector<std::string> what;
    for (const auto& f : files) {
      folders.push_back(fs::path(opt.frames.dir) / fs::path(f).stem());
      what.push_back("episode '" + f + "'");
    }
    attach_frames(ds, folders, what, opt.frames, opt.files_read);
  }
  ds.validate(dir);
  return ds;
}

}  // namespace plies
