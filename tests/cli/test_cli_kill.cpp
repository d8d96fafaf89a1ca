// Issue 20, "no data lost": every file plies writes, its writer killed with
// SIGKILL at seeded-random moments. After each kill, what was saved before is
// intact and nothing partial is at a path a reader opens; the next run
// finishes the job and clears what the killed ones left.
//
// Kills come three ways (all real SIGKILLs, seeded by the test):
//   - at a random time in the writer's run (measured on an uninterrupted run);
//   - a random delay after the writer's temporary (".NAME.tmp.PID") appears,
//     to land inside the write or just after its rename;
//   - a random delay after the run first adds to a file (a sweep's rows, a
//     training's metrics log), to land among its jobs or epochs;
//   - just before the writer's N-th rename / unlink / mkdir from a chosen
//     point on (tests/cli/kill_shim.cpp, preloaded), to land between any two
//     steps of a multi-file write (report folders, reproduce's publishing,
//     a checkpoint's rename after the epoch's metrics row).
// Recordings (plies record) have theirs in test_cli_sensor.cpp.
#include <fcntl.h>
#include <gtest/gtest.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <functional>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>
#include <thread>

#include "infer/model_file.hpp"
#include "src/hdf5_store.hpp"
#include "src/rng.hpp"
#include "tests/cli/cli_test_util.hpp"

using namespace plies;
using namespace plies::test;
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

using Clock = std::chrono::steady_clock;

// When to kill the writer.
struct Kill {
  enum class Mode { Never, AtTime, AfterTemp, AfterGrowth, AtOp } mode = Mode::Never;
  double seconds = 0;   // AtTime: since the start; AfterTemp: since its temporary appeared; AfterGrowth: since it grew
  fs::path target;      // AfterTemp: the file whose ".NAME.tmp.PID" is watched; AfterGrowth: the file
  long op = 0;          // AtOp: the shim kills before this operation ...
  std::string after;    // ... counted from the first one naming this ...
  std::string unless;   // ... and not this
  std::string log;      // the shim logs every operation here (with Never: a dry run)
  int sig = SIGKILL;    // AtTime / AfterTemp / AfterGrowth: what is sent (SIGINT: a user's Ctrl-C)

  static Kill at_time(double s) {
    Kill k;
    k.mode = Mode::AtTime;
    k.seconds = s;
    return k;
  }
  static Kill after_temp(const fs::path& target, double delay_s) {
    Kill k;
    k.mode = Mode::AfterTemp;
    k.target = target;
    k.seconds = delay_s;
    return k;
  }
  // `delay_s` after the run first adds to `file` (a row to results.jsonl).
  static Kill after_growth(const fs::path& file, double delay_s) {
    Kill k;
    k.mode = Mode::AfterGrowth;
    k.target = file;
    k.seconds = delay_s;
    return k;
  }
  static Kill at_op(long n, std::string after, std::string unless = "") {
    Kill k;
    k.mode = Mode::AtOp;
    k.op = n;
    k.after = std::move(after);
    k.unless = std::move(unless);
    return k;
  }
  // No kill: times the writer's temporary of target (Ran::write_s).
  static Kill watch(const fs::path& target) {
    Kill k;
    k.target = target;
    return k;
  }
  static Kill logging(std::string log, std::string after = "", std::string unless = "") {
    Kill k;
    k.log = std::move(log);
    k.after = std::move(after);
    k.unless = std::move(unless);
    return k;
  }
};

struct Ran {
  pid_t pid = 0;
  bool killed = false;  // by SIGKILL
  int signalled = 0;    // the signal that ended it (0: it exited)
  int exit_code = -1;   // when it exited
  double seconds = 0;
  double write_s = -1;    // how long the watched temporary was there (-1: never seen)
  std::string killed_at;  // AtOp: the operation it was killed before
  std::string output;
};

// Runs `plies ARGS...` (the real binary, which execs plies-torch for the
// commands that need it: same process) until it ends or the kill.
Ran spawn(const std::vector<std::string>& args, const Kill& k = {}) {
  char out_name[] = "/tmp/plies_kill_out_XXXXXX";
  const int out_fd = ::mkstemp(out_name);
  Kill kk = k;
  if (kk.mode == Kill::Mode::AtOp && kk.log.empty()) kk.log = std::string(out_name) + ".ops";
  const auto t0 = Clock::now();
  const pid_t pid = ::fork();
  if (pid == 0) {
    ::setpgid(0, 0);
    if (!kk.log.empty()) {
      ::setenv("LD_PRELOAD", PLIES_KILL_SHIM, 1);
      // An ASan build (scripts/sanitize.sh address) wants its runtime first; the shim is preloaded before it.
      const char* asan = ::getenv("ASAN_OPTIONS");
      ::setenv("ASAN_OPTIONS", ((asan && *asan ? std::string(asan) + ":" : "") + "verify_asan_link_order=0").c_str(), 1);
      if (kk.mode == Kill::Mode::AtOp) ::setenv("PLIES_KILL_AT", std::to_string(kk.op).c_str(), 1);
      if (!kk.after.empty()) ::setenv("PLIES_KILL_AFTER", kk.after.c_str(), 1);
      if (!kk.unless.empty()) ::setenv("PLIES_KILL_UNLESS", kk.unless.c_str(), 1);
      ::setenv("PLIES_KILL_LOG", kk.log.c_str(), 1);
    }
    const int in = ::open("/dev/null", O_RDONLY);
    ::dup2(in, 0);
    ::dup2(out_fd, 1);
    ::dup2(out_fd, 2);
    std::vector<std::string> all = {plies_bin()};
    all.insert(all.end(), args.begin(), args.end());
    std::vector<char*> argv;
    for (auto& s : all) argv.push_back(s.data());
    argv.push_back(nullptr);
    ::execv(argv[0], argv.data());
    ::_exit(127);
  }
  ::setpgid(pid, pid);
  fs::path temp;
  if (!k.target.empty())
    temp = k.mode == Kill::Mode::AfterGrowth
               ? k.target
               : k.target.parent_path() / ("." + k.target.filename().string() + ".tmp." + std::to_string(pid));
  const auto size_of = [](const fs::path& p) {
    std::error_code ec;
    const auto n = fs::file_size(p, ec);
    return ec ? -1 : (long long)n;
  };
  const long long size0 = k.mode == Kill::Mode::AfterGrowth ? size_of(temp) : -1;
  bool seen = false, gone = false, sent = false;
  Clock::time_point seen_at, gone_at;
  int status = 0;
  const bool watch = k.mode == Kill::Mode::AtTime || !temp.empty();
  for (;;) {
    const pid_t r = ::waitpid(pid, &status, sent || !watch ? 0 : WNOHANG);
    if (r == pid) break;
    const auto now = Clock::now();
    bool fire = false;
    if (k.mode == Kill::Mode::AtTime) fire = std::chrono::duration<double>(now - t0).count() >= k.seconds;
    if (k.mode == Kill::Mode::AfterGrowth && !seen && size_of(temp) != size0) seen = true, seen_at = now;
    if (!temp.empty() && !gone && k.mode != Kill::Mode::AfterGrowth) {
      std::error_code ec;
      const bool there = fs::exists(temp, ec);
      if (!seen && there) seen = true, seen_at = now;
      if (seen && !there) gone = true, gone_at = now;
    }
    if (k.mode == Kill::Mode::AfterTemp || k.mode == Kill::Mode::AfterGrowth)
      fire = seen && std::chrono::duration<double>(now - seen_at).count() >= k.seconds;
    if (fire) {
      ::kill(-pid, k.sig);
      ::kill(pid, k.sig);
      sent = true;
      continue;
    }
    ::usleep(!temp.empty() ? 50 : 500);
  }
  Ran r;
  r.pid = pid;
  if (seen) r.write_s = std::chrono::duration<double>((gone ? gone_at : Clock::now()) - seen_at).count();
  r.seconds = std::chrono::duration<double>(Clock::now() - t0).count();
  r.killed = WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL;
  r.signalled = WIFSIGNALED(status) ? WTERMSIG(status) : 0;
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream f(out_name, std::ios::binary);
  r.output.assign(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
  ::close(out_fd);
  ::unlink(out_name);
  if (k.mode == Kill::Mode::AtOp) {
    std::ifstream ops(kk.log);
    for (std::string l; std::getline(ops, l);)
      if (r.killed && l.rfind(std::to_string(k.op) + " ", 0) == 0) r.killed_at = l.substr(l.find(' ') + 1);
    if (k.log.empty()) ::unlink(kk.log.c_str());
  }
  return r;
}

// Runs to the end; the test stops if it fails.
#define RUN_OK(args)                                             \
  do {                                                           \
    const Ran ok_ = spawn(args);                                 \
    ASSERT_EQ(ok_.exit_code, 0) << ok_.output;                   \
  } while (0)

std::string slurp(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

std::vector<std::string> lines_of(const std::string& text) {
  std::vector<std::string> out;
  std::istringstream s(text);
  for (std::string l; std::getline(s, l);) out.push_back(l);
  return out;
}

// Temporaries anywhere under dir: ".NAME.tmp.PID", "NAME.tmp", a staging ".work".
std::vector<std::string> leftovers(const fs::path& dir) {
  std::vector<std::string> out;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    const std::string n = e.path().filename().string();
    if (n.find(".tmp") != std::string::npos || n == ".work") out.push_back(fs::relative(e.path(), dir).string());
  }
  return out;
}

// Whether the run left its own temporary of target (it was killed inside the write).
bool left_temp(const fs::path& target, const Ran& r) {
  std::error_code ec;
  return r.killed && fs::exists(target.parent_path() / ("." + target.filename().string() + ".tmp." + std::to_string(r.pid)), ec);
}

std::string join(const std::vector<std::string>& v) {
  std::string s;
  for (const auto& x : v) s += (s.empty() ? "" : ", ") + x;
  return s;
}

// JSON without its timings (which differ between two runs of the same job).
json without_timings(json j) {
  if (j.is_object()) {
    json out = json::object();
    for (auto it = j.begin(); it != j.end(); ++it)
      if (it.key().find("seconds") == std::string::npos && it.key() != "started") out[it.key()] = without_timings(it.value());
    return out;
  }
  if (j.is_array())
    for (auto& x : j) x = without_timings(x);
  return j;
}

// Markdown without its timing lines.
std::string md_without_timings(const std::string& md) {
  std::string out;
  for (const auto& l : lines_of(md))
    if (l.find("elapsed") == std::string::npos && l.find(" s)") == std::string::npos) out += l + "\n";
  return out;
}

// A whole PNG ends with its IEND chunk.
bool whole_png(const std::string& b) {
  static const std::string sig("\x89PNG\r\n\x1a\n", 8), iend("IEND\xae\x42\x60\x82", 8);
  return b.size() > 20 && b.compare(0, 8, sig) == 0 && b.compare(b.size() - 8, 8, iend) == 0;
}

// Which of two reference contents a file holds: 0 (the old), 1 (the new), -1 (neither).
int which(const std::string& now, const std::string& old_bytes, const std::string& new_bytes) {
  return now == old_bytes ? 0 : now == new_bytes ? 1 : -1;
}

// The shim's log of a dry run: how many operations it counted from its start.
long counted_ops(const std::string& log) {
  long n = 0;
  for (const auto& l : lines_of(slurp(log)))
    if (!l.empty() && l[0] != '-') n = std::max(n, std::atol(l.c_str()));
  return n;
}

// n distinct draws in 1..count, sorted.
std::vector<long> draw_ops(Rng& rng, long count, std::size_t n) {
  std::set<long> s;
  while (s.size() < std::min<std::size_t>(n, std::size_t(count))) s.insert(1 + long(rng.below(uint64_t(count))));
  return {s.begin(), s.end()};
}

std::vector<std::string> simulate_args(int seed, const fs::path& out, int per_class = 8) {
  return {"simulate", "-q", "--episodes-per-class", std::to_string(per_class), "--seed", std::to_string(seed),
          "--threads", "1", "-o", out.string()};
}

std::vector<std::string> with(std::vector<std::string> a, const std::vector<std::string>& more) {
  a.insert(a.end(), more.begin(), more.end());
  return a;
}

// "rename .../x/.a.tmp.1 .../x/a" -> "rename a"
std::string short_op(const std::string& op) {
  if (op.empty()) return "-";
  const auto sp = op.find(' ');
  const std::string last = op.substr(op.rfind(' ') + 1);
  return op.substr(0, sp) + " " + fs::path(last).filename().string();
}

// What a reader gets from a file: its bytes, or "unreadable" where the
// reader (`read`, which throws on a file that is not whole) refuses it.
using Reader = std::function<std::string(const fs::path&)>;

std::string dataset_content(const fs::path& p) {
  try {
    const Dataset ds = read_dataset(p.string());
    std::string s = ds.source + "|" + join(ds.classes) + "|" + join(ds.channels) + "|";
    const auto add = [&s](const auto& v) {
      s.append(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(v[0]));
      s += '|';
    };
    add(ds.readings);
    add(ds.episode_offsets);
    add(ds.labels);
    add(ds.reading_labels);
    add(ds.timestamps);
    return s;
  } catch (const std::exception& e) {
    return std::string("unreadable: ") + e.what();
  }
}

std::string model_content(const fs::path& p) {
  try {
    (void)read_model_file(p.string());
  } catch (const std::exception& e) {
    return std::string("unreadable: ") + e.what();
  }
  return slurp(p);
}

std::string json_content(const fs::path& p) {
  try {
    return without_timings(json::parse(slurp(p))).dump();
  } catch (const json::exception& e) {
    return std::string("unreadable: ") + e.what();
  }
}

// One output file, written through a temporary and a rename. `args` writes
// `target`, which holds the old content; `ref` is the new content, written by
// an uninterrupted run (T seconds; its temporary lived W seconds). The first
// kill comes at a random time, the others a random delay (0 .. 2 W) after
// the run's temporary appears: inside the write or just after the rename.
// Each kill starts from the old file (`restore`: put back before each run;
// default the target). After each: the target is the old content or the new,
// whole; only hidden temporaries are left; the last, uninterrupted run clears
// them.
void kill_file_writer(const std::string& what, const std::vector<std::string>& args, const fs::path& target,
                      const fs::path& ref, const Reader& read, double T, double W, int kills, Rng& rng,
                      const std::function<void(const std::string&)>& also = {}, std::vector<fs::path> restore = {}) {
  const fs::path dir = target.parent_path();
  const std::string old_c = read(target), new_c = read(ref);
  ASSERT_EQ(old_c.rfind("unreadable", 0), std::string::npos) << old_c;
  ASSERT_NE(old_c, new_c) << what << ": the test needs the new content to differ from the old";
  if (restore.empty()) restore = {target};
  const fs::path keep = dir.parent_path() / ("kill-old-" + dir.filename().string());
  fs::create_directories(keep);
  for (const auto& f : restore) fs::copy_file(f, keep / f.filename(), fs::copy_options::overwrite_existing);
  int killed = 0, old_kept = 0, new_whole = 0, mid_write = 0, finished = 0;
  for (int i = 0; i < kills; ++i) {
    for (const auto& f : restore) fs::copy_file(keep / f.filename(), f, fs::copy_options::overwrite_existing);
    const Kill k = i == 0 ? Kill::at_time(rng.uniform(0.2, 0.95) * T)
                          : Kill::after_temp(target, rng.uniform(0, 2 * std::max(W, 1e-4)));
    const Ran r = spawn(args, k);
    const std::string when = what + " kill " + std::to_string(i);
    killed += r.killed;
    finished += !r.killed;
    if (!r.killed) {
      EXPECT_EQ(r.exit_code, 0) << when << ": " << r.output;
    }
    const int w = which(read(target), old_c, new_c);
    EXPECT_NE(w, -1) << when << ": " << target << " is neither the old file nor the new one: "
                     << read(target).substr(0, 200);
    old_kept += w == 0;
    new_whole += w == 1;
    mid_write += left_temp(target, r);
    for (const auto& l : leftovers(dir))  // hidden, never at a path a reader opens
      EXPECT_TRUE(l[0] == '.' && l.find(".tmp.") != std::string::npos && l.find('/') == std::string::npos)
          << when << ": " << l;
    if (also) also(when);
  }
  const Ran last = spawn(args);
  fs::remove_all(keep);
  ASSERT_EQ(last.exit_code, 0) << last.output;
  EXPECT_EQ(read(target), new_c) << what << ": the last run";
  EXPECT_EQ(join(leftovers(dir)), "") << what << ": the last run should clear the killed runs' temporaries";
  std::printf("[kill] %s (run %.2f s, write %.1f ms): %d runs, %d killed, %d finished before the kill: %d left the old "
              "file (%d killed inside the write), %d the new one whole\n",
              what.c_str(), T, 1e3 * W, kills, killed, finished, old_kept, mid_write, new_whole);
}

// Runs `args` to the end, timing it and its temporary of `target`. A small
// file's temporary (a JSON report on tmpfs) can live for less than one 50 us
// poll, and a loaded machine can delay the poller more: such a run is timed
// again (up to 5 runs), since the kills are aimed from its write time.
Ran reference_run(const std::vector<std::string>& args, const fs::path& target) {
  Ran r;
  for (int attempt = 0; attempt < 5; ++attempt) {
    r = spawn(args, Kill::watch(target));
    if (r.exit_code != 0 || r.write_s >= 0) break;
  }
  EXPECT_EQ(r.exit_code, 0) << r.output;
  EXPECT_GE(r.write_s, 0) << "no temporary of " << target << " seen";
  return r;
}

}  // namespace

// ---------------------------------------------------------------- datasets

// plies simulate and plies import write the dataset through a temporary and a
// rename: after any kill the target is the old dataset, unchanged, or the new
// one whole (read back in full, Fletcher32-checked); the next run removes the
// temporaries killed runs left.
TEST(CliKill, SimulateAndImportKilledLeaveTheOldDatasetOrTheNewOneWhole) {
  const fs::path d = fresh_dir("kill_dataset"), ref = d / "ref", target = d / "data.h5";
  fs::create_directories(ref);
  Rng rng(2001);
  RUN_OK(simulate_args(1, target));
  const Ran rs = reference_run(simulate_args(2, ref / "data.h5"), ref / "data.h5");
  kill_file_writer("simulate", simulate_args(2, target), target, ref / "data.h5", dataset_content, rs.seconds,
                   rs.write_s, 4, rng);

  const std::string slip = data_dir() + "/eflesh/slip";
  const auto import_args = [&](const fs::path& out) {
    return std::vector<std::string>{"import", "csv", slip, "--labels", slip + "/labels.csv", "--label-column", "slip",
                                    "-o", out.string()};
  };
  const Ran ri = reference_run(import_args(ref / "imported.h5"), ref / "imported.h5");
  kill_file_writer("import csv", import_args(target), target, ref / "imported.h5", dataset_content, ri.seconds,
                   ri.write_s, 3, rng);
  if (!HasFailure()) fs::remove_all(d);
}

// ---------------------------------------------------------------- model files

// plies train (classical): the model file is the old one, byte for byte, or
// the new one whole (the engine's reader checks its checksum).
TEST(CliKill, TrainKilledLeavesTheOldModelOrTheNewOneWhole) {
  const fs::path d = fresh_dir("kill_train"), ref = d / "ref", out = d / "out";
  fs::create_directories(ref);
  fs::create_directories(out);
  const std::string data = (d / "sim.h5").string();
  RUN_OK(simulate_args(3, data, 6));
  const auto train = [&](const std::string& spec, const fs::path& to) {
    return std::vector<std::string>{"train", "--model", spec, data, "-o", to.string()};
  };
  Rng rng(2002);
  RUN_OK(train("knn:k=1", out / "model.plies"));
  const Ran rt = reference_run(train("knn:k=5", ref / "model.plies"), ref / "model.plies");
  kill_file_writer("train knn", train("knn:k=5", out / "model.plies"), out / "model.plies", ref / "model.plies",
                   model_content, rt.seconds, rt.write_s, 3, rng);
  if (!HasFailure()) fs::remove_all(d);
}

// plies export (TorchScript, native): the file is the old one, byte for byte,
// or the new one whole.
TEST(CliKill, ExportKilledLeavesTheOldFileOrTheNewOneWhole) {
  const fs::path d = fresh_dir("kill_export"), ref = d / "ref", out = d / "out";
  fs::create_directories(ref);
  fs::create_directories(out);
  const std::string data = (d / "sim.h5").string();
  RUN_OK(simulate_args(3, data, 4));
  Rng rng(2008);
  // Two small deep models; the old export is of the first, the new of the second.
  const auto gru = [&](int seed, const fs::path& to) {
    return std::vector<std::string>{"train", "--model", "gru:hidden=8,rnn=1", data, "-o", to.string(), "--epochs", "1",
                                    "--threads", "1", "--seed", std::to_string(seed)};
  };
  RUN_OK(gru(0, d / "g0.plies"));
  RUN_OK(gru(1, d / "g1.plies"));
  for (const std::string format : {"torchscript", "native"}) {
    // The same file name in both folders: a TorchScript archive names its records after it.
    const fs::path target = out / ("model." + format), ref_out = ref / ("model." + format);
    const auto exp = [&](const fs::path& model, const fs::path& to) {
      return std::vector<std::string>{"export", model.string(), "--format", format, "-o", to.string()};
    };
    if (format == "native")  // the native export of a model file is that file, byte for byte
      fs::copy_file(d / "g0.plies", target);
    else
      RUN_OK(exp(d / "g0.plies", target));
    const Ran re = reference_run(exp(d / "g1.plies", ref_out), ref_out);
    // A TorchScript file is a zip archive for LibTorch, not the engine's file: its bytes are what a reader gets.
    kill_file_writer("export " + format, exp(d / "g1.plies", target), target, ref_out,
                     format == "native" ? Reader(model_content) : Reader(slurp), re.seconds, re.write_s, 3, rng);
  }
  if (!HasFailure()) fs::remove_all(d);
}

// Two kNN models (k=1, k=5) on a small simulated dataset, for predict and evaluate.
struct TwoModels {
  fs::path d, ref, out;
  std::string data, m1, m5;
};
TwoModels two_models(const std::string& name) {
  TwoModels t;
  t.d = fresh_dir(name);
  t.ref = t.d / "ref";
  t.out = t.d / "out";
  fs::create_directories(t.ref);
  fs::create_directories(t.out);
  t.data = (t.d / "sim.h5").string();
  t.m1 = (t.d / "k1.plies").string();
  t.m5 = (t.d / "k5.plies").string();
  EXPECT_EQ(spawn(simulate_args(6, t.data)).exit_code, 0);
  EXPECT_EQ(spawn({"train", "--model", "knn:k=1", t.data, "-o", t.m1}).exit_code, 0);
  EXPECT_EQ(spawn({"train", "--model", "knn:k=5", t.data, "-o", t.m5}).exit_code, 0);
  return t;
}

// plies predict -o --episodes: each file the old one or the new one whole.
TEST(CliKill, PredictKilledLeavesTheOldFilesOrTheNewOnesWhole) {
  const auto [d, ref, out, data, m1, m5] = two_models("kill_predict");
  ASSERT_FALSE(HasFailure());
  Rng rng(2006);
  // The new run: another model, episodes decided by another rule.
  const auto predict = [&](const std::string& model, const fs::path& dir) {
    return std::vector<std::string>{"predict", model, data, "-o", (dir / "readings.csv").string(), "--episodes",
                                    (dir / "episodes.csv").string(), "--rule", model == m1 ? "log-proba" : "mode"};
  };
  RUN_OK(predict(m1, out));
  const Ran rp = reference_run(predict(m5, ref), ref / "readings.csv");
  // --episodes: its own file, committed after readings.csv.
  const std::string old_e = slurp(out / "episodes.csv"), new_e = slurp(ref / "episodes.csv");
  ASSERT_NE(old_e, new_e);
  kill_file_writer("predict", predict(m5, out), out / "readings.csv", ref / "readings.csv", slurp, rp.seconds,
                   rp.write_s, 4, rng, [&](const std::string& when) {
                     const std::string e = slurp(out / "episodes.csv");
                     EXPECT_TRUE(e == old_e || e == new_e) << when << ": episodes.csv is neither the old nor the new";
                     if (e == new_e) {  // episodes.csv is committed after readings.csv
                       EXPECT_EQ(slurp(out / "readings.csv"), slurp(ref / "readings.csv")) << when;
                     }
                   },
                   {out / "readings.csv", out / "episodes.csv"});
  EXPECT_EQ(slurp(out / "episodes.csv"), new_e);
  if (!HasFailure()) fs::remove_all(d);
}

// SIGINT and SIGTERM (Ctrl-C, a scheduler's stop) are not SIGKILL: the writer
// removes its temporaries before it dies, so no ".NAME.tmp.PID" is left for
// the next run to clear. Interrupted inside each write of predict's two files.
TEST(CliKill, InterruptedWritersLeaveNoTemporary) {
  const auto [d, ref, out, data, m1, m5] = two_models("kill_interrupt");
  ASSERT_FALSE(HasFailure());
  const auto predict = [&](const fs::path& dir) {
    return std::vector<std::string>{"predict", m5, data, "-o", (dir / "readings.csv").string(), "--episodes",
                                    (dir / "episodes.csv").string()};
  };
  int inside = 0;
  for (const int sig : {SIGINT, SIGTERM})
    for (const char* target : {"readings.csv", "episodes.csv"}) {
      Kill k = Kill::after_temp(out / target, 0.0);
      k.sig = sig;
      const Ran r = spawn(predict(out), k);
      if (r.signalled == sig) ++inside;
      EXPECT_TRUE(r.signalled == sig || r.exit_code == 0) << r.output;  // it may finish before the signal lands
      EXPECT_EQ(leftovers(out), std::vector<std::string>{}) << strsignal(sig) << " in " << target << ": "
                                                             << join(leftovers(out));
    }
  EXPECT_GE(inside, 2) << "the signals did not land inside the writes";
  if (!HasFailure()) fs::remove_all(d);
}

// plies evaluate --json (write_text_atomic, as every JSON and text report): the old file or the new one whole.
TEST(CliKill, EvaluateKilledLeavesTheOldFileOrTheNewOneWhole) {
  const auto [d, ref, out, data, m1, m5] = two_models("kill_evaluate");
  ASSERT_FALSE(HasFailure());
  Rng rng(2009);
  const auto evaluate = [&](const std::string& model, const fs::path& dir) {
    return std::vector<std::string>{"evaluate", model, data, "--json", (dir / "eval.json").string()};
  };
  RUN_OK(evaluate(m1, out));
  const Ran re = reference_run(evaluate(m5, ref), ref / "eval.json");
  kill_file_writer("evaluate --json", evaluate(m5, out), out / "eval.json", ref / "eval.json", json_content,
                   re.seconds, re.write_s, 3, rng);
  if (!HasFailure()) fs::remove_all(d);
}

// ---------------------------------------------------------------- checkpoints

// plies train (deep) --checkpoint --resume --metrics: killed at random times
// and just before an epoch's checkpoint is renamed into place (its metrics row
// is written by then), every resumed run goes on from the last whole
// checkpoint: the metrics log holds each epoch once, and the model at the end
// is the uninterrupted run's, weight for weight.
TEST(CliKill, DeepTrainKilledResumesFromTheLastWholeCheckpoint) {
  const fs::path d = fresh_dir("kill_deep"), ref = d / "ref", out = d / "out";
  fs::create_directories(ref);
  fs::create_directories(out);
  const std::string data = (d / "sim.h5").string();
  RUN_OK(simulate_args(3, data, 4));
  constexpr int kEpochs = 8;
  const auto train = [&](const fs::path& dir) {
    return std::vector<std::string>{"train", "--model", "gru:hidden=8,rnn=1", data, "--epochs", std::to_string(kEpochs),
                                    "--threads", "1", "--patience", "100", "-o", (dir / "model.plies").string(),
                                    "--checkpoint", (dir / "run.ckpt").string(), "--resume",
                                    "--metrics", (dir / "metrics.jsonl").string()};
  };
  const std::string log = (d / "ops.log").string();
  const Ran r0 = spawn(train(ref), Kill::logging(log, "run.ckpt.tmp"));
  ASSERT_EQ(r0.exit_code, 0) << r0.output;
  const double T = r0.seconds;
  // From the first checkpoint's rename on: one rename per epoch, then the model file's.
  ASSERT_GE(counted_ops(log), kEpochs) << slurp(log);
  const auto ref_rows = lines_of(slurp(ref / "metrics.jsonl"));
  ASSERT_EQ(ref_rows.size(), std::size_t(kEpochs));

  const auto epochs_logged = [&](const std::string& when) {
    std::vector<int> e;
    for (const auto& l : lines_of(slurp(out / "metrics.jsonl"))) {
      json j;
      EXPECT_NO_THROW(j = json::parse(l)) << when << ": metrics line '" << l << "'";
      e.push_back(j.is_object() ? j.value("epoch", -1) : -1);
    }
    bool in_order = true;
    for (std::size_t i = 0; i < e.size(); ++i) in_order &= e[i] == int(i) + 1;
    EXPECT_TRUE(in_order) << when << ": the metrics log holds epochs " << testing::PrintToString(e);
    return e.size();
  };
  // Two kills just before the run's n-th checkpoint rename (n drawn in 1..3:
  // its n-th epoch is logged, its checkpoint not in place); two a random
  // delay (0 .. 1.5 epochs) after the run first changes the metrics log
  // (cuts it to its checkpoint, or logs an epoch).
  double epoch_s = 0;
  for (const auto& l : ref_rows) epoch_s += json::parse(l).value("seconds", 0.0) / kEpochs;
  Rng rng(2003);
  const std::vector<Kill> kills = {Kill::at_op(1 + long(rng.below(3)), "run.ckpt.tmp"),
                                   Kill::after_growth(out / "metrics.jsonl", rng.uniform(0, 1.5) * epoch_s),
                                   Kill::at_op(1 + long(rng.below(3)), "run.ckpt.tmp"),
                                   Kill::after_growth(out / "metrics.jsonl", rng.uniform(0, 1.5) * epoch_s)};
  std::string trail;
  for (std::size_t i = 0; i < kills.size(); ++i) {
    const Ran r = spawn(train(out), kills[i]);
    const std::string when = "kill " + std::to_string(i);
    EXPECT_EQ(r.output.find("damaged"), std::string::npos) << when << ": " << r.output;
    if (!r.killed) {
      EXPECT_EQ(r.exit_code, 0) << when << ": " << r.output;
    }
    const std::size_t n = epochs_logged(when);
    trail += (trail.empty() ? "" : ", ") + std::to_string(n) +
             (r.killed ? (kills[i].mode == Kill::Mode::AtOp ? " (before its checkpoint rename no. " + std::to_string(kills[i].op) + ")"
                                                            : " (" + std::to_string(int(1e3 * kills[i].seconds)) + " ms after it first changed the metrics log)")
                       : " (finished)");
  }
  const Ran last = spawn(train(out));
  ASSERT_EQ(last.exit_code, 0) << last.output;
  ASSERT_EQ(epochs_logged("the last run"), std::size_t(kEpochs));
  // The same losses epoch by epoch, and the same weights: each resumed run went on exactly.
  const auto rows = lines_of(slurp(out / "metrics.jsonl"));
  for (int e = 0; e < kEpochs; ++e)
    EXPECT_EQ(json::parse(rows[std::size_t(e)])["loss"], json::parse(ref_rows[std::size_t(e)])["loss"]) << "epoch " << e + 1;
  const ModelFile a = read_model_file((out / "model.plies").string()), b = read_model_file((ref / "model.plies").string());
  ASSERT_EQ(a.tensors.size(), b.tensors.size());
  for (const auto& [name, t] : b.tensors) {
    ASSERT_TRUE(a.tensors.count(name)) << name;
    EXPECT_EQ(a.tensors.at(name).bytes, t.bytes) << name;
  }
  EXPECT_EQ(join(leftovers(out)), "");
  std::printf("[kill] train gru --checkpoint --resume --metrics (run %.2f s, %d epochs of %.0f ms): %zu kills; epochs in "
              "the metrics log after each: %s; resumed model = uninterrupted model, tensor for tensor\n",
              T, kEpochs, 1e3 * epoch_s, kills.size(), trail.c_str());
  if (!HasFailure()) fs::remove_all(d);
}

// ---------------------------------------------------------------- sweeps

// plies sweep (--workers 1): every row saved before a kill stays, byte for byte; a torn
// last line is cut and its job rerun; the report is whole and of the rows
// it names (report.md is removed before a new report is written and written
// last: a report.md is never beside a results.csv or winner.txt of other rows).
TEST(CliKill, SweepKilledKeepsEveryRowSavedBefore) {
  const fs::path d = fresh_dir("kill_sweep"), ref = d / "ref", dir = d / "sweep";
  const std::string data = (d / "sim.h5").string(), cfg = (d / "grid.json").string();
  RUN_OK(simulate_args(4, data, 6));
  std::ofstream(cfg) << R"({"name": "kill", "cells": ["knn:k=1", "knn:k=5", "logreg:C=1"],
    "cv": {"scheme": "stratified-group-kfold", "folds": 4}, "seeds": [0]})";
  constexpr std::size_t kJobs = 12;
  const auto sweep = [&](const fs::path& to) {
    return std::vector<std::string>{"sweep", cfg, data, "-o", to.string(), "--workers", "1", "--threads-per-job", "1", "-q"};
  };
  const Ran r0 = spawn(sweep(ref));
  ASSERT_EQ(r0.exit_code, 0) << r0.output;
  const double T = r0.seconds;
  std::map<std::string, json> ref_rows;
  for (const auto& l : lines_of(slurp(ref / "results.jsonl"))) {
    const json j = json::parse(l);
    ref_rows[j["job"]] = j;
  }
  ASSERT_EQ(ref_rows.size(), kJobs);

  // Every line whole and a row of a job (its numbers the uninterrupted run's), no job twice.
  const auto check_rows = [&](const std::string& when, bool torn_tail_allowed) {
    const std::string text = slurp(dir / "results.jsonl");
    auto ls = lines_of(text);
    if (!text.empty() && text.back() != '\n') {
      EXPECT_TRUE(torn_tail_allowed) << when << ": a torn last line";
      ls.pop_back();
    }
    std::set<std::string> jobs;
    for (const auto& l : ls) {
      json j;
      EXPECT_NO_THROW(j = json::parse(l)) << when << ": '" << l << "'";
      const std::string job = j.is_object() ? j.value("job", "") : "";
      EXPECT_TRUE(jobs.insert(job).second) << when << ": job " << job << " twice";
      EXPECT_TRUE(ref_rows.count(job)) << when << ": " << job;
      if (!ref_rows.count(job)) continue;
      for (const char* key : {"status", "accuracy", "confusion", "episode_bacc", "episodes"})
        EXPECT_EQ(j[key], ref_rows[job][key]) << when << ": " << job << " " << key;
    }
    return ls.size();
  };
  // report.md, when there, is of the same rows as results.csv and winner.txt.
  const auto check_report = [&](const std::string& when) {
    const std::string md = slurp(dir / "report.md"), csv = slurp(dir / "results.csv");
    if (md.empty()) return std::string("no report.md");
    std::vector<std::string> csv_jobs, md_jobs;
    for (const auto& l : lines_of(csv)) {
      if (l.rfind("label,", 0) == 0) continue;
      std::vector<std::string> f;
      std::stringstream s(l);
      for (std::string x; std::getline(s, x, ',');) f.push_back(x);
      if (f.size() > 2) csv_jobs.push_back(f[2]);
    }
    bool in_table = false;  // the first table: "| knn:k=1 | 0.993 +- 0.009 | 1.000 +- 0.000 | 3 |  |"
    for (const auto& l : lines_of(md)) {
      if (l.rfind("| model | reading-level", 0) == 0) {
        in_table = true;
        continue;
      }
      if (!in_table || l.rfind("|---", 0) == 0) continue;
      if (l.empty() || l[0] != '|') break;
      std::vector<std::string> f;
      std::stringstream s(l);
      for (std::string x; std::getline(s, x, '|');) f.push_back(x);
      if (f.size() >= 5) md_jobs.push_back(f[4].substr(1, f[4].size() - 2));
    }
    EXPECT_EQ(md_jobs, csv_jobs) << when << ": report.md and results.csv are of different rows";
    const auto winner = lines_of(slurp(dir / "winner.txt"));
    EXPECT_FALSE(winner.empty()) << when << ": no winner.txt beside report.md";
    if (!winner.empty()) {
      EXPECT_NE(md.find("    " + winner[0] + "\n"), std::string::npos) << when << ": winner.txt is of another report";
    }
    return "report.md of " + join(md_jobs) + " jobs";
  };

  // A first run of 4 jobs: its rows and report are what was saved before.
  RUN_OK(with(sweep(dir), {"--max-jobs", "4"}));
  ASSERT_EQ(check_rows("--max-jobs 4", false), 4u);
  // A kill inside write(2) can leave part of a line (the kernel may stop a
  // large write short): leave one, as such a kill would.
  {
    std::set<std::string> have;
    for (const auto& l : lines_of(slurp(dir / "results.jsonl"))) have.insert(json::parse(l).value("job", ""));
    for (const auto& [job, row] : ref_rows)
      if (!have.count(job)) {
        const std::string line = row.dump();
        std::ofstream(dir / "results.jsonl", std::ios::app) << line.substr(0, line.size() / 2);
        break;
      }
  }
  Rng rng(2004);
  // Kills in the report's writing, of runs that add a row each (the report
  // there is of fewer rows): just before the rename of one of its files.
  const std::vector<std::string> report_files = {"results.csv", "bars.png", "winner.txt", "report.md"};
  const auto at = draw_ops(rng, long(report_files.size()), 2);
  std::string reports;
  for (std::size_t i = 0; i < at.size(); ++i) {
    const std::string f = report_files[std::size_t(at[i] - 1)];
    const std::string before = slurp(dir / "results.jsonl");
    const Ran r = spawn(with(sweep(dir), {"--max-jobs", "1"}), Kill::at_op(1, "rename " + (dir / ("." + f + ".tmp.")).string()));
    const std::string when = "report kill " + std::to_string(i) + " (before renaming " + f + ")";
    const std::size_t n = check_rows(when, false);  // the first of these cut the torn line
    EXPECT_EQ(slurp(dir / "results.jsonl").compare(0, before.rfind('\n') + 1, before, 0, before.rfind('\n') + 1), 0)
        << when << ": a row saved before the kill changed";
    reports += (reports.empty() ? "" : "; ") + (r.killed ? "before renaming " + f : std::string("finished")) + ", " +
               std::to_string(n) + " rows: " + check_report(when);
  }
  // Kills among the jobs: a random delay (0 .. about 2 jobs) after the run's first new row.
  std::string trail;
  for (int i = 0; i < 3; ++i) {
    const std::string before = slurp(dir / "results.jsonl");
    const Ran r = spawn(sweep(dir), Kill::after_growth(dir / "results.jsonl", rng.uniform(0, 0.08) * T));
    const std::string now = slurp(dir / "results.jsonl");
    EXPECT_EQ(now.compare(0, before.size(), before), 0) << "kill " << i << ": a row saved before the kill changed";
    const std::size_t n = check_rows("kill " + std::to_string(i), true);
    trail += (trail.empty() ? "" : ", ") + std::to_string(n) + (r.killed ? "" : " (finished)");
    check_report("kill " + std::to_string(i));
  }
  RUN_OK(sweep(dir));
  EXPECT_EQ(check_rows("the last run", false), kJobs);
  EXPECT_EQ(check_report("the last run"), "report.md of 4, 4, 4 jobs");
  EXPECT_EQ(join(leftovers(d)), "");
  std::printf("[kill] sweep (run %.2f s, %zu jobs): a torn last line cut; %zu kills in the report's writing (%s); "
              "3 kills among the jobs (rows after each: %s)\n", T, kJobs, at.size(), reports.c_str(), trail.c_str());
  if (!HasFailure()) fs::remove_all(d);
}

// ---------------------------------------------------------------- report folders

// plies cv --report DIR --json FILE: killed before any of its renames and
// removals, each file is the old one or the new one whole, and a report.md
// is never beside the figures or cv.json of another run.
TEST(CliKill, CvReportKilledIsTheOldReportOrTheNewOneNeverAMix) {
  const fs::path d = fresh_dir("kill_cv"), out = d / "out", ref = d / "ref";
  const std::string data = (d / "sim.h5").string();
  RUN_OK(simulate_args(5, data, 6));
  const auto cv = [&](const std::string& spec, const fs::path& dir) {
    return std::vector<std::string>{"cv", "--model", spec, data, "--scheme", "stratified-group-kfold", "--folds", "3",
                                    "--threads", "1", "--json", (dir / "cv.json").string(),
                                    "--report", (dir / "report").string()};
  };
  fs::create_directories(out);
  fs::create_directories(ref);
  RUN_OK(cv("knn:k=1", out));
  fs::copy(out, d / "old", fs::copy_options::recursive);
  const Ran r0 = spawn(cv("knn:k=5", ref));
  ASSERT_EQ(r0.exit_code, 0) << r0.output;
  const double T = r0.seconds;

  const std::vector<std::string> files = {"cv.json", "report/cv.json", "report/report.md", "report/confusion.png",
                                          "report/confusion_episode.png"};
  // What a file holds, comparable across runs: timings left out.
  const auto content = [](const fs::path& p) -> std::string {
    if (p.extension() == ".json") return json_content(p);
    if (p.extension() == ".md") return md_without_timings(slurp(p));
    return slurp(p);
  };
  std::map<std::string, std::pair<std::string, std::string>> refs;  // old, new
  for (const auto& f : files) refs[f] = {content(d / "old" / f), content(ref / f)};

  // Kills just before the rename of three of the five files, and one at a random time.
  Rng rng(2005);
  std::vector<Kill> kills;
  for (long n : draw_ops(rng, long(files.size()), 3)) {
    const fs::path f = out / files[std::size_t(n - 1)];
    kills.push_back(Kill::at_op(1, "rename " + (f.parent_path() / ("." + f.filename().string() + ".tmp.")).string()));
  }
  kills.push_back(Kill::at_time(rng.uniform(0.3, 1.0) * T));
  std::string trail;
  for (std::size_t i = 0; i < kills.size(); ++i) {
    const Ran r = spawn(cv("knn:k=5", out), kills[i]);
    std::map<std::string, int> w;
    std::string state;
    for (const auto& f : files) {
      if (f == "report/report.md" && !fs::exists(out / f)) {  // removed first, written last
        w[f] = 2;
        state += "-";
        continue;
      }
      w[f] = which(content(out / f), refs[f].first, refs[f].second);
      EXPECT_NE(w[f], -1) << "kill " << i << ": " << f << " is neither the old one nor the new one";
      state += std::string(w[f] == 0 ? "o" : w[f] == 1 ? "n" : "?");
    }
    if (fs::exists(out / "report/report.md")) {
      for (const auto& f : {"report/cv.json", "report/confusion.png", "report/confusion_episode.png"})
        EXPECT_EQ(w[f], w["report/report.md"]) << "kill " << i << ": report.md of one run beside " << f << " of another";
    }
    trail += (trail.empty() ? "" : "; ") + (r.killed ? (kills[i].mode == Kill::Mode::AtOp ? "before " + short_op(r.killed_at) : "at a time")
                                                     : std::string("finished")) + ": " + state;
  }
  RUN_OK(cv("knn:k=5", out));
  for (const auto& f : files) EXPECT_EQ(content(out / f), refs[f].second) << f;
  EXPECT_EQ(join(leftovers(d)), "");
  std::printf("[kill] cv --json --report (run %.2f s): %zu kills; old (o), new (n) or no (-) cv.json, "
              "report/{cv.json, report.md, confusion.png, confusion_episode.png} after each: %s\n",
              T, kills.size(), trail.c_str());
  if (!HasFailure()) fs::remove_all(d);
}

// plies reproduce -o DIR: stages in DIR/.work and publishes into DIR, entry
// by entry (remove the old, move the new in), report.md last. Killed while
// staging or just before any step of publishing, every file in DIR is whole,
// and when DIR/report.md is there every entry beside it is of its run.
TEST(CliKill, ReproduceKilledNeverPublishesAMixedFolder) {
  const fs::path d = fresh_dir("kill_reproduce"), out = d / "out";
  // Run 1: seed 1, 1 trial per cell; run 2: seed 2, 2 trials.
  const auto reproduce = [&](int run) {
    return std::vector<std::string>{"reproduce", "--quick", "--skip-sweeps", "--trials", std::to_string(run),
                                    "--threads", "2", "-q", "--seed", std::to_string(run),
                                    // The smallest camera and one epoch: the image step's cost, not its quality.
                                    "--camera-width", "32", "--image-epochs", "1", "-o", out.string()};
  };
  // What tells the runs apart, file by file (under DIR, .work left out).
  struct Snapshot {
    int report_of = 0;                     // the run report.md names; 0: no report.md
    std::map<std::string, std::size_t> h;  // datasets, figures, models: a hash of what a reader gets
    std::map<std::string, int> of;         // JSON files: the run they name
    std::vector<std::string> broken;       // files a reader refuses
  };
  const auto snapshot = [&] {
    Snapshot s;
    const std::string md = slurp(out / "report.md");
    if (const auto p = md.find("\n- seed: "); p != std::string::npos) s.report_of = std::atoi(md.c_str() + p + 9);
    if (!md.empty() && s.report_of == 0) s.broken.push_back("report.md");
    for (auto it = fs::recursive_directory_iterator(out); it != fs::recursive_directory_iterator(); ++it) {
      if (it->path().filename() == ".work") {
        it.disable_recursion_pending();  // staging: hidden, never read as results
        continue;
      }
      if (!it->is_regular_file()) continue;
      const std::string rel = fs::relative(it->path(), out).string(), ext = it->path().extension().string();
      if (ext == ".h5" || ext == ".plies" || ext == ".png") {
        const std::string c = ext == ".h5" ? dataset_content(it->path()) : ext == ".plies" ? model_content(it->path())
                                                                                         : slurp(it->path());
        if (c.rfind("unreadable", 0) == 0 || (ext == ".png" && !whole_png(c))) s.broken.push_back(rel);
        s.h[rel] = std::hash<std::string>()(c);
      } else if (ext == ".json") {
        try {
          const json j = json::parse(slurp(it->path()));
          if (j.contains("seed") && j["seed"].is_number()) s.of[rel] = j["seed"].get<int>();
          if (j.contains("cells") && j["cells"].is_array() && !j["cells"].empty())
            s.of[rel] = j["cells"][0].value("trials", -1);  // trials.json: trials per cell = the run
        } catch (const json::exception&) {
          s.broken.push_back(rel);
        }
      } else if (slurp(it->path()).find('\n') == std::string::npos) {
        s.broken.push_back(rel);  // cv.md and the like: whole text ends in a newline
      }
    }
    return s;
  };
  // Beside a report.md, every file that tells is of report.md's run (figures
  // that are the same in both runs tell nothing). Returns a summary.
  const auto check = [](const std::string& when, const Snapshot& s, const Snapshot& run1, const Snapshot& run2) {
    EXPECT_EQ(join(s.broken), "") << when << ": files a reader refuses";
    int mixed = 0;
    for (const auto& [rel, h] : s.h) {
      const bool is1 = run1.h.count(rel) && run1.h.at(rel) == h, is2 = run2.h.count(rel) && run2.h.at(rel) == h;
      EXPECT_TRUE(is1 || is2) << when << ": " << rel << " is of neither run";
      if (s.report_of && is1 != is2 && (is1 ? 1 : 2) != s.report_of) {
        ++mixed;
        ADD_FAILURE() << when << ": report.md of run " << s.report_of << " beside " << rel << " of run " << (is1 ? 1 : 2);
      }
    }
    for (const auto& [rel, run] : s.of)
      if (s.report_of && run != s.report_of) {
        ++mixed;
        ADD_FAILURE() << when << ": report.md of run " << s.report_of << " beside " << rel << " of run " << run;
      }
    return s.report_of ? "report.md of run " + std::to_string(s.report_of) + (mixed ? " beside files of the other" : "")
                       : "no report.md (" + std::to_string(s.h.size() + s.of.size()) + " files)";
  };

  const auto t0 = Clock::now();
  RUN_OK(reproduce(1));
  const double T = std::chrono::duration<double>(Clock::now() - t0).count();
  const Snapshot run1 = snapshot();
  ASSERT_EQ(run1.report_of, 1);
  ASSERT_GE(run1.h.size(), 8u);

  // One kill while staging; two just before a step of publishing: removing
  // the old entry or moving the new one in, for two entries drawn.
  const std::vector<std::string> entries = {"data", "figures", "models", "table3.1", "sweeps", "summary.json",
                                            "trials.json", "report.md"};
  Rng rng(2007);
  std::vector<std::pair<std::string, Kill>> kills = {{"staging", Kill::at_time(rng.uniform(0.2, 0.8) * T)}};
  for (long n : draw_ops(rng, long(2 * entries.size()), 2)) {
    const std::string e = entries[std::size_t(n - 1) / 2];
    if (n % 2) kills.push_back({"before removing the old " + e, Kill::at_op(1, (out / e).string(), "/.work")});
    else kills.push_back({"before moving the new " + e + " in", Kill::at_op(1, "rename " + (out / ".work" / e).string() + " ")});
  }
  std::vector<std::pair<std::string, Snapshot>> after;
  for (auto& [what, k] : kills) {
    const Ran r = spawn(reproduce(2), k);
    after.push_back({what + (r.killed ? "" : " (finished first)"), snapshot()});
  }
  RUN_OK(reproduce(2));
  const Snapshot run2 = snapshot();
  EXPECT_EQ(run2.report_of, 2);
  EXPECT_EQ(check("the last run", run2, run1, run2), "report.md of run 2");
  std::string trail;
  for (const auto& [what, s] : after) trail += (trail.empty() ? "" : "; ") + what + ": " + check(what, s, run1, run2);
  EXPECT_EQ(join(leftovers(out)), "");
  std::printf("[kill] reproduce --quick --skip-sweeps (run %.2f s): %zu kills: %s\n", T, kills.size(), trail.c_str());
  if (!HasFailure()) fs::remove_all(d);
}
