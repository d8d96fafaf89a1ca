// plies sweep CONFIG|--preset NAME data.h5 -o DIR: ablation grids, resumable,
// in parallel on this machine or across machines under mpirun.
#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>

#include "cli/commands.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/splits.hpp"
#include "models/spec.hpp"
#include "train/image_trainer.hpp"
#include "train/sweep.hpp"

namespace plies::cli {

void add_sweep(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "sweep",
      "Run an ablation grid: every model cell x CV fold x seed is one job. Jobs run in parallel on this\n"
      "machine's cores, or across machines under MPI (rank 0 hands jobs out as ranks ask and gathers rows).\n"
      "Each finished job is appended to DIR/results.jsonl at once: a killed sweep rerun with the same DIR\n"
      "runs only the missing jobs; a failed job is recorded with its error and the sweep goes on.\n"
      "Writes DIR/report.md (mean +- std over folds and seeds, reading and episode level, beside the\n"
      "reference work's figure; the cells ranked with intervals; every episode rule), DIR/winner.txt,\n"
      "DIR/results.csv and DIR/bars.png. Config format: docs/sweeps.md.\n"
      "Examples:\n"
      "  plies sweep --preset models recordings.h5 -o sweeps/models      # which model for these recordings?\n"
      "  plies sweep --preset table3.5 --quick data.h5 -o sweeps/depth\n"
      "  plies sweep docs/sweeps/table3.4-3x10.json data.h5 -o sweeps/table3.4\n"
      "  mpirun -np 8 --hostfile hosts plies sweep docs/sweeps/table3.4-3x10.json /nfs/data.h5 -o /nfs/sweep\n"
      "Image cells (resnet18, on camera frames) train by their SPEC: resnet18:input=56,epochs=6,weights=FILE;\n"
      "--epochs sets theirs too. Their reading-level scores are frame-level (rows say \"sample\": \"frame\").");
  auto config = std::make_shared<std::string>();
  auto data = std::make_shared<std::string>();
  auto preset = std::make_shared<std::string>();
  auto quick = std::make_shared<bool>(false);
  auto opt = std::make_shared<SweepRunOptions>();
  auto folds = std::make_shared<std::size_t>(0);
  auto epochs = std::make_shared<int>(0);
  auto dry = std::make_shared<bool>(false);
  sub->add_option("ARGS", *config, "CONFIG.json then DATA.h5 (or only DATA.h5 with --preset)")->expected(1);
  sub->add_option("DATA", *data, "Dataset file (.h5)");
  sub->add_option("--preset", *preset,
                  "models: every model family under 5-fold stratified episode-grouped CV, ranked, the winner's\n"
                  "training command in DIR/winner.txt (new recordings: docs/new-data.md); table3.4 | table3.5 |\n"
                  "table3.6: the reference work's grids");
  sub->add_flag("--quick", *quick, "Shrink a preset (2 folds, 1 seed, 6 epochs; models: 2 folds, 3 epochs): for the main job, tests");
  sub->add_option("-o,--output", opt->out_dir, "Folder for results.jsonl and the report")->check(non_empty_path())->required();
  sub->add_option("--workers", opt->workers, "Jobs at once in this process (0 = cores / threads-per-job)")
      ->capture_default_str()->check(thread_count());
  sub->add_option("--threads-per-job", opt->threads_per_job, "Intra-op threads of each job")->capture_default_str()->check(thread_count(1));
  sub->add_flag("--retry-failed", opt->retry_failed,
                "Run again the jobs whose row says failed (a transient failure); their old rows are removed. "
                "Without it a failed job keeps its row and is not rerun");
  sub->add_option("--max-jobs", opt->max_jobs, "Run at most N new jobs (N >= 1), then stop (rerun to continue); default: all")->check(whole_number(1));
  sub->add_option("--folds", *folds, "Override the config's folds")->check(whole_number(1, kMaxFolds));
  sub->add_option("--epochs", *epochs, "Override the config's epochs for deep cells")->check(whole_number(1));
  auto group = std::make_shared<std::string>();
  auto* o_group = sub->add_option("--group-column", *group,
                                  "Override the config's CV grouping: episode, groups (stored), or a per-episode "
                                  "metadata column (e.g. session); default: the stored groups if the data has them");
  sub->add_flag("--dry-run", *dry, "List the jobs (and which are done) without running any");
  sub->add_flag("-q,--quiet", [opt](std::int64_t) { opt->progress = false; }, "No progress bar");
  sub->callback([=] {
    // Positional forms: "CONFIG DATA" or, with --preset, "DATA".
    std::string cfg_path = *config, data_path = *data;
    if (!preset->empty()) {
      if (!data_path.empty()) throw UsageError("sweep: give --preset or a CONFIG file, not both");
      data_path = cfg_path;
      cfg_path.clear();
    }
    if (data_path.empty()) throw UsageError("sweep: missing DATA (usage: plies sweep CONFIG DATA -o DIR)");
    if (*quick && preset->empty()) throw UsageError("--quick shrinks a --preset; edit the config file instead");
    check_output_folder("-o", opt->out_dir);
    const auto in_dir = [&](const char* file) { return (std::filesystem::path(opt->out_dir) / file).string(); };
    check_outputs_spare_inputs({{"-o", in_dir("config.json")}}, {data_path}, false);  // the sweep makes DIR  // a rerun may read its own config
    check_outputs_spare_inputs({{"-o", in_dir("results.jsonl")}, {"-o", in_dir("results.csv")},
                                {"-o", in_dir("report.md")}, {"-o", in_dir("bars.png")}, {"-o", in_dir("winner.txt")}},
                               {cfg_path, data_path}, false);
    SweepConfig c = preset->empty() ? SweepConfig::from_file(cfg_path) : SweepConfig::preset(*preset, *quick);
    if (*folds) c.split.folds = *folds;
    if (o_group->count()) c.group_column = *group;
    if (*epochs) {
      c.train.epochs = *epochs;
      // Image cells carry their training in the SPEC (part of each job's resume key).
      for (auto& cell : c.cells) {
        ModelSpec ms = ModelSpec::parse(cell.spec);
        if (!is_image_model(ms.name)) continue;
        ms.params["epochs"] = std::to_string(*epochs);
        if (cell.label == cell.spec) cell.label = ms.str();
        cell.spec = ms.str();
      }
    }
    if (opt->threads_per_job < 1) throw UsageError("--threads-per-job must be at least 1");
    const Dataset ds = read_dataset(data_path);
    if (o_group->count()) episode_groups(ds, c.group_column);  // an unknown column is named as the option it came from
    check_sweep_against_data(c, ds);
    check_sweep_resume(c, ds, data_path, opt->out_dir, false);  // refused before anything runs
    opt->data_path = data_path;
    if (*dry) {  // lists the jobs and makes no folder
      std::vector<nlohmann::json> rows;  // a failed row counts as done unless --retry-failed
      for (auto& r : read_sweep_rows(opt->out_dir))
        if (!opt->retry_failed || r.value("status", "") == "ok") rows.push_back(std::move(r));
      const auto jobs = sweep_jobs(c);
      const auto todo = sweep_todo(c, rows);
      for (std::size_t i = 0; i < jobs.size(); ++i)
        std::printf("%s %s\n", std::binary_search(todo.begin(), todo.end(), i) ? "todo" : "done", jobs[i].id(c).c_str());
      return;
    }
    bool root = true;
    SweepRunOptions run_opt = *opt;
    run_opt.on_start = [&] { note_classes_in_one_group("sweep", ds, c.group_column); };  // by the rank that reports
    std::vector<nlohmann::json> rows =
        launched_by_mpi() ? run_sweep_mpi(ds, c, run_opt, root) : run_sweep(ds, c, run_opt);
    if (!root) return;
    // A sweep rerun from its own DIR/config.json keeps that file as the user wrote it.
    std::error_code ec;
    if (cfg_path.empty() || !std::filesystem::equivalent(in_dir("config.json"), cfg_path, ec))
      write_text_atomic(in_dir("config.json"), c.to_json().dump(2) + "\n");
    write_sweep_report(c, rows, opt->out_dir, data_path, ds.is_simulated(), &ds);
    const std::size_t total = sweep_jobs(c).size();
    std::size_t failed = 0;
    for (const auto& r : rows) failed += r.value("status", "") != "ok";
    std::fputs(sweep_markdown(c, rows, ds.is_simulated()).c_str(), stdout);
    std::printf("\n%zu of %zu jobs have rows (%zu failed); report: %s/report.md\n", rows.size(), total, failed,
                opt->out_dir.c_str());
    if (const std::size_t missing = sweep_jobs_without_rows(c, rows); missing > 0)
      std::printf("incomplete: %zu of %zu jobs still to run (rerun the same command): no winner.txt until every job "
                  "has a row\n", missing, total);
    else if (!std::filesystem::exists(in_dir("winner.txt"), ec))
      std::printf("no cell has a scored job: no ranking and no winner.txt (the report's table names each failure)\n");
  });
}

}  // namespace plies::cli
