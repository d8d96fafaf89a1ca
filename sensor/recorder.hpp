// The recorder's core: readings from the board into a plies dataset file,
// one episode per grasp, crash-safe.
//
// The file on disk is always a whole, valid dataset: every write is a new
// file renamed over the old one (src/atomic_file.hpp), so a reader, or a
// `kill -9` at any instant, sees either the last file or the one before.
// While an episode is open the file is rewritten at most every flush_s
// (default 1 s) with the open episode in it, marked complete = 0, so a kill
// loses at most the last second of it; end() writes it complete = 1. Writes
// happen on a thread of their own from a snapshot, so the reading loop never
// waits on the disk. The cost is one copy and one write of the whole file per
// second while recording (a 10-minute session at 400 Hz is ~20 MB: ~20 ms);
// start a new file per session rather than per day.
//
// What is kept (docs/sensor.md): /readings = the 15 fluxes [Bx, By, Bz] per
// chip (what models read), /timestamps = seconds since the episode's first
// reading (arrival times, monotonic clock), per-episode columns
// `temp_c0 .. temp_c{chips-1}` (the chips' mean temperature over the
// episode), `complete` (1 once the episode ended), `started_unix_s`.
#pragma once

#include <condition_variable>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "sensor/serial_reader.hpp"
#include "src/dataset.hpp"

namespace plies::sensor {

struct RecorderOptions {
  std::string path;  // appended to when it exists (its channels must match)
  StreamFormat format;
  double rate_hz = 400;  // nominal rate, stored in the file
  double flush_s = 1.0;
  std::string source = "recorded: plies record";
};

class Recorder {
 public:
  // Opens (or starts) the dataset. Throws plies::Error naming the file when
  // it exists but is not a dataset of the same channels.
  explicit Recorder(RecorderOptions options);
  ~Recorder();  // writes what is held (an open episode stays complete = 0) and stops the writer
  Recorder(const Recorder&) = delete;
  Recorder& operator=(const Recorder&) = delete;

  // Starts an episode of class `label`. A new class name becomes a class
  // when an episode of it is kept (a discarded grasp leaves no empty class).
  void begin(const std::string& label);
  // The open episode is of class `label` after all (nothing open: nothing to do).
  void relabel(const std::string& label);
  void add(const Sample& s);  // a reading of the open episode
  void end();                 // closes the open episode and writes the file
  void discard();             // drops the open episode (a grasp gone wrong)
  // Writes the file when flush_s has passed since the last write and an
  // episode is open. Call it from the loop, at any rate.
  void tick();
  // Waits until every write asked for is on disk; throws the writer's error.
  void sync();

  bool recording() const { return open_; }
  std::size_t episodes() const { return ds_.num_episodes(); }     // complete ones
  std::size_t open_readings() const { return rows_.size() / C_; }  // of the open episode
  const std::string& label() const { return label_; }

 private:
  std::shared_ptr<const Dataset> snapshot() const;
  void request_write();
  void writer_loop();

  RecorderOptions options_;
  std::size_t C_ = 0;
  Dataset ds_;  // the complete episodes
  bool open_ = false;
  std::string label_;
  int32_t label_id_ = -1;
  std::vector<float> rows_;
  std::vector<double> times_;
  std::vector<double> temp_sum_;
  double t_first_ = 0, started_unix_ = 0, last_write_ = 0;

  std::mutex mu_;
  std::condition_variable cv_;
  std::shared_ptr<const Dataset> pending_;  // the latest snapshot not yet written
  uint64_t asked_ = 0, written_ = 0;
  std::string error_;
  bool stop_ = false;
  std::thread writer_;
};

}  // namespace plies::sensor
