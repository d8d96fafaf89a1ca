#include "sensor/recorder.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>

#include "src/dead_temporaries.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"

namespace plies::sensor {

namespace fs = std::filesystem;

namespace {

constexpr const char* kRecordedSource = "recorded";

std::vector<std::string> meta_names(int chips) {
  std::vector<std::string> n;
  for (int c = 0; c < chips; ++c) n.push_back("temp_c" + std::to_string(c));
  n.push_back("complete");
  n.push_back("started_unix_s");
  return n;
}

}  // namespace

Recorder::Recorder(RecorderOptions options) : options_(std::move(options)) {
  const StreamFormat& f = options_.format;
  C_ = f.channels();
  if (!(options_.flush_s > 0)) throw UsageError("--flush: must be > 0 seconds");
  remove_dead_temporaries(options_.path);
  std::error_code ec;
  if (fs::exists(options_.path, ec)) {
    ds_ = read_dataset(options_.path);
    if (ds_.source.rfind(kRecordedSource, 0) != 0)
      throw Error(options_.path + ": not a recording of plies record (its source is '" + ds_.source +
                  "'); record into a new file");
    if (ds_.num_channels() != C_)
      throw Error(options_.path + ": holds " + std::to_string(ds_.num_channels()) + " channels per reading, this board " +
                  "sends " + std::to_string(C_) + "; record into a new file");
    // Its columns in the order this recorder appends them.
    std::vector<MetaColumn> ordered;
    for (const auto& n : meta_names(f.chips)) {
      const MetaColumn* m = ds_.meta(n);
      if (!m || !m->is_numeric) throw Error(options_.path + ": has no numeric '" + n + "' column; record into a new file");
      ordered.push_back(*m);
    }
    if (ordered.size() != ds_.episode_meta.size())
      throw Error(options_.path + ": has per-episode columns plies record does not write; record into a new file");
    ds_.episode_meta = std::move(ordered);
    // Episodes a killed recorder left open stay in the file as they are (complete = 0).
  } else {
    for (int c = 0; c < f.chips; ++c)
      for (const char* a : {"x", "y", "z"}) ds_.channels.push_back("m" + std::to_string(c) + "_" + a);
    ds_.rate_hz = options_.rate_hz;
    ds_.source = options_.source;
    for (const auto& n : meta_names(f.chips)) ds_.episode_meta.push_back({n, true, {}, {}});
  }
  writer_ = std::thread([this] { writer_loop(); });
}

Recorder::~Recorder() {
  try {
    if (open_ && !rows_.empty()) request_write();
    sync();
  } catch (...) {
    // The last write failed; the file on disk is the one before it, whole.
  }
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  writer_.join();
}

void Recorder::begin(const std::string& label) {
  if (label.empty()) throw UsageError("--label: an episode needs a class name");
  if (open_) end();
  open_ = true;
  relabel(label);
  rows_.clear();
  times_.clear();
  temp_sum_.assign(std::size_t(options_.format.chips), 0.0);
  started_unix_ = std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
  last_write_ = monotonic_s();
}

void Recorder::relabel(const std::string& label) {
  if (label.empty()) throw UsageError("label: an episode needs a class name");
  if (!open_) return;
  // Its id: the class's, or the next one (added with the episode, in append).
  label_id_ = int32_t(std::find(ds_.classes.begin(), ds_.classes.end(), label) - ds_.classes.begin());
  label_ = label;
}

void Recorder::add(const Sample& s) {
  if (!open_) return;
  if (rows_.empty()) t_first_ = s.time_s;
  const std::size_t at = rows_.size();
  rows_.resize(at + C_);
  s.packet.field(rows_.data() + at);
  times_.push_back(s.time_s - t_first_);
  for (int c = 0; c < options_.format.chips; ++c) temp_sum_[std::size_t(c)] += s.packet.temperature(c);
}

namespace {
void append(Dataset& ds, const std::vector<float>& rows, const std::vector<double>& times, int32_t label,
            const std::string& name, const std::vector<double>& temp_sum, bool complete, double started) {
  const std::size_t n = times.size();
  if (std::size_t(label) == ds.classes.size()) ds.classes.push_back(name);  // the first episode of a new class
  ds.add_episode(rows.data(), n, label, times.data());
  std::size_t m = 0;
  for (double t : temp_sum) ds.episode_meta[m++].numbers.push_back(t / double(n));
  ds.episode_meta[m++].numbers.push_back(complete ? 1.0 : 0.0);
  ds.episode_meta[m++].numbers.push_back(started);
}
}  // namespace

void Recorder::end() {
  if (!open_) return;
  open_ = false;
  if (times_.empty()) return;  // a grasp without one reading leaves nothing
  append(ds_, rows_, times_, label_id_, label_, temp_sum_, true, started_unix_);
  request_write();
}

void Recorder::discard() {
  open_ = false;
  rows_.clear();
  times_.clear();
  request_write();  // the file drops the open episode it may hold
}

void Recorder::tick() {
  if (!open_ || times_.empty()) return;
  const double now = monotonic_s();
  if (now - last_write_ < options_.flush_s) return;
  last_write_ = now;
  request_write();
}

std::shared_ptr<const Dataset> Recorder::snapshot() const {
  auto s = std::make_shared<Dataset>(ds_);
  if (open_ && !times_.empty()) append(*s, rows_, times_, label_id_, label_, temp_sum_, false, started_unix_);
  return s;
}

void Recorder::request_write() {
  if (ds_.num_episodes() == 0 && (!open_ || times_.empty())) return;  // nothing to keep yet
  auto s = snapshot();
  {
    std::lock_guard<std::mutex> lock(mu_);
    if (!error_.empty()) throw Error(error_);
    pending_ = std::move(s);  // a newer snapshot replaces one the writer has not started
    ++asked_;
  }
  cv_.notify_all();
}

void Recorder::sync() {
  std::unique_lock<std::mutex> lock(mu_);
  cv_.wait(lock, [&] { return written_ == asked_ || !error_.empty(); });
  if (!error_.empty()) throw Error(error_);
}

void Recorder::writer_loop() {
  std::unique_lock<std::mutex> lock(mu_);
  for (;;) {
    cv_.wait(lock, [&] { return pending_ || stop_; });
    if (!pending_) return;
    std::shared_ptr<const Dataset> s = std::move(pending_);
    const uint64_t upto = asked_;
    lock.unlock();
    std::string err;
    try {
      write_dataset(*s, options_.path);
    } catch (const std::exception& e) {
      err = e.what();
    }
    lock.lock();
    if (!err.empty()) error_ = err;
    written_ = upto;
    cv_.notify_all();
  }
}

}  // namespace plies::sensor
