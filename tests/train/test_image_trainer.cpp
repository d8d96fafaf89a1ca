// The image baseline's trainer (train/image_trainer.hpp) on small synthetic
// camera frames: deterministic, resumable, learns a visible cue, scores
// frames and episodes, saves the native file, exports TorchScript that gives
// plies' logits in Python, and refuses bad frames and files clearly.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>

#include "datasets/frames.hpp"
#include "infer/engine.hpp"
#include "infer/model_file.hpp"
#include "src/error.hpp"
#include "src/hdf5_store.hpp"
#include "src/rng.hpp"
#include "tests/cli/cli_test_util.hpp"
#include "tests/test_util.hpp"
#include "train/fold.hpp"
#include "train/image_trainer.hpp"
#include "train/torchscript_export.hpp"

namespace fs = std::filesystem;
using namespace plies;
using plies::test::error_of;

namespace {

fs::path tmp(const std::string& name) { return test::temp_file("plies_image", name); }

// A frame of side W: grey noise, and a coloured bar standing on the bottom
// edge whose height tells the class (learnable), at a random column.
Image bar_frame(int W, int k, Rng& rng) {
  Image im;
  im.width = im.height = W;
  im.bgr.resize(std::size_t(W) * std::size_t(W) * 3);
  const int base = 60 + int(rng.below(40));
  for (auto& v : im.bgr) v = uint8_t(base + int(rng.below(30)));
  const int h = W / 8 + k * W / 5, w = W / 4, x0 = int(rng.below(uint64_t(W - w)));
  for (int y = W - h; y < W; ++y)
    for (int x = x0; x < x0 + w; ++x) {
      uint8_t* p = im.bgr.data() + (std::size_t(y) * std::size_t(W) + std::size_t(x)) * 3;
      p[0] = 40, p[1] = 60, p[2] = 220;  // red (BGR)
    }
  return im;
}

// K classes x `per_class` episodes of 12 readings (the first 2 unlabelled,
// as a grasp's approach), a frame every 2 readings: frame 0 of each episode
// is on an unlabelled reading and must be skipped. 5 labelled frames per episode.
Dataset frames_dataset(int per_class, uint64_t seed, int W = 32, int K = 4) {
  Dataset ds;
  for (int k = 0; k < K; ++k) ds.classes.push_back(std::to_string(k) + " layers");
  ds.channels = {"x", "y", "z"};
  ds.rate_hz = 400;
  ds.source = "simulated: test frames";
  Frames& fr = ds.frames;
  fr.width = fr.height = W;
  fr.fps = 50;
  fr.sensor_x = fr.sensor_y = W / 2.0;
  fr.crop = W;
  fr.byte_offsets = {0};
  fr.episode_offsets = {0};
  Rng rng(seed);
  for (int e = 0; e < K * per_class; ++e) {
    const int k = e % K;
    std::vector<float> rows(12 * 3);
    for (auto& v : rows) v = float(rng.normal(0, 1));
    std::vector<int32_t> rl(12, k);
    rl[0] = rl[1] = kUnlabelled;
    const int64_t first = ds.num_readings();
    ds.add_episode(rows.data(), 12, k, nullptr, rl.data());
    for (int r = 0; r < 12; r += 2) {
      const auto bytes = encode_frame(bar_frame(W, k, rng), 0);  // PNG: lossless
      fr.encoded.insert(fr.encoded.end(), bytes.begin(), bytes.end());
      fr.byte_offsets.push_back(int64_t(fr.encoded.size()));
      fr.reading.push_back(first + r);
      fr.timestamps.push_back(r / 400.0);
    }
    fr.episode_offsets.push_back(int64_t(fr.reading.size()));
  }
  return ds;
}

const Dataset& data() {
  static const Dataset ds = frames_dataset(4, 11);
  return ds;
}

std::vector<std::size_t> all_episodes(const Dataset& ds) {
  std::vector<std::size_t> v(ds.num_episodes());
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = i;
  return v;
}

ImageTrainOptions tiny() {
  ImageTrainOptions o;
  o.epochs = 1;
  o.batch = 16;
  o.threads = 1;
  o.seed = 5;
  o.progress = false;
  return o;
}


}  // namespace

TEST(ImageTrainer, RecipeGeometryScalesWithTheFrames) {
  Frames fr;
  fr.width = 640, fr.height = 480, fr.crop = 360, fr.sensor_x = 320, fr.sensor_y = 300;
  auto g = image_geometry(fr, 0);
  EXPECT_EQ(g.crop, 360);
  EXPECT_EQ(g.input, 224);
  EXPECT_EQ(g.resize, 256);  // torchvision's Resize(256) + crop 224
  EXPECT_EQ(g.sensor_y, 300);
  fr.width = 160, fr.height = 120, fr.crop = 90;
  g = image_geometry(fr, 0);
  EXPECT_EQ(g.input, 56);
  EXPECT_EQ(g.resize, 64);
  EXPECT_EQ(image_geometry(fr, 112).input, 112);
  fr.crop = 0;  // the whole frame: its centred square
  g = image_geometry(fr, 0);
  EXPECT_EQ(g.crop, 120);
  EXPECT_EQ(g.sensor_x, 80);
  // SPECs.
  EXPECT_EQ(image_options_from_spec(ModelSpec::parse("resnet18:input=56,epochs=6")).input, 56);
  EXPECT_EQ(image_options_from_spec(ModelSpec::parse("resnet18")).epochs, 30);
  EXPECT_THROW(image_options_from_spec(ModelSpec::parse("resnet18:input=8")), UsageError);
  EXPECT_THROW(image_options_from_spec(ModelSpec::parse("resnet18:depth=34")), UsageError);
  EXPECT_THROW(image_options_from_spec(ModelSpec::parse("resnet18:batch=1")), UsageError);
  EXPECT_NO_THROW(check_model_spec("resnet18:input=56"));
  EXPECT_TRUE(is_image_spec("resnet18:input=56"));
  EXPECT_FALSE(is_deep_spec("resnet18"));
}

TEST(ImageTrainer, SameSeedSameWeights) {
  const auto a = train_image_model(data(), all_episodes(data()), tiny());
  const auto b = train_image_model(data(), all_episodes(data()), tiny());
  for (const auto& [name, w] : a.weights) EXPECT_EQ(w, b.weights.at(name)) << name;
  auto o = tiny();
  o.seed = 6;
  const auto c = train_image_model(data(), all_episodes(data()), o);
  EXPECT_NE(a.weights.at("fc.weight"), c.weights.at("fc.weight"));
  // What it was trained on, and how.
  EXPECT_EQ(a.input, 20);  // round(32 * 224 / 360)
  EXPECT_EQ(a.resize, 23);
  EXPECT_EQ(a.weights_source, "from scratch");
  EXPECT_EQ(a.training["train_frames"].get<int>() + a.training["val_frames"].get<int>(), 16 * 5);  // frame 0 skipped
  EXPECT_EQ(a.training["val_episodes"], 4);  // 1 of each class's 4 (val_frac 0.15)
}

TEST(ImageTrainer, LearnsTheBars) {
  auto o = tiny();
  o.epochs = 3;
  o.batch = 8;  // 30 steps from scratch on 80 frames
  o.val_frac = 0;
  const Dataset train = frames_dataset(4, 21);
  const auto m = train_image_model(train, all_episodes(train), o);
  const Dataset test = frames_dataset(3, 99);
  const Evaluation ev = evaluate_image(m, test, all_episodes(test));
  std::printf("[ image ] frame-level balanced accuracy %.3f, episode-level %.3f\n", ev.reading.balanced_accuracy(),
              ev.episode.balanced_accuracy());
  EXPECT_GT(ev.reading.balanced_accuracy(), 0.7);  // chance: 0.25
}

TEST(ImageTrainer, EvaluationScoresLabelledFramesAndEpisodes) {
  auto o = tiny();
  const auto m = train_image_model(data(), {0, 1, 2, 3, 4, 5, 6, 7}, o);
  Dataset ds = data();
  // Episode 15 loses its labels: not scored, its frames skipped.
  for (int64_t i = ds.episode_offsets[15]; i < ds.episode_offsets[16]; ++i) ds.reading_labels[std::size_t(i)] = kUnlabelled;
  const std::vector<std::size_t> test = {8, 9, 10, 11, 12, 13, 14, 15};
  const Evaluation ev = evaluate_image(m, ds, test);
  EXPECT_EQ(ev.reading.total(), 7 * 5);
  EXPECT_EQ(ev.episode.total(), 7);
  ASSERT_EQ(ev.episodes.size(), 7u);
  for (std::size_t i = 0; i < 7; ++i) {
    EXPECT_EQ(ev.episodes[i].episode, test[i]);
    EXPECT_EQ(ev.episodes[i].readings, 5u);  // labelled frames voted over
    EXPECT_EQ(ev.episodes[i].label, ds.labels[test[i]]);
  }
  EXPECT_EQ(labelled_frame_counts(ds)[15], 0u);
  EXPECT_EQ(labelled_frame_counts(ds)[3], 5u);
  // The fold runner takes resnet18 like any model.
  Split s{{0, 1, 2, 3, 4, 5, 6, 7}, {8, 9, 10, 11}};
  DeepTrainOptions deep;
  deep.progress = false;
  ImageTrainOptions io = tiny();
  const FoldResult r = run_fold(data(), "resnet18", s, 5, 1, deep, kDefaultEpisodeRule, &io);
  EXPECT_EQ(r.eval.reading.total(), 4 * 5);
  EXPECT_EQ(r.epochs_run, 1);
}

TEST(ImageTrainer, ResumeAfterStopGivesTheSameModel) {
  const auto ckpt = tmp("resume.ckpt").string(), log = tmp("resume.jsonl").string();
  fs::remove(ckpt);
  auto o = tiny();
  o.epochs = 2;
  const auto straight = train_image_model(data(), all_episodes(data()), o);
  o.checkpoint = ckpt;
  o.resume = true;
  o.metrics_log = log;
  o.stop_after = 1;  // "killed" after one epoch
  train_image_model(data(), all_episodes(data()), o);
  ASSERT_TRUE(fs::exists(ckpt));
  o.stop_after = 0;
  const auto resumed = train_image_model(data(), all_episodes(data()), o);
  for (const auto& [name, w] : straight.weights) EXPECT_EQ(w, resumed.weights.at(name)) << name;
  EXPECT_EQ(resumed.training["epochs_run"], 2);
  std::ifstream in(log);
  int rows = 0;
  for (std::string line; std::getline(in, line);) {
    const auto j = nlohmann::json::parse(line);
    EXPECT_EQ(j["epoch"], ++rows);
    EXPECT_GT(j["images_per_s"].get<double>(), 0);
  }
  EXPECT_EQ(rows, 2);
  o.batch = 8;  // another run's checkpoint is refused, naming what differs
  EXPECT_NE(error_of([&] { train_image_model(data(), all_episodes(data()), o); }).find("batch 16 in the checkpoint, 8 now"),
            std::string::npos);
  fs::remove(ckpt);
}

TEST(ImageTrainer, NativeFileRoundTripAndTheTactileEngineRefusesIt) {
  const auto m = train_image_model(data(), all_episodes(data()), tiny());
  const auto path = tmp("resnet18.plies").string();
  save_image_model(m, path);
  EXPECT_TRUE(is_image_model_file(path));
  const auto back = load_image_model(path);
  EXPECT_EQ(back.classes, m.classes);
  EXPECT_EQ(back.input, m.input);
  EXPECT_EQ(back.crop, 32);
  EXPECT_EQ(back.weights_source, "from scratch");
  for (const auto& [name, w] : m.weights) EXPECT_EQ(w, back.weights.at(name)) << name;
  const ModelFile f = read_model_file(path);
  EXPECT_EQ(f.kind, "resnet18");
  EXPECT_EQ(f.config["trainable_parameters"], 11178564);
  EXPECT_EQ(f.config["normalise"]["space"], "RGB on [0, 1] (frames are BGR)");
  // The tactile engine: a clear refusal naming the file.
  const std::string e = error_of([&] { Engine::open(path); });
  EXPECT_EQ(e.rfind(path + ": a resnet18 (image) model: the tactile engine streams readings; use ", 0), 0u) << e;
  // A config out of range, and a weight of another shape.
  ModelFile bad = f;
  bad.config["input"] = 4;
  EXPECT_NE(error_of([&] { image_model_from_file(bad); }).find("resnet18 sizes out of range (input 4"),
            std::string::npos);
  bad = f;
  const auto w = bad.get_f32("fc.bias");
  bad.put_f32("fc.bias", w.data(), {2});
  bad.path = "x.plies";
  EXPECT_EQ(error_of([&] { image_model_from_file(bad); }), "x.plies: tensor 'fc.bias' has shape [2], expected [4]");
  EXPECT_FALSE(is_image_model_file("/no/such/file"));
  fs::remove(path);  // 45 MB
}

// Must show: the TorchScript export of a plies-trained ResNet-18 gives plies'
// logits in Python within 1e-4 (forward on prepared input, preprocess on
// uint8 crops, and torchvision's resnet18 loaded from its state dict).
TEST(ImageTrainer, TorchScriptExportGivesPliesLogitsInPython) {
  if (std::system("/usr/bin/python3 -c 'import torchvision' >/dev/null 2>&1") != 0)
    GTEST_SKIP() << "python3-torchvision not installed";
  const auto m = train_image_model(data(), all_episodes(data()), tiny());
  const auto pt = tmp("resnet18.pt").string();
  export_torchscript(m, pt);
  ImagePredictor pred(m, 1);
  const std::size_t n = 4, K = 4, S = std::size_t(m.input);
  std::vector<float> x, want(n * K);
  std::vector<uint8_t> crops;
  std::vector<Image> frames;
  for (std::size_t i = 0; i < n; ++i) frames.push_back(dataset_frame(data(), 5 * i + 1, "test"));
  for (const auto& fr : frames) {
    const auto v = pred.prepare(fr, 16, 16);
    x.insert(x.end(), v.begin(), v.end());
    const Image r = crop_resize(fr, 16, 16, m.crop, m.resize);
    const int off = (m.resize - m.input) / 2;
    for (std::size_t y = 0; y < S; ++y)
      for (std::size_t c = 0; c < S * 3; ++c) crops.push_back(r.bgr[((y + off) * std::size_t(m.resize) + off) * 3 + c]);
  }
  pred.logits(frames.data(), n, 16, 16, want.data());
  std::vector<float> fwd(n * K);
  pred.forward(x.data(), n, fwd.data());
  EXPECT_LT(test::max_abs_diff(fwd.data(), want.data(), n * K), 1e-6f);
  const auto in = tmp("in.f32"), cr = tmp("crops.u8"), out = tmp("out.f32");
  std::ofstream(in, std::ios::binary).write(reinterpret_cast<const char*>(x.data()), std::streamsize(x.size() * 4));
  std::ofstream(cr, std::ios::binary).write(reinterpret_cast<const char*>(crops.data()), std::streamsize(crops.size()));
  const auto r = test::run("/usr/bin/python3 " + std::string(PLIES_SOURCE_DIR) + "/tests/train/resnet_export_ref.py " +
                           pt + " " + in.string() + " " + cr.string() + " " + std::to_string(n) + " " + out.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::vector<float> py(3 * n * K);
  std::ifstream(out, std::ios::binary).read(reinterpret_cast<char*>(py.data()), std::streamsize(py.size() * 4));
  const char* what[] = {"forward(x)", "forward(preprocess(crops))", "torchvision resnet18 from torchvision_state_dict()"};
  for (int k = 0; k < 3; ++k) {
    const float d = test::max_abs_diff(py.data() + std::size_t(k) * n * K, want.data(), n * K);
    EXPECT_LT(d, 1e-4f) << what[k];
    std::printf("[ export ] %s in Python: max |diff| from plies' logits = %.3g\n", what[k], double(d));
  }
  fs::remove(pt);  // 45 MB
}

// Must show (bad input): frames of the wrong size or channel count, data
// without frames, an undecodable frame: plies::Error naming what and where.
TEST(ImageTrainer, BadFramesAreRefusedClearly) {
  const auto m = train_image_model(data(), {0, 1, 2, 3, 4, 5, 6, 7}, tiny());
  ImagePredictor pred(m, 1);
  float p[4];
  Image small;
  small.width = small.height = 16;
  small.bgr.assign(16 * 16 * 3, 0);
  EXPECT_EQ(error_of([&] { pred.predict_proba(&small, 1, 8, 8, p); }),
            "frame 0 is 16 x 16, the model takes 32 x 32 frames (the size it was trained on)");
  Image grey;
  grey.width = grey.height = 32;
  grey.bgr.assign(32 * 32, 0);  // one channel
  EXPECT_EQ(error_of([&] { pred.predict_proba(&grey, 1, 16, 16, p); }),
            "frame 0 holds 1024 bytes, a 32 x 32 BGR frame (3 channels, 8 bits) has 3072");
  Dataset no_frames = data();
  no_frames.frames = Frames{};
  EXPECT_EQ(error_of([&] { train_image_model(no_frames, {0, 1, 2, 3}, tiny()); }),
            "data: no camera frames (plies simulate --camera, or import --frames)");
  EXPECT_EQ(error_of([&] { evaluate_image(m, no_frames, {0}, kDefaultEpisodeRule, "x.h5"); }),
            "x.h5: no camera frames (plies simulate --camera, or import --frames)");
  Dataset broken = data();
  // Frame 7: episode 1's first labelled frame (frame 6 is on its unlabelled approach, never decoded).
  std::fill(broken.frames.encoded.begin() + broken.frames.byte_offsets[7],
            broken.frames.encoded.begin() + broken.frames.byte_offsets[8], uint8_t(7));
  EXPECT_EQ(error_of([&] { evaluate_image(m, broken, {1}, kDefaultEpisodeRule, "x.h5"); }).rfind("x.h5: frame 7: ", 0),
            0u);
  Dataset other = frames_dataset(1, 3, 48);
  EXPECT_EQ(error_of([&] { evaluate_image(m, other, {0}, kDefaultEpisodeRule, "y.h5"); }),
            "model: trained on 32 x 32 frames, y.h5 has 48 x 48");
  // One class (or more than the engine's 32) is refused before training, naming the file.
  Dataset one = frames_dataset(2, 3, 32, 1);
  one.file = "one.h5";
  EXPECT_EQ(error_of([&] { train_image_model(one, {0, 1}, tiny()); }),
            "one.h5: every labelled reading is of class '0 layers'; a classifier needs labelled readings of at least 2 "
            "classes");
  auto o = tiny();
  o.batch = 1;
  EXPECT_EQ(error_of([&] { train_image_model(data(), {0}, o); }),
            "--batch must be at least 2 (batch norm needs two images), not 1");
  o = tiny();
  o.weights = "/no/such/resnet18.pt";
  EXPECT_EQ(error_of([&] { train_image_model(data(), all_episodes(data()), o); })
                .rfind("/no/such/resnet18.pt: cannot open the weights file", 0),
            0u);
}

// The CLI takes resnet18 like any model: train (frames held out, the weights'
// provenance said), evaluate, predict, export, and the usage errors. Named
// SimCli so that the sanitizer builds without the CLI skip it
// (scripts/sanitize.sh).
TEST(SimCli, ImageModelTrainEvaluatePredictExport) {
  const auto dir = test::fresh_dir("image_cli");
  const std::string data = (dir / "cam.h5").string(), model = (dir / "r.plies").string();
  write_dataset(frames_dataset(4, 17), data);
  const std::string P = test::plies_bin();
  auto r = test::run(P + " train --model resnet18 " + data + " --train-frac 0.75 --epochs 1 --batch 16 --threads 1 -o " +
                     model);
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("trained resnet18 (20 x 20 input) on 12 episodes"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("weights from scratch  [SIMULATED DATA]"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("held out 4 episodes: balanced accuracy"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("(frames, 20)"), std::string::npos) << r.output;
  r = test::run(P + " evaluate " + model + " " + data + " --json " + (dir / "ev.json").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("(frames, 80)"), std::string::npos) << r.output;
  EXPECT_NE(r.output.find("weights: from scratch"), std::string::npos) << r.output;
  const auto ev = nlohmann::json::parse(std::ifstream(dir / "ev.json"));
  EXPECT_EQ(ev["sample"], "frame");
  EXPECT_EQ(ev["episodes"].size(), 16u);
  r = test::run(P + " predict " + model + " " + data + " -o " + (dir / "f.csv").string() + " --episodes " +
                (dir / "e.csv").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  std::ifstream csv(dir / "f.csv");
  std::string header;
  std::getline(csv, header);
  EXPECT_EQ(header, "episode,frame,reading,time,predicted,p_0 layers,p_1 layers,p_2 layers,p_3 layers");
  int rows = 0;
  for (std::string line; std::getline(csv, line);) ++rows;
  EXPECT_EQ(rows, 16 * 6);  // every frame, the unlabelled reading's too
  r = test::run(P + " export " + model + " --format torchscript -o " + (dir / "r.pt").string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_TRUE(fs::exists(dir / "r.pt"));
  // Usage and data errors: one line each.
  Dataset no_frames = frames_dataset(4, 17);
  no_frames.frames = Frames{};
  write_dataset(no_frames, (dir / "nocam.h5").string());
  r = test::run(P + " train --model resnet18 " + (dir / "nocam.h5").string() + " -o " + (dir / "x.plies").string());
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(r.output, "plies: error: " + (dir / "nocam.h5").string() +
                          ": no camera frames (plies simulate --camera, or import --frames)\n");
  r = test::run(P + " train --model resnet18 " + data + " --aug-noise 0.1 -o " + (dir / "x.plies").string());
  EXPECT_EQ(r.exit_code, 2);
  EXPECT_EQ(r.output, "plies: --aug-noise does not apply to resnet18 (an image model; docs/image-baseline.md)\n");
  fs::remove_all(dir);  // two 45 MB model files
}
