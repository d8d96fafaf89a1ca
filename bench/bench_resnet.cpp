// ResNet-18, the image baseline: training throughput (images/s) and
// inference milliseconds per frame of plies (LibTorch C++) against Debian's
// PyTorch for Python on the same model, batch, input size and thread count,
// measured in the same run.
//
//   bench_resnet            224 x 224 (the recipe) and 56 x 56: ~3 minutes on 2 quiet cores
//   bench_resnet --quick    56 x 56 only (frames 160 wide, as plies reproduce --quick): ~1 minute
//   env PLIES_BENCH_THREADS (default: all cores)
//
// The peer (bench/resnet_peer.py) runs as a coprocess; its calls alternate
// with plies' one by one (plies, peer, plies, peer, ...), so both sides see
// the same load on a shared machine. Reported: each side's median, and
// x_vs_pytorch, the median of the paired ratios (> 1: plies faster).
//
// BM_TrainStep/S: one step of the recipe's optimiser over a batch of 64
// prepared S x S images: forward, cross entropy, backward, Adam (lr 1e-3),
// the calls train_image_model makes per batch, in its channels-last layout
// (augmentation excluded on both sides). Two peers: torchvision as users
// run it (NCHW; x_vs_pytorch) and tuned to plies' layout (channels_last;
// x_vs_pytorch_cl). Then one epoch of plies' trainer itself over synthetic
// camera frames (640 x 480 for 224, 160 x 120 for 56; 5 batches of 64):
// epoch_images_per_s includes decoding and augmentation (random crop,
// flip, normalise; augment_ms_per_image), and recipe_epoch_s is the
// recipe's epoch on a default `plies simulate --camera` gray_towel set
// (its labelled frames in plies train's split: fit at the epoch rate,
// validation at the batch-21 inference rate).
//
// BM_Infer/S/B: an eval-mode forward of B prepared inputs (B = 1: a frame;
// B = 21: one hold's frames, 0.4 s at the camera's 53 fps, as the image
// policies classify them), in ms per frame, at 1 thread (the policies'
// setting: one predictor per worker thread) and at all cores;
// prep_ms_per_frame is plies' preparation of whole frames (crop around the
// sensor, resize, centre crop, normalise), which predict_proba adds.
#include <benchmark/benchmark.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <thread>

#include "bench/bench_util.hpp"
#include "datasets/frames.hpp"
#include "models/resnet18.hpp"
#include "src/hdf5_store.hpp"
#include "src/rng.hpp"
#include "src/splits.hpp"
#include "train/deep_trainer.hpp"
#include "train/image_trainer.hpp"
#include "train/trainer_detail.hpp"

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

namespace {

constexpr int kBatch = 64;

using plies::bench::bench_threads;

double seconds_since(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }

// bench/resnet_peer.py as a coprocess: one line in, one timed call, its seconds out.
class Peer {
 public:
  Peer(const char* mode, int S, int B, int threads, bool channels_last = false) {
    int in[2], out[2];
    if (::pipe(in) != 0 || ::pipe(out) != 0) return;
    pid_ = ::fork();
    if (pid_ == 0) {
      ::dup2(in[0], 0);
      ::dup2(out[1], 1);
      ::close(in[1]);
      ::close(out[0]);
      const std::string script = plies::bench::peer_script("resnet_peer.py");
      const std::string s = std::to_string(S), b = std::to_string(B), t = std::to_string(threads);
      ::execl("/usr/bin/python3", "python3", script.c_str(), mode, s.c_str(), b.c_str(), t.c_str(),
              channels_last ? "channels_last" : "nchw", (char*)nullptr);
      ::_exit(127);
    }
    ::close(in[0]);
    ::close(out[1]);
    to_ = ::fdopen(in[1], "w");
    from_ = ::fdopen(out[0], "r");
    char line[256];
    ok_ = from_ && std::fgets(line, sizeof line, from_) && std::strncmp(line, "ready", 5) == 0;
  }
  ~Peer() {
    if (to_) std::fclose(to_);
    if (from_) std::fclose(from_);
    if (pid_ > 0) ::waitpid(pid_, nullptr, 0);
  }
  bool ok() const { return ok_; }
  double call() {
    char line[256];
    if (!ok_ || std::fputs("go\n", to_) < 0 || std::fflush(to_) != 0 || !std::fgets(line, sizeof line, from_)) {
      ok_ = false;
      return 0;
    }
    return std::atof(line);
  }

 private:
  pid_t pid_ = -1;
  std::FILE *to_ = nullptr, *from_ = nullptr;
  bool ok_ = false;
};

// Runs `rounds` rounds of alternating calls (plies, then each peer) and
// reports each side's median and the median of the per-round ratios peer / plies.
struct Paired {
  double plies = 0;
  std::vector<double> peer, ratio;  // per peer
};
template <class F>
Paired alternate(F&& plies_call, std::vector<Peer*> peers, int rounds, int warmup) {
  for (int i = 0; i < warmup; ++i) {
    plies_call();
    for (Peer* p : peers) p->call();
  }
  std::vector<double> a;
  std::vector<std::vector<double>> b(peers.size()), r(peers.size());
  for (int i = 0; i < rounds; ++i) {
    const auto t0 = Clock::now();
    plies_call();
    a.push_back(seconds_since(t0));
    for (std::size_t k = 0; k < peers.size(); ++k) {
      b[k].push_back(peers[k]->call());
      r[k].push_back(b[k].back() / a.back());
    }
  }
  Paired out;
  out.plies = plies::bench::median(a);
  for (std::size_t k = 0; k < peers.size(); ++k) {
    out.peer.push_back(plies::bench::median(b[k]));
    out.ratio.push_back(plies::bench::median(r[k]));
  }
  return out;
}

// Frame width whose sensor crop (crop = width * 360 / 640) gives input S.
int frame_width_for(int S) { return S == 224 ? 640 : S == 56 ? 160 : int(std::lround(S * 640.0 / 224.0)); }

// 4 classes x 4 episodes x 20 frames of W x 3W/4 (JPEG), every frame labelled.
plies::Dataset synthetic_frames(int W) {
  plies::Dataset ds;
  ds.classes = {"0 layers", "1 layer", "2 layers", "3 layers"};
  ds.channels = {"x"};
  ds.rate_hz = 400;
  ds.source = "benchmark fixture";
  const int H = W * 3 / 4;
  plies::Frames& fr = ds.frames;
  fr.width = W, fr.height = H, fr.fps = 53.3;
  fr.crop = int(std::lround(W * 360.0 / 640.0));
  fr.sensor_x = W / 2.0, fr.sensor_y = H * 0.6;
  fr.byte_offsets = {0};
  fr.episode_offsets = {0};
  plies::Rng rng(3);
  plies::Image im;
  im.width = W, im.height = H;
  im.bgr.resize(std::size_t(W) * std::size_t(H) * 3);
  for (int e = 0; e < 16; ++e) {
    std::vector<float> rows(20, 0.0f);
    const int64_t first = ds.num_readings();
    ds.add_episode(rows.data(), 20, e % 4);
    for (int f = 0; f < 20; ++f) {
      for (std::size_t p = 0; p < im.bgr.size(); ++p) im.bgr[p] = uint8_t((p / 3 + std::size_t(f * 7)) % 251 + rng.below(5));
      const auto bytes = plies::encode_frame(im, 90);
      fr.encoded.insert(fr.encoded.end(), bytes.begin(), bytes.end());
      fr.byte_offsets.push_back(int64_t(fr.encoded.size()));
      fr.reading.push_back(first + f);
      fr.timestamps.push_back(f / 53.3);
    }
    fr.episode_offsets.push_back(int64_t(fr.reading.size()));
  }
  return ds;
}

// One epoch of the recipe on a default `plies simulate --camera` gray_towel
// set: the labelled frames of plies train's split (train_frac 0.95, seed 0),
// 15 % of each class's episodes validating (split_validation). Counted on
// 160-wide frames: the frame count does not depend on the width.
struct RecipeFrames {
  std::size_t fit = 0, val = 0;
};
RecipeFrames recipe_frames() {
  static const RecipeFrames r = [] {
    RecipeFrames out;
    const auto path = fs::temp_directory_path() / ("plies_bench_resnet_" + std::to_string(::getpid()) + ".h5");
    const std::string cmd = std::string(PLIES_BINARY_DIR) +
                            "/plies simulate --cloth gray_towel --camera --camera-width 160 -q -o " + path.string() +
                            " > /dev/null 2>&1";
    if (std::system(cmd.c_str()) != 0) return out;
    const plies::Dataset ds = plies::read_dataset(path.string());
    fs::remove(path);
    const auto split = plies::train_split(ds, plies::labelled_sizes(ds), 0.95, 0);
    std::vector<std::size_t> fit, val;
    plies::detail::split_validation(ds, split.train, 0.15, 0, fit, val);
    const auto n = plies::labelled_frame_counts(ds);
    for (auto e : fit) out.fit += n[e];
    for (auto e : val) out.val += n[e];
    return out;
  }();
  return r;
}

double g_infer_ms_21[2] = {0, 0};  // [224, 56]: the recipe epoch's validation pass

void BM_TrainStep(benchmark::State& state) {
  const int S = int(state.range(0)), threads = plies::set_torch_threads(int(state.range(1)));
  const int rounds = S >= 224 ? 5 : 9;
  Peer peer("train", S, kBatch, threads), tuned("train", S, kBatch, threads, /*channels_last=*/true);
  if (!peer.ok() || !tuned.ok()) return plies::bench::peer_failed(state, "bench/resnet_peer.py");
  plies::ResNet18 net(4);
  at::Generator gen = at::detail::createCPUGenerator(1);
  net->init_parameters(gen);
  net->train();
  net->to_channels_last();  // as train_image_model trains
  torch::optim::Adam adam(net->parameters(), torch::optim::AdamOptions(1e-3));
  const auto x = torch::randn({kBatch, 3, S, S}, gen).contiguous(at::MemoryFormat::ChannelsLast);
  const auto y = torch::randint(0, 4, {kBatch}, gen, torch::kLong);
  const auto step = [&] {  // train_image_model's calls per batch
    auto loss = torch::nn::functional::cross_entropy(net->forward(x), y);
    adam.zero_grad();
    loss.backward();
    adam.step();
  };
  Paired p;
  for (auto _ : state) p = alternate(step, {&peer, &tuned}, rounds, /*warmup=*/1);
  state.counters["step_images_per_s"] = kBatch / p.plies;
  state.counters["pytorch_images_per_s"] = kBatch / p.peer[0];
  state.counters["x_vs_pytorch"] = p.ratio[0];
  state.counters["pytorch_cl_images_per_s"] = kBatch / p.peer[1];
  state.counters["x_vs_pytorch_cl"] = p.ratio[1];
  state.counters["threads"] = threads;

  // The trainer itself, one epoch of 5 batches over frames that crop to S.
  const plies::Dataset ds = synthetic_frames(frame_width_for(S));
  std::vector<std::size_t> eps(ds.num_episodes());
  for (std::size_t i = 0; i < eps.size(); ++i) eps[i] = i;
  plies::ImageTrainOptions o;
  o.epochs = 1;
  o.batch = kBatch;
  o.val_frac = 0;
  o.threads = threads;
  o.progress = false;
  const auto m = plies::train_image_model(ds, eps, o);
  const auto& row = m.training["history"][0];
  const double epoch = row["images_per_s"].get<double>();
  state.counters["epoch_images_per_s"] = epoch;
  state.counters["trainer_step_images_per_s"] = row["step_images_per_s"].get<double>();
  state.counters["augment_ms_per_image"] = row["augment_ms_per_image"].get<double>();
  const RecipeFrames rf = recipe_frames();
  state.counters["recipe_fit_frames"] = double(rf.fit);
  state.counters["recipe_val_frames"] = double(rf.val);
  const double val_ms = g_infer_ms_21[S >= 224 ? 0 : 1];
  state.counters["recipe_epoch_s"] = epoch > 0 ? double(rf.fit) / epoch + double(rf.val) * val_ms / 1e3 : 0;
}

void BM_Infer(benchmark::State& state) {
  const int S = int(state.range(0)), B = int(state.range(1)), threads = int(state.range(2));
  // A model of this input side, torchvision's initialisation.
  const int W = frame_width_for(S);
  plies::Frames fr;
  fr.width = W, fr.height = W * 3 / 4, fr.crop = int(std::lround(W * 360.0 / 640.0));
  fr.sensor_x = W / 2.0, fr.sensor_y = fr.height * 0.6;
  const auto g = plies::image_geometry(fr, 0);
  plies::ImageModel m;
  m.classes = {"0 layers", "1 layer", "2 layers", "3 layers"};
  m.input = g.input, m.resize = g.resize, m.crop = g.crop;
  m.frame_width = fr.width, m.frame_height = fr.height, m.sensor_x = g.sensor_x, m.sensor_y = g.sensor_y;
  {
    plies::ResNet18 net(4);
    at::Generator gen = at::detail::createCPUGenerator(1);
    net->init_parameters(gen);
    auto p = net->named_parameters();
    auto b = net->named_buffers();
    for (const auto& [name, shape] : plies::resnet18_tensor_shapes(4)) {
      const auto t = (p.contains(name) ? p[name] : b[name]).contiguous();
      m.weights[name].assign(t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
    }
  }
  plies::ImagePredictor pred(m, threads);
  Peer peer("infer", S, B, threads);
  if (!peer.ok()) return plies::bench::peer_failed(state, "bench/resnet_peer.py");
  std::vector<float> x(std::size_t(B) * 3 * std::size_t(S) * std::size_t(S)), out(std::size_t(B) * 4);
  plies::Rng rng(1);
  for (auto& v : x) v = float(rng.normal());
  Paired p;
  for (auto _ : state)
    p = alternate([&] { pred.forward(x.data(), std::size_t(B), out.data()); }, {&peer}, 15, /*warmup=*/3);
  // Preparation of a whole frame (not in the peer's figure): what predict_proba adds per frame.
  plies::Image frame;
  frame.width = fr.width, frame.height = fr.height;
  frame.bgr.resize(std::size_t(fr.width) * std::size_t(fr.height) * 3);
  for (std::size_t i = 0; i < frame.bgr.size(); ++i) frame.bgr[i] = uint8_t(rng.below(256));
  std::vector<double> t;
  for (int r = 0; r < 15; ++r) {
    const auto t0 = Clock::now();
    benchmark::DoNotOptimize(pred.prepare(frame, g.sensor_x, g.sensor_y).data());
    t.push_back(seconds_since(t0));
  }
  const double ms = 1e3 * p.plies / B;
  if (B == 21 && threads == bench_threads()) g_infer_ms_21[S >= 224 ? 0 : 1] = ms;
  state.counters["ms_per_frame"] = ms;
  state.counters["pytorch_ms_per_frame"] = 1e3 * p.peer[0] / B;
  state.counters["x_vs_pytorch"] = p.ratio[0];
  state.counters["prep_ms_per_frame"] = 1e3 * plies::bench::median(t);
  state.counters["threads"] = threads;
}

}  // namespace

int main(int argc, char** argv) {
  plies::bench::help_if_asked(argc, argv,
      "bench_resnet: ResNet-18 (the image baseline) training images/s and inference ms per frame against\n"
      "PyTorch + torchvision on the same model, batch, size and threads. Ratio: x_vs_pytorch.\n"
      "Settings: --quick (56 x 56 only), PLIES_BENCH_THREADS (all cores).");
  plies::bench::peer_script("resnet_peer.py");
  bool quick = false;
  std::vector<char*> args;
  for (int i = 0; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) quick = true;
    else args.push_back(argv[i]);
  }
  int n = int(args.size());
  const std::vector<int> sizes = quick ? std::vector<int>{56} : std::vector<int>{224, 56};
  // Inference first: the recipe epoch uses its batch-21 figure. Threads: 1
  // (how the image policies run it, one predictor per worker) and all cores.
  std::vector<int> threads = {1};
  if (bench_threads() != 1) threads.push_back(bench_threads());
  for (const int S : sizes)
    for (const int B : {1, 21})
      for (const int T : threads)
        benchmark::RegisterBenchmark("BM_Infer", BM_Infer)
            ->Args({S, B, T})->ArgNames({"size", "batch", "threads"})->Unit(benchmark::kMillisecond)->Iterations(1)->UseRealTime();
  // Training: all cores; at 56 also 1 thread (less exposed to a busy machine's other jobs).
  for (const int S : sizes)
    for (const int T : threads)
      if (S < 224 || T == bench_threads())
        benchmark::RegisterBenchmark("BM_TrainStep", BM_TrainStep)
            ->Args({S, T})->ArgNames({"size", "threads"})->Unit(benchmark::kSecond)->Iterations(1)->UseRealTime();
  return plies::bench::run_main(n, args.data(), [] {});
}
