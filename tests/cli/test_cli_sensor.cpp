// The live path end to end: the board emulator -> a pseudo-terminal ->
// `plies run --port` (the real binary) with a trained CNN+LSTM, driven as a
// controller drives it ("start" / "end" on stdin, JSON lines on stdout), gives
// the same per-reading labels as `plies predict` on the same dataset, and the
// latency from a packet's last byte to its prediction.
#include <atomic>
#include <fcntl.h>
#include <gtest/gtest.h>
#include <poll.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "tests/cli/cli_test_util.hpp"
#include "sensor/board_emulator.hpp"
#include "sensor/serial_reader.hpp"
#include "src/hdf5_store.hpp"
#include "src/rng.hpp"

using namespace plies;
using namespace plies::test;
namespace fs = std::filesystem;

namespace {

// A child process with its stdin and stdout on pipes; killed (whole group) when destroyed.
class Child {
 public:
  explicit Child(const std::vector<std::string>& argv) {
    int in[2], out[2];
    if (::pipe2(in, O_CLOEXEC) != 0 || ::pipe2(out, O_CLOEXEC) != 0) return;
    pid_ = ::fork();
    if (pid_ == 0) {
      ::setpgid(0, 0);
      ::dup2(in[0], 0);
      ::dup2(out[1], 1);
      std::vector<char*> a;
      for (const auto& s : argv) a.push_back(const_cast<char*>(s.c_str()));
      a.push_back(nullptr);
      ::execv(a[0], a.data());
      ::_exit(127);
    }
    ::close(in[0]);
    ::close(out[1]);
    in_ = in[1];
    out_ = out[0];
  }
  ~Child() {
    if (in_ >= 0) ::close(in_);
    if (out_ >= 0) ::close(out_);
    if (pid_ > 0) {
      ::kill(-pid_, SIGKILL);
      ::waitpid(pid_, nullptr, 0);
    }
  }
  void say(const std::string& line) { [[maybe_unused]] auto n = ::write(in_, (line + "\n").data(), line.size() + 1); }
  // The next stdout line, or "" after timeout_s.
  std::string line(double timeout_s = 20) {
    const double give_up = sensor::monotonic_s() + timeout_s;
    for (;;) {
      const auto nl = buf_.find('\n');
      if (nl != std::string::npos) {
        std::string l = buf_.substr(0, nl);
        buf_.erase(0, nl + 1);
        return l;
      }
      const double left = give_up - sensor::monotonic_s();
      if (left <= 0) return "";
      pollfd p{out_, POLLIN, 0};
      if (::poll(&p, 1, int(left * 1e3) + 1) <= 0) continue;
      char b[65536];
      const ssize_t n = ::read(out_, b, sizeof b);
      if (n <= 0) return "";
      buf_.append(b, std::size_t(n));
    }
  }
  // The next line that is a JSON event of this kind (skipping others into `skipped`).
  nlohmann::json event(const std::string& kind, double timeout_s = 20) {
    for (;;) {
      const std::string l = line(timeout_s);
      if (l.empty()) return nullptr;
      nlohmann::json j = nlohmann::json::parse(l, nullptr, false);
      if (j.is_object() && j.value("event", "") == kind) return j;
    }
  }
  void signal(int sig) { ::kill(pid_, sig); }
  int wait_exit() {
    int status = 0;
    ::waitpid(pid_, &status, 0);
    pid_ = -1;
    return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  }

 private:
  pid_t pid_ = -1;
  int in_ = -1, out_ = -1;
  std::string buf_;
};

// A board streaming a dataset's readings on its own thread, stopped and
// joined when the test ends (a failed ASSERT returns early).
struct StreamingBoard {
  sensor::BoardEmulator board;
  std::atomic<bool> stop{false};
  std::thread thread;
  StreamingBoard(const Dataset& src, const sensor::EmulatorOptions& eo)
      : board(src.readings.data(), src.num_readings(), eo), thread([this] { board.run(&stop); }) {}
  void stop_and_join() {
    stop = true;
    if (thread.joinable()) thread.join();
  }
  ~StreamingBoard() { stop_and_join(); }
};

std::vector<std::vector<std::string>> read_csv(const fs::path& p) {
  std::vector<std::vector<std::string>> rows;
  std::ifstream f(p);
  std::string line;
  while (std::getline(f, line)) {
    std::vector<std::string> cells;
    std::stringstream ss(line);
    std::string c;
    while (std::getline(ss, c, ',')) cells.push_back(c);
    rows.push_back(cells);
  }
  return rows;
}

double percentile(std::vector<double> v, double q) {
  std::sort(v.begin(), v.end());
  return v[std::min(v.size() - 1, std::size_t(q * double(v.size())))];
}

}  // namespace

// Must show (#18): emulator -> pty -> `plies run --port` with a trained
// CNN+LSTM gives the same per-reading labels as `plies predict` on the same
// dataset; latency from the last byte of a packet to its prediction.
TEST(CliSensor, LiveRunGivesPredictsLabelsReadingForReading) {
  const fs::path d = fresh_dir("sensor_e2e");
  const std::string data = (d / "sim.h5").string(), model = (d / "cnn_lstm.plies").string();
  ASSERT_EQ(run(plies_bin() + " simulate -q --episodes-per-class 2 --seed 7 -o " + data).exit_code, 0);
  const RunResult tr = run(plies_bin() + " train --model cnn-lstm:conv=1,hidden=16,rnn=1,kernel=3 --epochs 2 " + data +
                           " --train-frac 1 -o " + model);
  ASSERT_EQ(tr.exit_code, 0) << tr.output;
  const RunResult pr = run(plies_bin() + " predict " + model + " " + data + " -o " + (d / "pred.csv").string() +
                           " --episodes " + (d / "episodes.csv").string() + " --rule log-proba");
  ASSERT_EQ(pr.exit_code, 0) << pr.output;
  const auto pred = read_csv(d / "pred.csv");      // episode,index,predicted,p_...
  const auto decided = read_csv(d / "episodes.csv");  // episode,label,decided,...

  const Dataset ds = read_dataset(data);
  sensor::EmulatorOptions eo;
  eo.link = (d / "board").string();
  eo.log_sent = true;
  sensor::BoardEmulator board(ds.readings.data(), ds.num_readings(), eo);
  Child live({plies_bin(), "run", "--model", model, "--port", eo.link, "--json", "-", "--each-reading", "--rule",
              "log-proba", "--vote", "100000"});
  ASSERT_FALSE(live.event("ready").is_null());
  // A second 'start' restarts the open grasp and says how many readings it
  // discarded; an empty grasp decides nothing. The episodes below are grasps 1...
  live.say("start");
  nlohmann::json st = live.event("start");
  ASSERT_FALSE(st.is_null());
  EXPECT_EQ(st["restarted"], false);
  ASSERT_TRUE(board.send(0, 5));
  for (int i = 0; i < 5; ++i) ASSERT_FALSE(live.event("reading").is_null());
  live.say("start");
  st = live.event("start");
  ASSERT_FALSE(st.is_null());
  EXPECT_EQ(st["restarted"], true);
  EXPECT_EQ(st["discarded"], 5);
  EXPECT_EQ(st["grasp"], 0);
  live.say("end");
  const nlohmann::json empty = live.event("decision");
  ASSERT_FALSE(empty.is_null());
  EXPECT_EQ(empty["label"], -1);
  EXPECT_EQ(empty["readings"], 0);

  std::vector<double> latency, done;
  std::vector<uint64_t> seqs;
  std::size_t compared = 0, e_tested = 0;
  uint64_t sent_before = 5;  // the restarted grasp's
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) {
    // As predict decides: the grasp from its onset (first labelled reading) to
    // its last labelled reading; "start" before it, "end" after it.
    const std::size_t b = std::size_t(ds.episode_offsets[e]), n = ds.episode_length(e);
    std::size_t onset = 0, last = n;
    while (onset < n && ds.reading_label(b + onset, e) < 0) ++onset;
    while (last > onset && ds.reading_label(b + last - 1, e) < 0) --last;
    ASSERT_LT(onset, last);
    live.say("start");
    ASSERT_FALSE(live.event("start").is_null());
    bool sent = false;
    std::thread sender([&] { sent = board.send(b + onset, last - onset); });  // while this thread reads
    std::vector<int> labels;
    for (std::size_t i = onset; i < last; ++i) {
      const nlohmann::json r = live.event("reading");
      if (r.is_null()) break;
      labels.push_back(r["label"].get<int>());
      const uint64_t seq = r["seq"].get<uint64_t>();
      EXPECT_EQ(seq, sent_before + (i - onset));
      seqs.push_back(seq);
      done.push_back(r["done_s"].get<double>());
    }
    sender.join();
    ASSERT_TRUE(sent);
    ASSERT_EQ(labels.size(), last - onset) << "episode " << e;
    const std::size_t n_sent = last - onset;
    sent_before += n_sent;
    live.say("end");
    const nlohmann::json dec = live.event("decision");
    ASSERT_FALSE(dec.is_null());
    EXPECT_EQ(dec["label"].get<int>(), std::stoi(decided[e + 1][2])) << "episode " << e;
    // predict's rows of this episode, from the onset on.
    std::size_t row = 1;
    while (row < pred.size() && std::stoul(pred[row][0]) != e) ++row;
    for (std::size_t i = onset; i < last; ++i, ++compared) {
      const auto& cells = pred[row + i];
      ASSERT_EQ(std::stoul(cells[1]), i);
      ASSERT_EQ(labels[i - onset], std::stoi(cells[2])) << "episode " << e << " reading " << i;
    }
    ++e_tested;
  }
  live.say("quit");
  const nlohmann::json sum = live.event("summary");
  ASSERT_FALSE(sum.is_null());
  EXPECT_EQ(live.wait_exit(), 0);
  EXPECT_EQ(sum["link"]["bytes_dropped"].get<uint64_t>(), 0u);
  for (std::size_t i = 0; i < seqs.size(); ++i) latency.push_back(done[i] - board.sent_times()[seqs[i]]);
  EXPECT_EQ(sum["link"]["packets"].get<uint64_t>(), board.counters().packets);
  // Every parser counter docs/sensor.md names is in the summary (no fault was injected: no packet was cut).
  EXPECT_EQ(sum["link"]["truncated_bytes"].get<uint64_t>(), 0u);
  EXPECT_LE(sum["link"]["crlf_inside"].get<uint64_t>(), board.counters().packets);
  std::printf("%zu episodes, %zu readings: every label equal to plies predict's; latency from a packet's last byte "
              "to its prediction on stdout's JSON: p50 %.1f us, p99 %.1f us, max %.1f us\n",
              e_tested, compared, 1e6 * percentile(latency, 0.5), 1e6 * percentile(latency, 0.99),
              1e6 * *std::max_element(latency.begin(), latency.end()));
  EXPECT_EQ(e_tested, ds.num_episodes());
}

TEST(CliSensor, BadPortsAndStreamsAreOneLineErrors) {
  const fs::path d = fresh_dir("sensor_bad");
  const std::string data = (d / "sim.h5").string(), model = (d / "knn.plies").string();
  ASSERT_EQ(run(plies_bin() + " simulate -q --episodes-per-class 1 --seed 3 -o " + data).exit_code, 0);
  ASSERT_EQ(run(plies_bin() + " train --model knn " + data + " --train-frac 1 -o " + model).exit_code, 0);
  const RunResult none = run(plies_bin() + " run --model " + model + " --port /dev/ttyNOPE9 </dev/null");
  EXPECT_EQ(none.exit_code, 1);
  EXPECT_EQ(count_lines(none.output), 1) << none.output;
  EXPECT_NE(none.output.find("/dev/ttyNOPE9: no such serial port"), std::string::npos) << none.output;
  const RunResult file = run(plies_bin() + " run --model " + model + " --port " + data + " </dev/null");
  EXPECT_EQ(file.exit_code, 1);
  EXPECT_NE(file.output.find(data + ": not a serial port"), std::string::npos) << file.output;
  const RunResult devnull = run(plies_bin() + " run --model " + model + " --port /dev/null </dev/null");
  EXPECT_EQ(devnull.exit_code, 1);
  EXPECT_NE(devnull.output.find("/dev/null: not a terminal"), std::string::npos) << devnull.output;
  const RunResult both = run(plies_bin() + " run --model " + model + " --port /dev/null --replay " + data);
  EXPECT_EQ(both.exit_code, 2);
  const RunResult chips = run(plies_bin() + " run --model " + model + " --port /dev/null --chips 4 </dev/null");
  EXPECT_EQ(chips.exit_code, 1);
  EXPECT_NE(chips.output.find("the model expects 15 channels per reading; a board of 4 chips sends 12"), std::string::npos)
      << chips.output;

  // A board of 4 chips, and a board sending text, read by a 5-chip binary run: diagnosed, exit 1.
  for (const auto& [args, want] : std::vector<std::pair<std::string, std::string>>{
           {"--chips 4", "packets are 66 bytes, a board of 4 chips"},
           {"--variant ascii", "the board sends text lines (the ASCII variant)"}}) {
    const std::string link = (d / ("board" + std::to_string(args.size()))).string();  // its own link: a killed emulator leaves its link behind
    Child em({"/bin/sh", "-c", plies_bin() + " emulate --replay " + data + " --link " + link + " --loop " + args});
    for (int i = 0; i < 1000 && !fs::exists(link); ++i) ::usleep(20000);  // up to 20 s on a loaded machine
    const RunResult r = run(plies_bin() + " run --model " + model + " --port " + link + " --duration 10 </dev/null");
    EXPECT_EQ(r.exit_code, 1) << r.output;
    EXPECT_EQ(count_lines(r.output), 2) << r.output;  // the greeting, then the one-line error
    EXPECT_NE(r.output.find(want), std::string::npos) << r.output;
  }

  // A board whose reader never comes gives up after --wait-reader, exit 1
  // (it had waited for ever: a script's `wait` on it hung).
  const std::string lonely = (d / "lonely").string();
  const RunResult alone = run(plies_bin() + " emulate --replay " + data + " --link " + lonely + " --wait-reader 0.3");
  EXPECT_EQ(alone.exit_code, 1) << alone.output;
  EXPECT_NE(alone.output.find("plies: error: no reader had " + lonely + " open for 0.3 s (--wait-reader)"),
            std::string::npos)
      << alone.output;
  EXPECT_FALSE(fs::exists(fs::symlink_status(lonely))) << "the link is left behind";
  // ... and after its reader closed the link: the same error, after S seconds, not 2 S and exit 0.
  Child em({"/bin/sh", "-c", plies_bin() + " emulate --replay " + data + " --link " + lonely + " --loop --wait-reader 0.5 2>&1"});
  for (int i = 0; i < 1000 && !fs::exists(lonely); ++i) ::usleep(20000);
  {
    const int fd = ::open(lonely.c_str(), O_RDONLY | O_NOCTTY);
    ASSERT_GE(fd, 0);
    ::usleep(300000);
    ::close(fd);
  }
  std::string said;
  for (std::string l; !(l = em.line(20)).empty();) said += l + "\n";  // to its exit (EOF)
  EXPECT_NE(said.find("plies: error: no reader had " + lonely + " open for 0.5 s (--wait-reader)"), std::string::npos)
      << said;
  EXPECT_EQ(em.wait_exit(), 1) << said;
}

namespace {

// Index of `rows` (n readings of C fluxes) as a contiguous run of the sent packets' fluxes, or -1.
long find_run(const std::vector<sensor::Packet>& sent, const float* rows, std::size_t n, std::size_t C) {
  float f[3 * sensor::kMaxChips];
  for (std::size_t s = 0; s + n <= sent.size(); ++s) {
    sent[s].field(f);
    if (std::memcmp(f, rows, C * sizeof(float)) != 0) continue;
    std::size_t i = 1;
    for (; i < n; ++i) {
      sent[s + i].field(f);
      if (std::memcmp(f, rows + i * C, C * sizeof(float)) != 0) break;
    }
    if (i == n) return long(s);
  }
  return -1;
}

}  // namespace

// Must show (#18): `plies record` killed with SIGKILL mid-episode: the file
// reads back, and every episode saved before is intact. Three kills at
// random moments, each run appending to the file the one before left.
TEST(CliSensor, RecordKilledMidEpisodeKeepsEverySavedEpisode) {
  const fs::path d = fresh_dir("sensor_record");
  const std::string data = (d / "sim.h5").string(), file = (d / "rec.h5").string();
  ASSERT_EQ(run(plies_bin() + " simulate -q --episodes-per-class 4 --seed 8 -o " + data).exit_code, 0);
  const Dataset src = read_dataset(data);
  sensor::EmulatorOptions eo;
  eo.link = (d / "board").string();
  eo.log_sent = true;
  eo.loop = true;
  StreamingBoard streaming(src, eo);
  const sensor::BoardEmulator& board = streaming.board;

  Rng rng(9);
  std::size_t in_file = 0;  // episodes in the file, the killed ones included
  std::vector<double> open_s;  // how long the killed episode had been open
  for (int round = 0; round < 3; ++round) {
    Child rec({plies_bin(), "record", "--port", eo.link, "-o", file, "--label", "a", "-q"});
    ASSERT_NE(rec.line().find("plies record:"), std::string::npos);
    for (int k = 0; k < 2; ++k) {
      rec.say(k ? "start b" : "start a");
      ::usleep(useconds_t(2e5 + 3e5 * rng.uniform()));
      rec.say("end");
      const std::string saved = rec.line();
      ASSERT_NE(saved.find("episode " + std::to_string(in_file) + ": "), std::string::npos) << saved;
      ASSERT_NE(saved.find("saved"), std::string::npos) << saved;
      ++in_file;
    }
    ++in_file;  // the one killed below
    rec.say("start c");
    const double t0 = sensor::monotonic_s();
    ::usleep(useconds_t(1.5e6 + 1e6 * rng.uniform()));
    open_s.push_back(sensor::monotonic_s() - t0);
    // ~Child: SIGKILL, mid-episode.
  }
  streaming.stop_and_join();

  const Dataset rec = read_dataset(file);  // throws if the file is not whole
  ASSERT_EQ(rec.num_episodes(), 9u);  // per round: 2 saved, 1 killed
  const MetaColumn* done = rec.meta("complete");
  ASSERT_NE(done, nullptr);
  for (std::size_t e = 0; e < rec.num_episodes(); ++e) {
    const bool killed = e % 3 == 2;
    EXPECT_EQ(done->numbers[e], killed ? 0.0 : 1.0) << "episode " << e;
    EXPECT_EQ(rec.classes[std::size_t(rec.labels[e])], std::string(e % 3 == 0 ? "a" : e % 3 == 1 ? "b" : "c"));
    // Every reading in the file is one the board sent, in the order sent, none missing inside an episode.
    EXPECT_GE(find_run(board.sent(), rec.reading(std::size_t(rec.episode_offsets[e])), rec.episode_length(e), 15), 0)
        << "episode " << e << " is not a run of the readings sent";
    if (killed) {
      // At most the last second (--flush 1) lost, and the rename's moment.
      const double kept_s = double(rec.episode_length(e)) / 400.0, was_open = open_s[e / 3];
      EXPECT_GE(kept_s, was_open - 1.0 - 0.35) << "episode " << e << " kept " << kept_s << " s of " << was_open;
      std::printf("killed after %.2f s of episode %zu: %.2f s of it on disk\n", was_open, e, kept_s);
    }
  }
  // A new run on the file clears the temporaries killed writers left, and adds to it.
  {
    Child rec({plies_bin(), "record", "--port", eo.link, "-o", file, "--label", "a", "-q"});
    ASSERT_NE(rec.line().find("(9 episodes there already)"), std::string::npos);
    rec.say("quit");
    rec.wait_exit();
  }
  for (const auto& entry : fs::directory_iterator(d))
    EXPECT_EQ(entry.path().filename().string().find(".rec.h5.tmp"), std::string::npos) << entry.path();
}

// A discarded grasp of a new class left that class in the file with no
// episode (a model trained on it had a class it never saw); 'label NAME'
// during a grasp left the grasp under the old name.
TEST(CliSensor, RecordKeepsNoEmptyClassAndRelabelsTheOpenGrasp) {
  const fs::path d = fresh_dir("sensor_record_labels");
  const std::string data = (d / "sim.h5").string(), file = (d / "rec.h5").string();
  ASSERT_EQ(run(plies_bin() + " simulate -q --episodes-per-class 2 --seed 3 -o " + data).exit_code, 0);
  const Dataset src = read_dataset(data);
  sensor::EmulatorOptions eo;
  eo.link = (d / "board").string();
  eo.loop = true;
  StreamingBoard streaming(src, eo);
  {
    Child rec({plies_bin(), "record", "--port", eo.link, "-o", file, "--label", "a", "-q"});
    ASSERT_NE(rec.line().find("plies record:"), std::string::npos);
    rec.say("start a");
    ::usleep(200000);
    rec.say("end");
    ASSERT_NE(rec.line().find("episode 0: 'a'"), std::string::npos);
    rec.say("start other");
    ::usleep(200000);
    rec.say("discard");
    ASSERT_NE(rec.line().find("discarded the open episode"), std::string::npos);
    rec.say("start b");
    ::usleep(200000);
    rec.say("label c");
    EXPECT_NE(rec.line().find("the open episode is 'c' now (was 'b')"), std::string::npos);
    ::usleep(100000);
    rec.say("end");
    EXPECT_NE(rec.line().find("episode 1: 'c'"), std::string::npos);
    rec.say("quit");
    rec.wait_exit();
  }
  const Dataset rec = read_dataset(file);
  EXPECT_EQ(rec.classes, (std::vector<std::string>{"a", "c"}));
  ASSERT_EQ(rec.num_episodes(), 2u);
  EXPECT_EQ(rec.labels, (std::vector<int32_t>{0, 1}));
}

// A supervisor stops with SIGTERM (systemd, docker stop): a replay ended
// with no summary and no --json file (rc 143) where Ctrl-C gave both.
TEST(CliSensor, ReplayStoppedBySigtermWritesItsSummary) {
  const fs::path d = fresh_dir("sensor_replay_term");
  const std::string data = (d / "sim.h5").string(), model = (d / "knn.plies").string(),
                    json = (d / "run.json").string();
  ASSERT_EQ(run(plies_bin() + " simulate -q --episodes-per-class 2 --seed 3 -o " + data).exit_code, 0);
  ASSERT_EQ(run(plies_bin() + " train --model knn " + data + " --train-frac 1 -o " + model).exit_code, 0);
  Child r({plies_bin(), "run", "--model", model, "--replay", data, "--loop", "--json", json});
  ASSERT_NE(r.line().find("plies run:"), std::string::npos);
  ::usleep(300000);
  r.signal(SIGTERM);
  EXPECT_EQ(r.wait_exit(), 0);
  ASSERT_TRUE(fs::exists(json));
  std::ifstream f(json);
  const auto j = nlohmann::json::parse(f, nullptr, false);
  ASSERT_TRUE(j.is_object());
  EXPECT_GT(j.value("readings", 0), 0) << j.dump();
}
