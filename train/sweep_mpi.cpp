// Sweeps across machines with MPI (OpenMPI from Debian): no home-made
// cluster protocol. Rank 0 reads the results file, hands job indices out
// one at a time to whichever rank asks (dynamic: fast and slow jobs balance
// themselves), appends every returned row, and runs jobs itself in a
// second thread. Each rank reads the dataset from the same path (a shared
// file system, or a copy at the same place on every machine).
//
// Messages (MPI_COMM_WORLD):
//   worker -> 0, kTagRow:  a finished job's row as JSON text ("" on the first ask)
//   0 -> worker, kTagJob:  int index into the pending jobs, or -1 = stop
#include <mpi.h>

#include <atomic>
#include <chrono>
#include <filesystem>
#include <mutex>
#include <thread>

#include "src/error.hpp"
#include "src/progress.hpp"
#include "train/sweep.hpp"

namespace plies {
namespace {
constexpr int kTagRow = 1, kTagJob = 2;
}  // namespace

std::vector<nlohmann::json> run_sweep_mpi(const Dataset& ds, const SweepConfig& c, const SweepRunOptions& opt,
                                          bool& is_root) {
  int provided = 0;
  MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
  int rank = 0, size = 1;
  MPI_Comm_rank(MPI_COMM_WORLD, &rank);
  MPI_Comm_size(MPI_COMM_WORLD, &size);
  is_root = rank == 0;
  char host[MPI_MAX_PROCESSOR_NAME] = {0};
  int host_len = 0;
  MPI_Get_processor_name(host, &host_len);
  const std::string where = std::string(host) + ":" + std::to_string(rank);

  const auto jobs = sweep_jobs(c);
  const auto splits = sweep_splits(ds, c);
  const int tpj = std::max(1, opt.threads_per_job);
  set_torch_threads(tpj);

  std::vector<nlohmann::json> rows;
  if (rank == 0) {
    std::filesystem::create_directories(opt.out_dir);
    check_sweep_resume(c, ds, opt.data_path, opt.out_dir, true);
    rows = read_sweep_rows(opt.out_dir);
    drop_failed_rows(opt, rows);
    std::vector<std::size_t> todo = sweep_todo(c, rows);
    if (opt.max_jobs && todo.size() > opt.max_jobs) todo.resize(opt.max_jobs);
    if (opt.on_start) opt.on_start();

    std::mutex mu;  // guards next, rows and the results file
    std::size_t next = 0;
    Progress bar("sweep " + c.name + " (" + std::to_string(size) + " ranks)", todo.size(), " jobs");
    if (!opt.progress) bar.finish();
    auto record = [&](nlohmann::json row) {
      std::lock_guard lk(mu);
      append_sweep_row(opt.out_dir, row);
      rows.push_back(std::move(row));
      bar.advance();
    };
    auto take = [&]() -> long {
      std::lock_guard lk(mu);
      return next < todo.size() ? long(todo[next++]) : -1;
    };
    // Rank 0's own worker: only the main thread calls MPI (MPI_THREAD_FUNNELED).
    std::thread local([&] {
      for (long j; (j = take()) >= 0;) {
        auto row = run_sweep_job(ds, c, jobs[std::size_t(j)], splits, tpj);
        row["worker"] = where;
        record(std::move(row));
      }
    });
    int stopped = 0;
    while (stopped < size - 1) {
      int flag = 0;
      MPI_Status st;
      MPI_Iprobe(MPI_ANY_SOURCE, kTagRow, MPI_COMM_WORLD, &flag, &st);
      if (!flag) {
        std::this_thread::sleep_for(std::chrono::milliseconds(2));
        continue;
      }
      int len = 0;
      MPI_Get_count(&st, MPI_CHAR, &len);
      std::string text(std::size_t(len), '\0');
      MPI_Recv(text.data(), len, MPI_CHAR, st.MPI_SOURCE, kTagRow, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
      if (!text.empty()) record(nlohmann::json::parse(text));
      int job = int(take());
      MPI_Send(&job, 1, MPI_INT, st.MPI_SOURCE, kTagJob, MPI_COMM_WORLD);
      if (job < 0) ++stopped;
    }
    local.join();
    bar.finish();
  } else {
    std::string text;  // the previous job's row, "" on the first ask
    for (;;) {
      MPI_Send(text.data(), int(text.size()), MPI_CHAR, 0, kTagRow, MPI_COMM_WORLD);
      int job = -1;
      MPI_Recv(&job, 1, MPI_INT, 0, kTagJob, MPI_COMM_WORLD, MPI_STATUS_IGNORE);
      if (job < 0) break;
      auto row = run_sweep_job(ds, c, jobs[std::size_t(job)], splits, tpj);
      row["worker"] = where;
      text = row.dump();
    }
  }
  MPI_Finalize();
  return rows;
}

}  // namespace plies
