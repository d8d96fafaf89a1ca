#include "train/image_trainer.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <opencv2/core.hpp>

#include "datasets/sequences.hpp"
#include "models/resnet18.hpp"
#include "src/error.hpp"
#include "src/interrupt.hpp"
#include "src/metrics.hpp"
#include "src/number_text.hpp"
#include "src/progress.hpp"
#include "src/rng.hpp"
#include "src/splits.hpp"
#include "train/deep_trainer.hpp"
#include "train/trainer_detail.hpp"

namespace plies {
namespace {

namespace F = torch::nn::functional;
using Clock = std::chrono::steady_clock;

// Resized sensor crops kept in memory across epochs when they fit: at 224
// (resize 256) a frame's crop is 192 KiB, so 2,700 frames fill the budget;
// beyond it every use decodes again (a 640 x 480 JPEG decodes in ~2 ms, a
// ResNet-18 step costs ~50 ms per image here, so decoding stays a few %).
constexpr std::size_t kCropCacheBytes = std::size_t(512) << 20;
// Validation and evaluation batches (inference only: memory, not the recipe).
constexpr std::size_t kEvalBatch = 32;

struct Sample {
  std::size_t frame = 0, episode = 0;
  int64_t label = 0;
};

// Labelled frames of `episodes`, in episode order.
std::vector<Sample> labelled_frames(const Dataset& ds, const std::vector<std::size_t>& episodes) {
  std::vector<Sample> out;
  const Frames& fr = ds.frames;
  for (std::size_t e : episodes)
    for (int64_t f = fr.episode_offsets[e]; f < fr.episode_offsets[e + 1]; ++f) {
      const int32_t y = ds.reading_label(std::size_t(fr.reading[std::size_t(f)]), e);
      if (y >= 0) out.push_back({std::size_t(f), e, y});
    }
  return out;
}

// Checks what the trainer and the evaluation index: offsets and readings in range.
void check_frames(const Dataset& ds, const std::string& where) {
  const Frames& fr = ds.frames;
  const std::size_t F = fr.size(), E = ds.num_episodes();
  if (fr.episode_offsets.size() != E + 1 || fr.episode_offsets.front() != 0 || fr.episode_offsets.back() != int64_t(F))
    throw Error(where + ": frame episode offsets do not cover the " + std::to_string(F) + " frames of " +
                std::to_string(E) + " episodes");
  if (fr.byte_offsets.size() != F + 1) throw Error(where + ": frame byte offsets do not match the frame count");
  for (std::size_t e = 0; e < E; ++e) {
    if (fr.episode_offsets[e] > fr.episode_offsets[e + 1])
      throw Error(where + ": frame offsets of episode " + std::to_string(e) + " decrease");
    for (int64_t f = fr.episode_offsets[e]; f < fr.episode_offsets[e + 1]; ++f) {
      const int64_t r = fr.reading[std::size_t(f)];
      if (r < ds.episode_offsets[e] || r >= ds.episode_offsets[e + 1])
        throw Error(where + ": frame " + std::to_string(f) + " of episode " + std::to_string(e) + " names reading " +
                    std::to_string(r) + ", outside that episode");
    }
  }
  if (fr.width <= 0 || fr.height <= 0)
    throw Error(where + ": frames of " + std::to_string(fr.width) + " x " + std::to_string(fr.height) + " pixels");
}

// The network input of one resized crop: the input x input window at
// (ox, oy), mirrored if `flip`, as normalised RGB [3, input, input].
void to_input(const Image& resized, int ox, int oy, int input, bool flip, const std::array<float, 3>& mean,
              const std::array<float, 3>& sd, float* out) {
  const cv::Mat whole(resized.height, resized.width, CV_8UC3, const_cast<uint8_t*>(resized.bgr.data()));
  cv::Mat win = whole(cv::Rect(ox, oy, input, input)), view;
  if (flip) cv::flip(win, view, /*flipCode=*/1);  // horizontal
  else view = win;
  const std::size_t plane = std::size_t(input) * std::size_t(input);
  float scale[3], shift[3];
  for (int c = 0; c < 3; ++c) {
    scale[c] = 1.0f / (255.0f * sd[std::size_t(c)]);
    shift[c] = -mean[std::size_t(c)] / sd[std::size_t(c)];
  }
  for (int y = 0; y < input; ++y) {
    const uint8_t* row = view.ptr<uint8_t>(y);
    for (int x = 0; x < input; ++x) {
      const std::size_t i = std::size_t(y) * std::size_t(input) + std::size_t(x);
      // BGR in, RGB out: channel c of the network is byte 2 - c of the pixel.
      for (int c = 0; c < 3; ++c) out[std::size_t(c) * plane + i] = float(row[3 * x + 2 - c]) * scale[c] + shift[c];
    }
  }
}

// Decoded, cropped and resized frames, kept while they fit in the budget.
class CropSource {
 public:
  CropSource(const Dataset& ds, const ImageGeometry& g, std::string where, std::size_t slots)
      : ds_(ds), g_(g), where_(std::move(where)) {
    const std::size_t each = std::size_t(g.resize) * std::size_t(g.resize) * 3;
    if (slots * each <= kCropCacheBytes) cache_.resize(slots);
  }
  const Image& get(std::size_t slot, std::size_t frame) {
    if (!cache_.empty() && !cache_[slot].empty()) return cache_[slot];
    Image im = crop_resize(dataset_frame(ds_, frame, where_), g_.sensor_x, g_.sensor_y, g_.crop, g_.resize);
    if (cache_.empty()) return scratch_ = std::move(im);
    return cache_[slot] = std::move(im);
  }
  bool cached() const { return !cache_.empty(); }

 private:
  const Dataset& ds_;
  ImageGeometry g_;
  std::string where_;
  std::vector<Image> cache_;
  Image scratch_;
};

// Batch sizes for n samples: full batches, and the remainder as its own
// batch, except that a remainder of one sample joins the batch before it
// (batch norm in training cannot normalise a single 1 x 1 feature map at
// layer4, and no sample is dropped).
std::vector<std::size_t> batch_sizes(std::size_t n, std::size_t B) {
  std::vector<std::size_t> s(n / B, B);
  const std::size_t r = n % B;
  if (r == 1 && !s.empty()) s.back() += 1;
  else if (r > 0) s.push_back(r);
  return s;
}

void copy_module(ResNet18& from, ResNet18& to) {
  torch::NoGradGuard g;
  auto tp = to->named_parameters();
  for (auto& p : from->named_parameters()) tp[p.key()].copy_(p.value());
  auto tb = to->named_buffers();
  for (auto& b : from->named_buffers()) tb[b.key()].copy_(b.value());
}

void store(ResNet18& net, ImageModel& m) {
  std::map<std::string, torch::Tensor> all;
  for (auto& p : net->named_parameters()) all[p.key()] = p.value();
  for (auto& b : net->named_buffers()) all[b.key()] = b.value();
  m.weights.clear();
  for (const auto& [name, shape] : resnet18_tensor_shapes(int64_t(m.classes.size()))) {
    const auto t = all.at(name).detach().contiguous();
    m.weights[name].assign(t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
  }
}

void restore(const ImageModel& m, ResNet18& net) {
  std::map<std::string, torch::Tensor> all;
  for (auto& p : net->named_parameters()) all[p.key()] = p.value();
  for (auto& b : net->named_buffers()) all[b.key()] = b.value();
  torch::NoGradGuard g;
  for (const auto& [name, shape] : resnet18_tensor_shapes(int64_t(m.classes.size()))) {
    const auto it = m.weights.find(name);
    if (it == m.weights.end()) throw Error("resnet18 model: weight '" + name + "' is missing");
    auto& dst = all.at(name);
    if (std::size_t(dst.numel()) != it->second.size())
      throw Error("resnet18 model: weight '" + name + "' holds " + std::to_string(it->second.size()) +
                  " values, expected " + shape_text(shape));
    dst.copy_(torch::from_blob(const_cast<float*>(it->second.data()), dst.sizes(), torch::kFloat32));
  }
}

// Frame-level balanced accuracy of `net` on `samples` (centre crops).
double balanced_accuracy_on(ResNet18& net, CropSource& src, const std::vector<Sample>& samples,
                            const ImageGeometry& g, std::size_t K) {
  torch::NoGradGuard ng;
  ConfusionMatrix cm(K);
  const int in = g.input, off = (g.resize - g.input) / 2;
  const std::size_t per = std::size_t(3) * std::size_t(in) * std::size_t(in);
  std::vector<float> x;
  for (std::size_t b = 0; b < samples.size(); b += kEvalBatch) {
    const std::size_t n = std::min(kEvalBatch, samples.size() - b);
    x.resize(n * per);
    for (std::size_t i = 0; i < n; ++i)
      to_input(src.get(b + i, samples[b + i].frame), off, off, in, false, kImageNetMean, kImageNetStd, x.data() + i * per);
    const auto pred = net->forward(torch::from_blob(x.data(), {int64_t(n), 3, in, in})).argmax(1);
    const auto* p = pred.data_ptr<int64_t>();
    for (std::size_t i = 0; i < n; ++i) cm.add(int(samples[b + i].label), int(p[i]));
  }
  return cm.balanced_accuracy();
}

double median_of(const std::vector<double>& sorted) {
  const std::size_t n = sorted.size();
  return n == 0 ? 0.0 : n % 2 ? sorted[n / 2] : 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]);
}


}  // namespace

// ------------------------------------------------------------------ options, geometry

bool is_image_model(const std::string& name) { return name == kImageModelKind; }

void check_image_train_options(const ImageTrainOptions& o) {
  const auto fail = [](const std::string& flag, const std::string& want, const std::string& got) {
    throw UsageError(flag + " must be " + want + ", not " + got);
  };
  if (o.epochs < 1) fail("--epochs", "at least 1", std::to_string(o.epochs));
  if (o.batch < 2) fail("--batch", "at least 2 (batch norm needs two images)", std::to_string(o.batch));
  if (!(std::isfinite(o.lr) && o.lr > 0)) fail("--lr", "a positive finite number", number_text(o.lr));
  if (o.input != 0 && (o.input < 16 || o.input > 2048))
    fail("input", "in [16, 2048] pixels (or 0: from the crop)", std::to_string(o.input));
  if (!(o.val_frac >= 0 && o.val_frac < 1)) fail("--val-frac", "in [0, 1)", number_text(o.val_frac));
  if (o.patience < 0) fail("--patience", "at least 0 (0 = no early stopping)", std::to_string(o.patience));
  if (o.threads < 0) fail("--threads", "at least 0", std::to_string(o.threads));
  if (o.stop_after < 0) fail("stop_after", "at least 0", std::to_string(o.stop_after));
}

ImageTrainOptions image_options_from_spec(const ModelSpec& spec, ImageTrainOptions base) {
  if (!is_image_model(spec.name)) throw UsageError("model '" + spec.name + "' is not an image model (resnet18)");
  spec.require_known({"input", "weights", "epochs", "batch", "lr"});
  const auto whole = [&spec](const char* key, long long fallback, long long lo, long long hi, const char* what) {
    const long long v = spec.get_int(key, fallback);
    if (v < lo || v > hi)
      throw UsageError("model 'resnet18': " + std::string(key) + "=" + std::to_string(v) + " must be " + what);
    return int(v);
  };
  base.input = whole("input", base.input, 0, 2048, "in [16, 2048] pixels (0: from the crop)");
  if (base.input != 0 && base.input < 16)
    throw UsageError("model 'resnet18': input=" + std::to_string(base.input) + " must be in [16, 2048] pixels (0: from the crop)");
  base.epochs = whole("epochs", base.epochs, 1, 1000000, "at least 1");
  base.batch = whole("batch", base.batch, 2, 1000000, "at least 2 (batch norm needs two images)");
  base.lr = spec.get_double("lr", base.lr);
  if (!(base.lr > 0)) throw UsageError("model 'resnet18': lr=" + number_text(base.lr) + " must be a positive number");
  base.weights = spec.get_string("weights", base.weights);
  return base;
}

void require_frames(const Dataset& ds, const std::string& where) {
  if (ds.frames.empty()) throw Error(where + ": no camera frames (plies simulate --camera, or import --frames)");
}

void check_image_weights(const std::string& path) {
  at::Generator gen = at::detail::createCPUGenerator(0);
  ResNet18 net{2};
  net->init_parameters(gen);
  load_torchvision_weights(net, path, gen);
}

ImageGeometry image_geometry(const Frames& fr, int input) {
  ImageGeometry g;
  if (fr.crop > 0) {
    g.crop = fr.crop;
    g.sensor_x = fr.sensor_x;
    g.sensor_y = fr.sensor_y;
  } else {  // the whole frame: its largest centred square
    g.crop = std::min(fr.width, fr.height);
    g.sensor_x = fr.width / 2.0;
    g.sensor_y = fr.height / 2.0;
  }
  g.input = input > 0 ? input : std::max(16, int(std::lround(g.crop * 224.0 / 360.0)));
  g.resize = int(std::lround(g.input * 256.0 / 224.0));
  return g;
}

std::vector<std::size_t> labelled_frame_counts(const Dataset& ds) {
  std::vector<std::size_t> n(ds.num_episodes(), 0);
  if (ds.frames.empty()) return n;
  for (std::size_t e = 0; e < ds.num_episodes(); ++e)
    for (int64_t f = ds.frames.episode_offsets[e]; f < ds.frames.episode_offsets[e + 1]; ++f)
      n[e] += ds.reading_label(std::size_t(ds.frames.reading[std::size_t(f)]), e) >= 0;
  return n;
}

// ------------------------------------------------------------------ training

ImageModel train_image_model(const Dataset& ds, const std::vector<std::size_t>& train_episodes,
                             const ImageTrainOptions& o) {
  check_image_train_options(o);
  require_frames(ds, "data");
  check_frames(ds, "data");
  for (const std::string* file : {&o.checkpoint, &o.metrics_log}) {
    if (file->empty()) continue;
    const auto dir = std::filesystem::path(*file).parent_path();
    std::error_code ec;
    if (!dir.empty() && !std::filesystem::is_directory(dir, ec))
      throw Error(*file + ": folder " + dir.string() + " does not exist");
  }
  const int threads = set_torch_threads(o.threads);
  require_two_classes(ds);  // 2..32 classes with labelled readings, naming the file (src/splits.hpp)
  const std::size_t K = ds.num_classes();
  const ImageGeometry g = image_geometry(ds.frames, o.input);

  std::vector<std::size_t> fit_eps, val_eps;
  detail::split_validation(ds, train_episodes, o.val_frac, o.seed, fit_eps, val_eps);
  const auto fit = labelled_frames(ds, fit_eps), val = labelled_frames(ds, val_eps);
  if (fit.size() < 2)
    throw Error("data: " + std::to_string(fit.size()) + " labelled frame(s) in the " + std::to_string(fit_eps.size()) +
                " training episodes; ResNet-18 needs at least 2 (batch norm)");
  const std::string who = o.label.empty() ? std::string("train resnet18") : o.label;
  {
    std::vector<bool> has(ds.num_episodes(), false);
    for (const auto& s : fit) has[s.episode] = true;
    for (const auto& s : val) has[s.episode] = true;
    std::vector<std::size_t> left_out;
    for (auto e : train_episodes)
      if (!has[e]) left_out.push_back(e);
    if (!left_out.empty())  // said even without a progress bar: nothing is dropped silently
      std::fprintf(stderr, "%s: %s\n", who.c_str(),
                   left_out_message(left_out, train_episodes.size(), "no labelled frame").c_str());
  }

  at::Generator gen = at::detail::createCPUGenerator(derive_seed(o.seed, 0x1418));
  ResNet18 net{int64_t(K)}, best{int64_t(K)};
  net->init_parameters(gen);
  std::string source = "from scratch";
  if (!o.weights.empty()) source = load_torchvision_weights(net, o.weights, gen);
  if (o.progress) {
    std::fprintf(stderr, "%s: %zu frames (%zu episodes) to fit, %zu to validate; crop %d px around (%.0f, %.0f) -> %d -> %d x %d input; %s\n",
                 who.c_str(), fit.size(), fit_eps.size(), val.size(), g.crop, g.sensor_x, g.sensor_y, g.resize,
                 g.input, g.input, source.c_str());
  }
  net->to_channels_last();  // before Adam: its moment buffers follow the parameters' layout
  copy_module(net, best);
  torch::optim::Adam adam(net->parameters(), torch::optim::AdamOptions(o.lr));
  detail::Progressed prog;
  const nlohmann::json identity = {{"spec", kImageModelKind}, {"seed", o.seed},     {"episodes", train_episodes.size()},
                                   {"frames", fit.size()},    {"batch", o.batch},   {"epochs", o.epochs},
                                   {"lr", o.lr},              {"input", g.input},   {"resize", g.resize},
                                   {"crop", g.crop},          {"weights", o.weights}, {"val_frac", o.val_frac}};
  if (o.resume && !o.checkpoint.empty()) detail::load_checkpoint(o.checkpoint, *net, adam, *best, prog, identity);

  std::ofstream log;
  if (!o.metrics_log.empty()) {
    if (prog.epoch > 0) detail::cut_metrics_log(o.metrics_log, prog.epoch);
    log.open(o.metrics_log, prog.epoch > 0 ? std::ios::app : std::ios::trunc);
    if (!log) throw Error(o.metrics_log + ": cannot open the metrics log for writing");
  }
  const auto sizes = batch_sizes(fit.size(), std::size_t(o.batch));
  Progress bar(who, sizes.size() * std::size_t(o.epochs - prog.epoch), " batch");
  if (!o.progress) bar.finish();
  CropSource fit_src(ds, g, "data", fit.size()), val_src(ds, g, "data", val.size());
  const int in = g.input, span = g.resize - g.input;
  const std::size_t per = std::size_t(3) * std::size_t(in) * std::size_t(in);
  std::vector<float> xb;
  std::vector<int64_t> yb;
  const int last = o.stop_after > 0 ? std::min(o.epochs, prog.epoch + o.stop_after) : o.epochs;
  for (int epoch = prog.epoch; epoch < last && (o.patience == 0 || val.empty() || prog.since_best < o.patience);
       ++epoch) {
    const auto t0 = Clock::now();
    std::vector<std::size_t> order(fit.size());
    for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
    Rng rng(derive_seed(o.seed, 0x20000 + uint64_t(epoch)));
    shuffle(order.begin(), order.end(), rng);
    Rng aug(derive_seed(o.seed, 0x30000 + uint64_t(epoch)));
    net->train();
    double loss_sum = 0, augment_secs = 0;
    std::size_t correct = 0, pos = 0;
    std::vector<double> step_rates;  // images/s of each full batch's step (forward, loss, backward, Adam)
    for (const std::size_t B : sizes) {
      throw_if_stop_requested();  // Python's Ctrl-C (src/interrupt.hpp)
      const auto ta = Clock::now();
      xb.resize(B * per);
      yb.resize(B);
      for (std::size_t b = 0; b < B; ++b) {
        const std::size_t i = order[pos + b];
        // The recipe's augmentation: a random input x input window of the
        // resized crop, mirrored half the time.
        const int ox = int(aug.below(uint64_t(span) + 1)), oy = int(aug.below(uint64_t(span) + 1));
        const bool flip = aug.uniform() < 0.5;
        to_input(fit_src.get(i, fit[i].frame), ox, oy, in, flip, kImageNetMean, kImageNetStd, xb.data() + b * per);
        yb[b] = fit[i].label;
      }
      pos += B;
      const auto ts = Clock::now();
      augment_secs += std::chrono::duration<double>(ts - ta).count();
      auto x = torch::from_blob(xb.data(), {int64_t(B), 3, in, in}, torch::kFloat32)
                   .contiguous(at::MemoryFormat::ChannelsLast);
      auto y = torch::from_blob(yb.data(), {int64_t(B)}, torch::kInt64);
      auto logits = net->forward(x);
      auto loss = F::cross_entropy(logits, y);
      adam.zero_grad();
      loss.backward();
      adam.step();
      loss_sum += loss.item<double>() * double(B);
      correct += std::size_t((logits.argmax(1) == y).sum().item<int64_t>());
      if (B == std::size_t(o.batch))
        step_rates.push_back(double(B) / std::chrono::duration<double>(Clock::now() - ts).count());
      bar.advance();
    }
    const double train_secs = std::chrono::duration<double>(Clock::now() - t0).count();
    net->eval();
    const double val_bacc = val.empty() ? -1.0 : balanced_accuracy_on(net, val_src, val, g, K);
    const double secs = std::chrono::duration<double>(Clock::now() - t0).count();
    const double ips = double(fit.size()) / train_secs;
    const double train_loss = loss_sum / double(fit.size()), train_acc = double(correct) / double(fit.size());
    ++prog.epoch;
    if (val.empty() || val_bacc > prog.best) {
      prog.best = val_bacc;
      prog.best_epoch = prog.epoch;
      prog.since_best = 0;
      copy_module(net, best);
    } else {
      ++prog.since_best;
    }
    std::sort(step_rates.begin(), step_rates.end());
    // images_per_s: the epoch's training pass (decode, augmentation, steps);
    // step_images_per_s: the median full batch's step alone (benchmarks).
    const nlohmann::json row = {{"epoch", prog.epoch},
                                {"lr", o.lr},
                                {"loss", train_loss},
                                {"train_acc", train_acc},
                                {"val_bacc", val_bacc},
                                {"images_per_s", ips},
                                {"step_images_per_s", median_of(step_rates)},
                                {"augment_ms_per_image", 1e3 * augment_secs / double(fit.size())},
                                {"train_seconds", train_secs},
                                {"seconds", secs},
                                {"threads", threads}};
    prog.history.push_back(row);
    if (log.is_open()) log << row.dump() << "\n" << std::flush;
    char suffix[160];
    std::snprintf(suffix, sizeof suffix, "epoch %d/%d loss %.3f acc %.3f val %.3f %.1f img/s", prog.epoch, o.epochs,
                  train_loss, train_acc, val_bacc, ips);
    bar.set_suffix(suffix);
    if (!o.checkpoint.empty()) detail::save_checkpoint(o.checkpoint, *net, adam, *best, prog, identity);
  }
  bar.finish();

  ImageModel m;
  m.classes = ds.classes;
  m.input = g.input;
  m.resize = g.resize;
  m.crop = g.crop;
  m.frame_width = ds.frames.width;
  m.frame_height = ds.frames.height;
  m.sensor_x = g.sensor_x;
  m.sensor_y = g.sensor_y;
  m.weights_source = source;
  store(best, m);
  std::vector<double> rates;  // the epochs' throughput: its median, for logs and benchmarks
  for (const auto& row : prog.history) rates.push_back(row.value("images_per_s", 0.0));
  std::sort(rates.begin(), rates.end());
  m.training = {{"epochs_run", prog.epoch},       {"best_epoch", prog.best_epoch}, {"best_val_bacc", prog.best},
                {"seed", o.seed},                 {"threads", threads},            {"batch", o.batch},
                {"lr", o.lr},                     {"optimizer", "Adam"},           {"epochs", o.epochs},
                {"patience", o.patience},         {"train_episodes", fit_eps.size()}, {"val_episodes", val_eps.size()},
                {"train_frames", fit.size()},     {"val_frames", val.size()},      {"source", ds.source},
                {"simulated", ds.is_simulated()}, {"augment", "random crop + horizontal flip"},
                {"images_per_s", median_of(rates)}, {"history", prog.history}};
  return m;
}

// ------------------------------------------------------------------ model file

ModelFile image_model_to_file(const ImageModel& m) {
  ModelFile f;
  f.kind = kImageModelKind;
  f.config = {{"spec", m.spec},
              {"architecture", "torchvision resnet18 (BasicBlock x [2, 2, 2, 2])"},
              {"classes", m.classes},
              {"input", m.input},
              {"resize", m.resize},
              {"crop", m.crop},
              {"frame", {{"width", m.frame_width}, {"height", m.frame_height}}},
              {"sensor", {{"x", m.sensor_x}, {"y", m.sensor_y}}},
              {"normalise", {{"space", "RGB on [0, 1] (frames are BGR)"}, {"mean", m.mean}, {"std", m.std}}},
              {"weights_source", m.weights_source},
              {"trainable_parameters", resnet18_trainable_parameters(int64_t(m.classes.size()))},
              {"training", training_record_for_file(m.training)}};
  for (const auto& [name, shape] : resnet18_tensor_shapes(int64_t(m.classes.size()))) {
    const auto it = m.weights.find(name);
    if (it == m.weights.end()) throw Error("resnet18 model: weight '" + name + "' is missing");
    std::size_t n = 1;
    for (auto d : shape) n *= std::size_t(d);
    if (it->second.size() != n)
      throw Error("resnet18 model: weight '" + name + "' holds " + std::to_string(it->second.size()) +
                  " values, expected " + shape_text(shape));
    f.put_f32(name, it->second.data(), shape);
  }
  return f;
}

ImageModel image_model_from_file(const ModelFile& f) {
  const std::string where = f.path.empty() ? std::string("resnet18 model") : f.path;
  if (f.kind != kImageModelKind) throw Error(where + ": a " + f.kind + " model, expected a resnet18 (image) model");
  ImageModel m;
  try {
    const auto& c = f.config;
    m.spec = c.value("spec", std::string(kImageModelKind));
    m.classes = c.at("classes").get<std::vector<std::string>>();
    m.input = c.at("input").get<int>();
    m.resize = c.at("resize").get<int>();
    m.crop = c.at("crop").get<int>();
    m.frame_width = c.at("frame").at("width").get<int>();
    m.frame_height = c.at("frame").at("height").get<int>();
    m.sensor_x = c.at("sensor").at("x").get<double>();
    m.sensor_y = c.at("sensor").at("y").get<double>();
    m.mean = c.at("normalise").at("mean").get<std::array<float, 3>>();
    m.std = c.at("normalise").at("std").get<std::array<float, 3>>();
    m.weights_source = c.value("weights_source", std::string());
    m.training = c.value("training", nlohmann::json::object());
  } catch (const nlohmann::json::exception& e) {
    const std::string w = e.what();
    throw Error(where + ": resnet18 config is incomplete (" + w.substr(w.find("] ") == std::string::npos ? 0 : w.find("] ") + 2) + ")");
  }
  if (m.classes.size() < 2 || m.classes.size() > kMaxClasses)
    throw Error(where + ": " + std::to_string(m.classes.size()) + " classes, expected 2.." + std::to_string(kMaxClasses));
  if (m.input < 16 || m.input > 2048 || m.resize < m.input || m.resize > 4096 || m.crop < 1 || m.frame_width < 1 ||
      m.frame_height < 1 || m.frame_width > 16384 || m.frame_height > 16384 ||
      m.crop > 4 * std::max(m.frame_width, m.frame_height) || !(m.sensor_x >= 0 && m.sensor_x <= m.frame_width) ||
      !(m.sensor_y >= 0 && m.sensor_y <= m.frame_height))
    throw Error(where + ": resnet18 sizes out of range (input " + std::to_string(m.input) + ", resize " +
                std::to_string(m.resize) + ", crop " + std::to_string(m.crop) + ", frame " +
                std::to_string(m.frame_width) + " x " + std::to_string(m.frame_height) + ")");
  for (int c = 0; c < 3; ++c)
    if (!std::isfinite(m.mean[std::size_t(c)]) || !(m.std[std::size_t(c)] > 0))
      throw Error(where + ": resnet18 normalisation mean/std out of range");
  for (const auto& [name, shape] : resnet18_tensor_shapes(int64_t(m.classes.size()))) {
    auto w = f.get_f32(name, shape);  // names the file and both shapes on a mismatch
    for (float v : w)
      if (!std::isfinite(v)) throw Error(where + ": weight tensor '" + name + "' holds NaN or inf; the file is damaged");
    m.weights[name] = std::move(w);
  }
  return m;
}

void save_image_model(const ImageModel& m, const std::string& path) { write_model_file(image_model_to_file(m), path); }

ImageModel load_image_model(const std::string& path) {
  return image_model_from_file(read_model_file(path, kImageModelKind));
}

bool is_image_model_file(const std::string& path) {
  std::ifstream f(path, std::ios::binary);
  uint64_t hl = 0;
  if (!f.read(reinterpret_cast<char*>(&hl), 8) || hl == 0 || hl > (uint64_t(100) << 20)) return false;
  std::string h(std::size_t(hl), '\0');
  if (!f.read(h.data(), std::streamsize(hl))) return false;
  const auto j = nlohmann::json::parse(h, nullptr, false);
  if (j.is_discarded() || !j.is_object() || !j.contains("__metadata__")) return false;
  const auto& meta = j["__metadata__"];
  return meta.is_object() && meta.value("format", "") == kModelFormat && meta.value("kind", "") == kImageModelKind;
}

void check_image_model_matches(const ImageModel& m, const Dataset& ds, const std::string& model_path,
                               const std::string& data_path) {
  require_frames(ds, data_path);
  check_class_names(m.classes, ds, model_path, data_path);
  if (m.frame_width != ds.frames.width || m.frame_height != ds.frames.height)
    throw Error(model_path + ": trained on " + std::to_string(m.frame_width) + " x " + std::to_string(m.frame_height) +
                " frames, " + data_path + " has " + std::to_string(ds.frames.width) + " x " +
                std::to_string(ds.frames.height));
}

// ------------------------------------------------------------------ prediction

// The network batch norms folded, weights prepacked (models/resnet18.hpp, FoldedResNet18).
static FoldedResNet18 folded_net(const ImageModel& m) {
  ResNet18 net{int64_t(m.classes.size())};
  restore(m, net);
  net->eval();
  return FoldedResNet18(net);
}

struct ImagePredictor::Impl {
  ImageModel model;
  FoldedResNet18 net;
  mutable std::vector<float> x;  // [n, 3, input, input] scratch
  explicit Impl(const ImageModel& m) : model(m), net(folded_net(m)) {}
  void prepare_into(const Image& frame, std::size_t index, double sx, double sy, float* out) const {
    const std::string at = "frame " + std::to_string(index);
    if (frame.width != model.frame_width || frame.height != model.frame_height)
      throw Error(at + " is " + std::to_string(frame.width) + " x " + std::to_string(frame.height) +
                  ", the model takes " + std::to_string(model.frame_width) + " x " + std::to_string(model.frame_height) +
                  " frames (the size it was trained on)");
    const std::size_t want = std::size_t(frame.width) * std::size_t(frame.height) * 3;
    if (frame.bgr.size() != want)
      throw Error(at + " holds " + std::to_string(frame.bgr.size()) + " bytes, a " + std::to_string(frame.width) +
                  " x " + std::to_string(frame.height) + " BGR frame (3 channels, 8 bits) has " + std::to_string(want));
    if (!std::isfinite(sx) || !std::isfinite(sy)) throw Error(at + ": the sensor position is not finite");
    const Image r = crop_resize(frame, sx, sy, model.crop, model.resize);
    const int off = (model.resize - model.input) / 2;
    to_input(r, off, off, model.input, false, model.mean, model.std, out);
  }
  torch::Tensor run(const Image* frames, std::size_t n, double sx, double sy) const {
    const int in = model.input;
    const std::size_t per = std::size_t(3) * std::size_t(in) * std::size_t(in);
    x.resize(n * per);
    for (std::size_t i = 0; i < n; ++i) prepare_into(frames[i], i, sx, sy, x.data() + i * per);
    c10::InferenceMode guard;
    return net.forward(torch::from_blob(x.data(), {int64_t(n), 3, in, in})).contiguous();
  }
};

ImagePredictor::ImagePredictor(const ImageModel& m, int threads) : impl_(std::make_unique<Impl>(m)) {
  if (threads > 0) set_torch_threads(threads);
}
ImagePredictor::~ImagePredictor() = default;
std::size_t ImagePredictor::num_classes() const { return impl_->model.classes.size(); }
const ImageModel& ImagePredictor::model() const { return impl_->model; }

void ImagePredictor::logits(const Image* frames, std::size_t n, double sx, double sy, float* out) const {
  if (n == 0) return;
  const auto l = impl_->run(frames, n, sx, sy);
  std::copy_n(l.data_ptr<float>(), l.numel(), out);
}

void ImagePredictor::predict_proba(const Image* frames, std::size_t n, double sx, double sy, float* proba) const {
  if (n == 0) return;
  const auto p = torch::softmax(impl_->run(frames, n, sx, sy), 1).contiguous();
  std::copy_n(p.data_ptr<float>(), p.numel(), proba);
}

void ImagePredictor::forward(const float* x, std::size_t n, float* out) const {
  if (n == 0) return;
  const int in = impl_->model.input;
  c10::InferenceMode guard;
  const auto l = impl_->net.forward(torch::from_blob(const_cast<float*>(x), {int64_t(n), 3, in, in})).contiguous();
  std::copy_n(l.data_ptr<float>(), l.numel(), out);
}

std::vector<float> ImagePredictor::prepare(const Image& frame, double sx, double sy) const {
  std::vector<float> v(std::size_t(3) * std::size_t(impl_->model.input) * std::size_t(impl_->model.input));
  impl_->prepare_into(frame, 0, sx, sy, v.data());
  return v;
}

Evaluation evaluate_image(const ImageModel& m, const Dataset& ds, const std::vector<std::size_t>& episodes,
                          EpisodeRule rule, const std::string& where, int threads) {
  check_image_model_matches(m, ds, "model", where);
  check_frames(ds, where);
  const std::size_t K = ds.num_classes();
  ImagePredictor pred(m, threads);
  // The data's sensor position (its camera), the model's crop side.
  const ImageGeometry g = image_geometry(ds.frames, m.input);
  Evaluation ev = start_evaluation(K, rule);
  std::size_t longest = 1;
  for (std::size_t e : episodes) longest = std::max(longest, ds.frames.episode_frames(e));
  Vote vote(longest, K);
  std::vector<Image> batch;
  std::vector<float> proba;
  for (std::size_t e : episodes) {
    const auto samples = labelled_frames(ds, {e});
    if (samples.empty()) continue;
    vote.reset();
    for (std::size_t b = 0; b < samples.size(); b += kEvalBatch) {
      const std::size_t n = std::min(kEvalBatch, samples.size() - b);
      batch.clear();
      for (std::size_t i = 0; i < n; ++i) batch.push_back(dataset_frame(ds, samples[b + i].frame, where));
      proba.resize(n * K);
      pred.predict_proba(batch.data(), n, g.sensor_x, g.sensor_y, proba.data());
      for (std::size_t i = 0; i < n; ++i) {
        const float* p = proba.data() + i * K;
        const int arg = int(std::max_element(p, p + K) - p);  // first max: ties to the smallest class
        ev.reading.add(int(samples[b + i].label), arg);
        vote.add(arg, p);
      }
    }
    close_episode(ev, e, ds.labels[e], vote);
  }
  return ev;
}

}  // namespace plies
