// Engine vs LibTorch on the same weights, every architecture: the engine's
// per-step logits, streamed one reading at a time over whole episodes from
// grasp onset, equal DeepSequencePredictor::logits (the trained LibTorch
// module) and the TorchScript export's step() and forward() within 1e-4.
// The only LibTorch translation unit of tests/infer.
#include <gtest/gtest.h>
#include <torch/script.h>
#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <filesystem>

#include "infer/engine.hpp"
#include "models/deep_spec.hpp"
#include "tests/infer/engine_test_util.hpp"
#include "tests/test_util.hpp"
#include "train/deep_trainer.hpp"
#include "train/torchscript_export.hpp"

namespace fs = std::filesystem;
using namespace plies;

namespace {

constexpr float kTol = 1e-4f;

fs::path tmp(const std::string& name) { return test::temp_file("plies_engine_parity", name); }

const Dataset& data() {
  static const Dataset ds = test::engine_synthetic(4, 90, 3);
  return ds;
}

using test::max_abs_diff;

// Engine logits over T readings from reset: [T, K].
std::vector<float> engine_logits(Engine& eng, const float* raw, std::size_t T) {
  const std::size_t C = eng.channels(), K = eng.classes();
  std::vector<float> out(T * K);
  eng.reset();
  Prediction p;
  for (std::size_t t = 0; t < T; ++t) {
    EXPECT_TRUE(eng.push(raw + t * C, C, p));
    std::copy_n(eng.logits(), K, out.data() + t * K);
  }
  return out;
}

// TorchScript step() over T readings from init_state(): [T, K]; forward(): [T, K].
void torchscript_logits(const std::string& pt, const float* raw, std::size_t T, std::size_t C, std::size_t K,
                        std::vector<float>& stepped, std::vector<float>& fwd) {
  auto mod = torch::jit::load(pt);
  torch::NoGradGuard ng;
  auto x = torch::from_blob(const_cast<float*>(raw), {int64_t(T), int64_t(C)}).clone();
  const auto f = mod.forward({x}).toTensor().contiguous();
  fwd.assign(f.data_ptr<float>(), f.data_ptr<float>() + T * K);
  auto state = mod.get_method("init_state")({});
  stepped.resize(T * K);
  for (std::size_t t = 0; t < T; ++t) {
    auto out = mod.get_method("step")({x[int64_t(t)], state}).toTuple();
    const auto y = out->elements()[0].toTensor().contiguous();
    std::copy_n(y.data_ptr<float>(), K, stepped.data() + t * K);
    state = out->elements()[1];
  }
}

void check_parity(const DeepModel& m, const std::string& label) {
  const std::size_t C = std::size_t(m.arch.channels), K = std::size_t(m.arch.classes);
  const auto pt = tmp(label + ".pt").string();
  export_torchscript(m, pt);
  const auto native = tmp(label + ".plies").string();
  save_deep_model(m, native);
  Engine eng = Engine::open(native);  // through the native file, as deployed
  DeepSequencePredictor ref(m);
  for (std::size_t e : {std::size_t(0), std::size_t(4), std::size_t(11)}) {
    // A whole episode from grasp onset (first labelled reading).
    const std::size_t first = std::size_t(data().episode_offsets[e]) + 5;
    const std::size_t T = data().episode_length(e) - 5;
    const float* raw = data().reading(first);
    const auto got = engine_logits(eng, raw, T);
    std::vector<float> want(T * K), stepped, fwd;
    ref.logits(raw, T, want.data());
    torchscript_logits(pt, raw, T, C, K, stepped, fwd);
    std::printf("  %-22s episode %2zu, %3zu steps: max |engine - LibTorch| %.2e, |engine - TorchScript step| %.2e\n",
                label.c_str(), e, T, double(max_abs_diff(got.data(), want.data(), T * K)),
                double(max_abs_diff(got.data(), stepped.data(), T * K)));
    EXPECT_LT(max_abs_diff(got.data(), want.data(), T * K), kTol) << label << " episode " << e << ": vs LibTorch module";
    EXPECT_LT(max_abs_diff(got.data(), stepped.data(), T * K), kTol) << label << " episode " << e << ": vs TorchScript step";
    if (m.arch.causal()) {
      EXPECT_LT(max_abs_diff(got.data(), fwd.data(), T * K), kTol) << label << " episode " << e << ": vs TorchScript forward";
    }
  }
  // predict_window gives softmax of the same logits.
  const std::size_t T = 30;
  std::vector<float> proba(T * K), want(T * K);
  eng.predict_window(data().reading(5), T, proba.data());
  ref.predict(data().reading(5), T, want.data());
  EXPECT_LT(max_abs_diff(proba.data(), want.data(), T * K), kTol) << label << ": predict_window";
}

DeepTrainOptions tiny_options() {
  DeepTrainOptions o;
  o.epochs = 2;
  o.batch = 8;
  o.window = 24;
  o.stride = 12;
  o.threads = 1;
  o.seed = 7;
  o.progress = false;
  o.val_frac = 0;
  return o;
}

std::string test_name(const std::string& spec) {
  std::string n = spec.substr(0, spec.find(':'));
  for (auto& c : n)
    if (c == '-') c = '_';
  return n;
}

}  // namespace

// Trained models (the trainer's own weights), every architecture.
class EngineParityTrained : public ::testing::TestWithParam<const char*> {};

TEST_P(EngineParityTrained, MatchesLibTorchAndTorchScript) {
  const auto spec = ModelSpec::parse(GetParam());
  const auto arch = deep_arch_from_spec(spec, int(data().num_channels()), int(data().num_classes()));
  std::vector<std::size_t> eps(data().num_episodes());
  for (std::size_t i = 0; i < eps.size(); ++i) eps[i] = i;
  const auto m = train_deep(data(), eps, arch, tiny_options(), spec.str());
  check_parity(m, "trained_" + test_name(GetParam()));
}

INSTANTIATE_TEST_SUITE_P(Architectures, EngineParityTrained,
                         ::testing::Values("mlp:hidden=8,layers=2", "cnn:conv=2,hidden=8,kernel=3",
                                           "lstm:hidden=8,rnn=2", "bilstm:hidden=8,rnn=2,window=16",
                                           "gru:hidden=8,rnn=2", "cnn-lstm:conv=2,hidden=8,rnn=2,kernel=4",
                                           "cnn-gru:conv=3,hidden=8,rnn=1,kernel=1"),
                         [](const auto& info) { return test_name(info.param); });

// Random weights at sizes that exercise the packed kernels' padding and
// panels (hidden not a multiple of 16, several panels, long kernels).
class EngineParityRandom : public ::testing::TestWithParam<DeepKind> {};

TEST_P(EngineParityRandom, MatchesLibTorchAndTorchScript) {
  const auto arch = test::make_arch(GetParam(), int(data().num_channels()), 3, /*hidden=*/37, /*layers=*/2,
                                    /*conv=*/3, /*kernel=*/5, /*window=*/20);
  const auto m = test::random_deep_model(arch, 11);
  check_parity(m, "random_" + test_name(arch.name()));
}

INSTANTIATE_TEST_SUITE_P(Architectures, EngineParityRandom, ::testing::ValuesIn(test::all_deep_kinds()),
                         [](const auto& info) {
                           DeepArch a;
                           a.kind = info.param;
                           return test_name(a.name());
                         });

// The reference size of the benchmarks (conv 4, hidden 256, 2 layers), one
// long episode: the fast kernels hold over 256-wide state.
TEST(EngineParity, ReferenceSizeCnnLstm) {
  auto arch = test::make_arch(DeepKind::CnnLstm, int(data().num_channels()), 3, 256, 2, 4, 5);
  check_parity(test::random_deep_model(arch, 5), "ref_cnn_lstm");
}

// Episodes shorter than the training window train whole (datasets/
// sequences.hpp); the engine, streaming such an episode from onset, gives
// the trained model's forward on it, step for step.
TEST(EngineParity, EpisodeShorterThanTheWindow) {
  static const Dataset short_eps = test::engine_synthetic(4, 14, 9);  // 5 unlabelled + 9 labelled readings
  std::vector<std::size_t> eps(short_eps.num_episodes());
  for (std::size_t i = 0; i < eps.size(); ++i) eps[i] = i;
  for (const char* text : {"cnn-lstm:conv=2,hidden=8,rnn=2,kernel=4", "gru:hidden=8,rnn=1", "bilstm:hidden=6,rnn=1,window=16"}) {
    const auto spec = ModelSpec::parse(text);
    const auto arch = deep_arch_from_spec(spec, int(short_eps.num_channels()), int(short_eps.num_classes()));
    auto o = tiny_options();
    o.window = 64;  // longer than every episode
    const auto m = train_deep(short_eps, eps, arch, o, spec.str());
    ASSERT_NE(m.training["windowing"].get<std::string>().find("each trains whole"), std::string::npos);
    const auto native = tmp(std::string("short_") + test_name(text) + ".plies").string();
    save_deep_model(m, native);
    Engine eng = Engine::open(native);
    DeepSequencePredictor ref(m);
    const std::size_t C = short_eps.num_channels(), K = short_eps.num_classes(), T = 9;
    for (std::size_t e : {std::size_t(0), std::size_t(7)}) {
      const float* raw = short_eps.reading(std::size_t(short_eps.episode_offsets[e]) + 5);
      const auto got = engine_logits(eng, raw, T);
      std::vector<float> want(T * K);
      ref.logits(raw, T, want.data());
      EXPECT_LT(max_abs_diff(got.data(), want.data(), T * K), kTol) << text << " episode " << e;
      // The model's forward over the whole short episode at once: every step
      // for causal models; for bilstm the last step (its trailing window
      // there is the whole episode).
      const auto pt = tmp(std::string("short_") + test_name(text) + ".pt").string();
      export_torchscript(m, pt);
      std::vector<float> stepped, fwd;
      torchscript_logits(pt, raw, T, C, K, stepped, fwd);
      if (m.arch.causal())
        EXPECT_LT(max_abs_diff(got.data(), fwd.data(), T * K), kTol) << text << " episode " << e << ": forward";
      else
        EXPECT_LT(max_abs_diff(got.data() + (T - 1) * K, fwd.data() + (T - 1) * K, K), kTol) << text << ": last step";
    }
  }
}
