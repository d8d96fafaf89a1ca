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
      "Default size: the reference work's (~19,000 labelled grasp readings; episodes per class 20/12/11/11 planned).\n"
      "Labels follow what a final lift would carry: a grasp whose top layer was swept past the skin is labelled\n"
      "with the layers still between the pads (the planned pinch stays in the 'layers' column); the count of\n"
      "such relabelled episodes is printed.\n"
      "--camera adds a simulated webcam's frames of every labelled grasp (docs/simulator.md, \"The camera\").\n"
      "Examples:\n"
      "  plies simulate --cloth gray_towel --seed 1 -o gray.h5\n"
      "  plies simulate --cloth white_towel --camera --camera-width 160 -o white_cam.h5");
  auto opt = std::make_shared<SimOptions>();
  auto out = std::make_shared<std::string>();
  auto cloths = std::make_shared<std::string>(default_cloths_path());
  auto epc = std::make_shared<long long>(0);
  auto quiet = std::make_shared<bool>(false);
  sub->add_option("--cloth", opt->cloth, "Cloth name from the cloth table")->capture_default_str();
  sub->add_option("--cloths", *cloths,
                  "Cloth table (JSON, docs/simulator.md); default: the one built into plies (datasets/cloths.json)");
  auto* o_epc = sub->add_option("--episodes-per-class", *epc, "Episodes of each class");
  auto* o_rd = sub->add_option("--readings", opt->readings, "Simulate enough episodes for this many readings in total");
  o_epc->excludes(o_rd);
  sub->add_option("--rate", opt->rate_hz, "Sampling rate in Hz")->capture_default_str();
  sub->add_option("--seed", opt->seed, "Random seed: same seed and arguments, identical readings")->capture_default_str()->check(whole_number(0));
  sub->add_option("--layers", opt->layers, "Layer counts to simulate, one class each in this order (e.g. 0,1,2,3)")
      ->delimiter(',')
      ->allow_extra_args(false)  // one argument: the next ones are not layer counts
      ->capture_default_str();
  sub->add_option("--sensor-instances", opt->sensor_instances, "Episodes cycle over this many boards (0 .. n-1)")
      ->capture_default_str();
  sub->add_option("--sweep-tau", opt->sweep_tau_s,
                  "Seconds the squeeze takes to sweep a thick stack's top fold off the skin (time constant after "
                  "contact); 0 = swept by the time the tips meet")
      ->capture_default_str();
  sub->add_option("--threads", opt->threads, "Worker threads (0 = all cores)")->capture_default_str()->check(thread_count());
  sub->add_flag("--camera", opt->camera,
                "Also render a webcam's frames of every labelled grasp (JPEG, stored in /frames of the file)");
  auto* o_cw = sub->add_option("--camera-width", opt->camera_options.width,
                               "Frame width in pixels (height = 3/4 of it); the crop around the sensor scales with it "
                               "(360 at 640, 90 at 160)")
                   ->capture_default_str();
  auto* o_cf = sub->add_option("--camera-fps", opt->camera_options.fps, "Frames per second; 0 = rate / 7.5")
                   ->capture_default_str()
                   ->check(finite_number(0));
  bool* fixed = &opt->camera_options.vary;
  auto* o_cn = sub->add_flag_callback("--camera-fixed", [fixed] { *fixed = false; },
                                      "Nominal camera: no per-episode lighting, white balance, pose, blur, noise or "
                                      "JPEG-quality changes");
  sub->add_flag("-q,--quiet", *quiet, "No progress bar");
  sub->add_option("-o,--output", *out, "Dataset file to write (.h5)")->check(dataset_path())->required();
  sub->callback([=, &app] {
    check_outputs_spare_inputs({{"-o", *out}}, {*cloths});  // "" (the built-in table) is no file
    if (o_epc->count() && *epc <= 0) throw UsageError("--episodes-per-class must be positive, got " + std::to_string(*epc));
    if (o_epc->count() && *epc > 1'000'000) throw UsageError("--episodes-per-class: at most 1000000");
    if (o_rd->count() && opt->readings <= 0)
      throw UsageError("--readings must be positive, got " + std::to_string(opt->readings));
    for (auto* o : {o_cw, o_cf, o_cn})
      if (o->count() && !opt->camera) throw UsageError(o->get_name() + " needs --camera");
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
    if (opt->camera) {
      cmd += " --camera --camera-width " + std::to_string(opt->camera_options.width);
      if (opt->camera_options.fps > 0) cmd += " --camera-fps " + CLI::detail::to_string(opt->camera_options.fps);
      if (!opt->camera_options.vary) cmd += " --camera-fixed";
    }
    opt->command = cmd;
    const SimConfig cfg = load_sim_config(*cloths);
    const auto t0 = std::chrono::steady_clock::now();
    const Dataset ds = simulate_dataset(cfg, *opt);
    const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    write_dataset(ds, *out);
    std::size_t labelled = 0;
    for (auto l : ds.reading_labels) labelled += l >= 0;
    std::printf("wrote %s: %s, %zu readings (%zu labelled), %s, %g Hz, cloth %s [SIMULATED] in %.2f s (%.0f readings/s)\n",
                out->c_str(), count_of((long long)ds.num_episodes(), "episode").c_str(), ds.num_readings(), labelled,
                count_of((long long)ds.num_classes(), "class", "classes").c_str(), ds.rate_hz,
                opt->cloth.c_str(), secs, double(ds.num_readings()) / std::max(secs, 1e-9));
    const std::size_t relabelled = count_relabelled(ds);
    std::printf("relabelled %zu of %zu episodes: a layer swept past the skin left the pinch, so each is labelled with "
                "the layers a lift would carry (the planned pinch stays in the 'layers' column)\n",
                relabelled, ds.num_episodes());
    if (relabelled) {
      // A class that lost episodes to the relabelling may be left too small to split.
      std::fflush(stdout);
      const ClassCounts counts = count_classes(ds);
      const auto &planned = ds.meta("layers")->numbers, &held = ds.meta("layers_held")->numbers;
      for (std::size_t k = 0; k < ds.num_classes(); ++k) {
        bool lost = false;
        for (std::size_t e = 0; e < planned.size(); ++e)
          lost |= planned[e] != held[e] && ds.classes[k].rfind(std::to_string(int(planned[e])) + " layer", 0) == 0;
        if (lost && counts.episodes[k] < 2)
          std::fprintf(stderr,
                       "plies simulate: note: class '%s' has %s after relabelling (cv's paper split needs "
                       "at least 2 per class; simulate more episodes)\n",
                       ds.classes[k].c_str(), count_of((long long)counts.episodes[k], "episode").c_str());
      }
    }
    if (!ds.frames.empty()) {
      const Frames& f = ds.frames;
      std::printf("camera: %zu frames of %d x %d at %g fps, crop %d around (%g, %g), %.1f KiB per frame (JPEG) "
                  "[SIMULATED]\n",
                  f.size(), f.width, f.height, f.fps, f.crop, f.sensor_x, f.sensor_y,
                  double(f.encoded.size()) / 1024.0 / double(f.size()));
    }
  });
}

}  // namespace plies::cli
