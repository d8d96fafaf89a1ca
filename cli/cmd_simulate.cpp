// plies simulate: synthetic ReSkin cloth-grasp episodes (docs/simulator.md)
// -> a plies dataset file. The data are labelled "simulated" in the file.
#include <chrono>
#include <cstdio>

#include "cli/commands.hpp"
#include "src/atomic_file.hpp"
#include "datasets/simulator.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"

namespace plies::cli {

void add_simulate(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "simulate",
      "Simulate ReSkin readings of cloth grasps (physics model in docs/simulator.md) and write a dataset.\n"
      "Default size: the reference work's (~19,000 labelled grasp readings; episodes per class 20/12/11/11).\n"
      "Example: plies simulate --cloth gray_towel --seed 1 -o gray.h5");
  auto opt = std::make_shared<SimOptions>();
  auto out = std::make_shared<std::string>();
  auto cloths = std::make_shared<std::string>(default_cloths_path());
  auto epc = std::make_shared<long long>(0);
  auto quiet = std::make_shared<bool>(false);
  sub->add_option("--cloth", opt->cloth, "Cloth name from the cloth table")->capture_default_str();
  sub->add_option("--cloths", *cloths, "Cloth table (JSON)")->capture_default_str();
  auto* o_epc = sub->add_option("--episodes-per-class", *epc, "Episodes of each class");
  auto* o_rd = sub->add_option("--readings", opt->readings, "Simulate enough episodes for this many readings in total");
  o_epc->excludes(o_rd);
  sub->add_option("--rate", opt->rate_hz, "Sampling rate in Hz")->capture_default_str();
  sub->add_option("--seed", opt->seed, "Random seed: same seed and arguments, identical readings")->capture_default_str()->check(whole_number(0));
  sub->add_option("--layers", opt->layers, "Layer counts to simulate, one class each in this order (e.g. 0,1,2,3)")
      ->delimiter(',')
      ->capture_default_str();
  sub->add_option("--sensor-instances", opt->sensor_instances, "Episodes cycle over this many boards (0 .. n-1)")
      ->capture_default_str();
  sub->add_option("--sweep-tau", opt->sweep_tau_s,
                  "Seconds the squeeze takes to sweep a thick stack's top fold off the skin (time constant after "
                  "contact); 0 = swept by the time the tips meet")
      ->capture_default_str();
  sub->add_option("--threads", opt->threads, "Worker threads (0 = all cores)")->capture_default_str();
  sub->add_flag("-q,--quiet", *quiet, "No progress bar");
  sub->add_option("-o,--output", *out, "Dataset file to write (.h5)")->check(non_empty_path())->required();
  sub->callback([=, &app] {
    check_outputs_spare_inputs({{"-o", *out}}, {*cloths});
    if (o_epc->count() && *epc <= 0) throw UsageError("--episodes-per-class must be positive, got " + std::to_string(*epc));
    if (o_epc->count() && *epc > 1'000'000) throw UsageError("--episodes-per-class: at most 1000000");
    if (o_rd->count() && opt->readings <= 0)
      throw UsageError("--readings must be positive, got " + std::to_string(opt->readings));
    opt->episodes_per_class = int(*epc);
    opt->progress = !*quiet;
    // Provenance: the command as given (the source string starts with "simulated").
    std::string cmd = "plies simulate --cloth " + opt->cloth + " --seed " + std::to_string(opt->seed);
    if (o_epc->count()) cmd += " --episodes-per-class " + std::to_string(*epc);
    if (o_rd->count()) cmd += " --readings " + std::to_string(opt->readings);
    cmd += " --rate " + CLI::detail::to_string(opt->rate_hz) + " --layers ";
    for (std::size_t i = 0; i < opt->layers.size(); ++i) cmd += (i ? "," : "") + std::to_string(opt->layers[i]);
    if (opt->sensor_instances != 1) cmd += " --sensor-instances " + std::to_string(opt->sensor_instances);
    if (opt->sweep_tau_s != 0) cmd += " --sweep-tau " + CLI::detail::to_string(opt->sweep_tau_s);
    if (*cloths != default_cloths_path()) cmd += " --cloths " + *cloths;
    opt->command = cmd;
    const SimConfig cfg = load_sim_config(*cloths);
    const auto t0 = std::chrono::steady_clock::now();
    const Dataset ds = simulate_dataset(cfg, *opt);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    write_dataset(ds, *out);
    std::size_t labelled = 0;
    for (auto l : ds.reading_labels) labelled += l >= 0;
    std::printf("wrote %s: %zu episodes, %zu readings (%zu labelled), %zu classes, %g Hz, cloth %s [SIMULATED] "
                "in %.2f s (%.0f readings/s)\n",
                out->c_str(), ds.num_episodes(), ds.num_readings(), labelled, ds.num_classes(), ds.rate_hz,
                opt->cloth.c_str(), secs, double(ds.num_readings()) / std::max(secs, 1e-9));
  });
}

}  // namespace plies::cli
