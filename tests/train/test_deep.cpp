// Deep models: training is deterministic and resumable, the TorchScript
// export matches the trained model in C++ and in Python (forward and the
// streaming step), and bad input is refused clearly.
#include <gtest/gtest.h>
#include <torch/script.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <set>

#include "infer/deep_model.hpp"
#include "models/deep_spec.hpp"
#include "src/error.hpp"
#include "src/rng.hpp"
#include "tests/cli/cli_test_util.hpp"
#include "tests/test_util.hpp"
#include "train/deep_eval.hpp"
#include "train/deep_trainer.hpp"
#include "train/torchscript_export.hpp"
#include "train/trainer_detail.hpp"
#include "src/splits.hpp"

namespace fs = std::filesystem;
using namespace plies;

namespace {

// 3 classes, 6 channels: each reading's level overlaps between classes; the
// class shows in the frequency of a slow oscillation and in a creep rate.
Dataset synthetic(int episodes_per_class, int length, uint64_t seed) {
  Dataset ds;
  ds.classes = {"a", "b", "c"};
  for (int c = 0; c < 6; ++c) ds.channels.push_back("ch" + std::to_string(c));
  ds.rate_hz = 100;
  ds.source = "test synthetic";
  std::vector<float> rows(static_cast<std::size_t>(length) * 6);
  std::vector<int32_t> rl(static_cast<std::size_t>(length));
  for (int e = 0; e < 3 * episodes_per_class; ++e) {
    const int k = e % 3;
    Rng rng(derive_seed(seed, uint64_t(e)));
    const double phase = rng.uniform(0, 6.28), level = rng.normal(0, 1.0);
    for (int t = 0; t < length; ++t) {
      for (int c = 0; c < 6; ++c)
        rows[std::size_t(t * 6 + c)] = float(1000 + 50 * c + level + std::sin(phase + t * 0.35 * (k + 1) + c) +
                                            0.01 * k * t + rng.normal(0, 0.3));
      rl[std::size_t(t)] = t < 5 ? kUnlabelled : k;  // an unlabelled approach, as simulated data has
    }
    ds.add_episode(rows.data(), std::size_t(length), k, nullptr, rl.data());
  }
  return ds;
}

std::vector<std::size_t> all_episodes(const Dataset& ds) {
  std::vector<std::size_t> v(ds.num_episodes());
  for (std::size_t i = 0; i < v.size(); ++i) v[i] = i;
  return v;
}

DeepTrainOptions tiny_options() {
  DeepTrainOptions o;
  o.epochs = 3;
  o.batch = 8;
  o.window = 24;
  o.stride = 12;
  o.threads = 1;
  o.seed = 7;
  o.progress = false;
  return o;
}

DeepModel train_tiny(const Dataset& ds, const std::string& spec_text, DeepTrainOptions o = tiny_options()) {
  const auto spec = ModelSpec::parse(spec_text);
  const auto arch = deep_arch_from_spec(spec, int(ds.num_channels()), int(ds.num_classes()));
  return train_deep(ds, all_episodes(ds), arch, o, spec.str());
}

fs::path tmp(const std::string& name) { return test::temp_file("plies_deep", name); }

using test::max_abs_diff;

std::vector<float> read_f32(const fs::path& p, std::size_t n) {
  std::vector<float> v(n);
  std::ifstream(p, std::ios::binary).read(reinterpret_cast<char*>(v.data()), std::streamsize(n * 4));
  return v;
}

const Dataset& data() {
  static const Dataset ds = synthetic(4, 60, 3);
  return ds;
}

}  // namespace

TEST(Deep, SameSeedSameWeights) {
  const auto a = train_tiny(data(), "cnn-lstm:conv=2,hidden=12,rnn=1");
  const auto b = train_tiny(data(), "cnn-lstm:conv=2,hidden=12,rnn=1");
  for (const auto& [name, w] : a.weights) EXPECT_EQ(w, b.weights.at(name)) << name;
  // ... and the same file, byte for byte: the wall-clock figures of training
  // (readings_per_s, each epoch's seconds) stay in memory and the metrics log.
  ASSERT_TRUE(a.training.contains("readings_per_s"));
  ASSERT_TRUE(a.training["history"].at(0).contains("seconds"));
  const auto pa = tmp("same_a.plies"), pb = tmp("same_b.plies");
  save_deep_model(a, pa.string());
  save_deep_model(b, pb.string());
  const auto bytes = [](const fs::path& p) {
    std::ifstream f(p, std::ios::binary);
    return std::string(std::istreambuf_iterator<char>(f), {});
  };
  EXPECT_EQ(bytes(pa), bytes(pb));
  EXPECT_FALSE(load_deep_model(pa.string()).training["history"].at(0).contains("seconds"));
  EXPECT_EQ(load_deep_model(pa.string()).training["history"].at(0)["val_bacc"], a.training["history"][0]["val_bacc"]);
  fs::remove(pa);
  fs::remove(pb);
  auto o = tiny_options();
  o.seed = 8;
  const auto c = train_tiny(data(), "cnn-lstm:conv=2,hidden=12,rnn=1", o);
  EXPECT_NE(a.weights.at("head.weight"), c.weights.at("head.weight"));
}

TEST(Deep, AugmentationAndBurnInAreSeededAndChecked) {
  auto o = tiny_options();
  o.aug_offset = 0.2;
  o.aug_gain = 0.05;
  o.aug_noise = 0.05;
  const auto a = train_tiny(data(), "cnn-gru:conv=2,hidden=8,rnn=1", o);
  const auto b = train_tiny(data(), "cnn-gru:conv=2,hidden=8,rnn=1", o);
  for (const auto& [name, w] : a.weights) EXPECT_EQ(w, b.weights.at(name)) << name;
  const auto plain = train_tiny(data(), "cnn-gru:conv=2,hidden=8,rnn=1");
  EXPECT_NE(a.weights.at("head.weight"), plain.weights.at("head.weight"));  // the jitter reached the batches
  EXPECT_EQ(a.training["augment"]["offset"], 0.2);
  for (double bad : {-0.1, std::nan(""), 11.0}) {
    auto ob = tiny_options();
    ob.aug_noise = bad;
    EXPECT_THROW(train_tiny(data(), "gru:hidden=8", ob), UsageError) << bad;
  }
  // Burn-in: unscored steps change what is learnt, deterministically; it
  // must leave part of the window scored.
  auto ob = tiny_options();
  ob.burn_in = 6;
  const auto burnt = train_tiny(data(), "cnn-gru:conv=2,hidden=8,rnn=1", ob);
  const auto burnt2 = train_tiny(data(), "cnn-gru:conv=2,hidden=8,rnn=1", ob);
  EXPECT_EQ(burnt.weights.at("head.weight"), burnt2.weights.at("head.weight"));
  EXPECT_NE(burnt.weights.at("head.weight"), plain.weights.at("head.weight"));
  ob.burn_in = ob.window;
  EXPECT_THROW(train_tiny(data(), "gru:hidden=8", ob), UsageError);
}

TEST(Deep, LearnsTheSyntheticTask) {
  auto o = tiny_options();
  o.epochs = 40;
  o.lr = 5e-3;
  o.val_frac = 0;
  const auto m = train_tiny(data(), "cnn-gru:conv=2,hidden=16,rnn=1,dropout=0", o);
  DeepSequencePredictor pred(m);
  const Dataset test = synthetic(3, 60, 99);
  std::size_t correct = 0, total = 0;
  std::vector<float> p(60 * 3);
  for (std::size_t e = 0; e < test.num_episodes(); ++e) {
    pred.predict(test.reading(std::size_t(test.episode_offsets[e]) + 5), 55, p.data());
    for (int t = 20; t < 55; ++t) {  // after the recurrent state has seen a few oscillations
      const int arg = int(std::max_element(p.begin() + t * 3, p.begin() + t * 3 + 3) - (p.begin() + t * 3));
      correct += arg == test.labels[e];
      ++total;
    }
  }
  EXPECT_GT(double(correct) / double(total), 0.8);
}

TEST(Deep, EvaluationNamesEachEpisodesOutcome) {
  const auto m = train_tiny(data(), "gru:hidden=8,rnn=1");
  const auto eps = all_episodes(data());
  const Evaluation ev = evaluate_deep(m, data(), eps);
  ASSERT_EQ(ev.episodes.size(), eps.size());
  ConfusionMatrix votes(3);
  int64_t correct = 0, readings = 0;
  for (std::size_t i = 0; i < eps.size(); ++i) {
    EXPECT_EQ(ev.episodes[i].episode, eps[i]);
    EXPECT_EQ(ev.episodes[i].readings, 55u);  // the labelled readings of each episode
    votes.add(data().labels[eps[i]], ev.episodes[i].vote);
    correct += int64_t(ev.episodes[i].correct);
    readings += int64_t(ev.episodes[i].readings);
  }
  EXPECT_EQ(votes.counts, ev.episode.counts);
  EXPECT_EQ(readings, ev.reading.total());
  EXPECT_NEAR(double(correct), ev.reading.accuracy() * double(readings), 1e-6);
  EXPECT_EQ(episode_outcomes_json(ev.episodes).size(), eps.size());
  for (std::size_t i = 0; i < eps.size(); ++i) EXPECT_EQ(ev.episodes[i].label, data().labels[eps[i]]);
}

TEST(Deep, ResumeAfterStopGivesTheSameModel) {
  const auto ckpt = tmp("resume.ckpt").string();
  fs::remove(ckpt);
  auto o = tiny_options();
  o.epochs = 4;
  const auto straight = train_tiny(data(), "gru:hidden=8,rnn=1", o);
  o.checkpoint = ckpt;
  o.resume = true;
  o.stop_after = 2;  // "killed" after two epochs
  train_tiny(data(), "gru:hidden=8,rnn=1", o);
  ASSERT_TRUE(fs::exists(ckpt));
  o.stop_after = 0;
  const auto resumed = train_tiny(data(), "gru:hidden=8,rnn=1", o);
  for (const auto& [name, w] : straight.weights) EXPECT_EQ(w, resumed.weights.at(name)) << name;
  EXPECT_EQ(resumed.training["epochs_run"], 4);
  // Another run's checkpoint is refused, naming what differs.
  o.epochs = 5;
  try {
    train_tiny(data(), "gru:hidden=8,rnn=1", o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("epochs 4 in the checkpoint, 5 now"), std::string::npos) << e.what();
  }
}

TEST(Deep, NativeFileRoundTrip) {
  const auto m = train_tiny(data(), "lstm:hidden=8,rnn=2");
  const auto path = tmp("lstm.plies").string();
  save_deep_model(m, path);
  const auto back = load_deep_model(path);
  EXPECT_EQ(back.arch.to_json(), m.arch.to_json());
  EXPECT_EQ(back.classes, m.classes);
  for (const auto& [name, w] : m.weights) EXPECT_EQ(w, back.weights.at(name)) << name;
}

// Every architecture: C++ torch::jit::load and Python torch.jit.load of the
// export give the trained model's logits (forward) and the same per step
// when streamed with step().
class DeepExport : public ::testing::TestWithParam<const char*> {};

TEST_P(DeepExport, TorchScriptMatchesInCppAndPython) {
  const std::string spec = GetParam();
  const auto m = train_tiny(data(), spec);
  const std::string name = m.arch.name();
  const auto pt = tmp(name + ".pt").string();
  export_torchscript(m, pt);

  const std::size_t T = 40, C = 6, K = 3;
  const float* raw = data().reading(std::size_t(data().episode_offsets[4]) + 5);  // one grasp from onset
  std::vector<float> ref(T * K);
  DeepSequencePredictor(m).logits(raw, T, ref.data());  // causal: forward; bilstm: trailing windows

  auto mod = torch::jit::load(pt);
  torch::NoGradGuard ng;
  auto x = torch::from_blob(const_cast<float*>(raw), {int64_t(T), int64_t(C)}).clone();
  const auto fwd = mod.forward({x}).toTensor().contiguous();
  ASSERT_EQ(fwd.sizes(), (std::vector<int64_t>{int64_t(T), int64_t(K)}));
  auto state = mod.get_method("init_state")({});
  std::vector<float> stepped(T * K);
  for (std::size_t t = 0; t < T; ++t) {
    auto out = mod.get_method("step")({x[int64_t(t)], state}).toTuple();
    const auto y = out->elements()[0].toTensor().contiguous();
    std::copy_n(y.data_ptr<float>(), K, stepped.data() + t * K);
    state = out->elements()[1];
  }
  EXPECT_LT(max_abs_diff(stepped.data(), ref.data(), T * K), 1e-5f) << "C++ step vs trained model";
  EXPECT_EQ(mod.attr("window").toInt(), m.arch.causal() ? 0 : int64_t(m.arch.window));  // as the engine's
  if (m.arch.causal()) {
    EXPECT_LT(max_abs_diff(fwd.data_ptr<float>(), ref.data(), T * K), 1e-5f) << "C++ forward vs trained model";
  } else {
    // bilstm: forward over the first `window` readings ends where the trailing window does.
    const auto w = int64_t(m.arch.window);
    const auto f = mod.forward({x.slice(0, 0, w)}).toTensor().contiguous();
    EXPECT_LT(max_abs_diff(f[w - 1].data_ptr<float>(), ref.data() + (w - 1) * K, K), 1e-5f);
  }

  // Python (Debian's torch) on the same file and input.
  const auto in = tmp(name + ".in.f32"), of = tmp(name + ".fwd.f32"), os = tmp(name + ".step.f32");
  std::ofstream(in, std::ios::binary).write(reinterpret_cast<const char*>(raw), std::streamsize(T * C * 4));
  const auto r = test::run("/usr/bin/python3 " + std::string(PLIES_SOURCE_DIR) + "/tests/train/deep_ref.py " + pt +
                           " " + in.string() + " " + std::to_string(T) + " " + std::to_string(C) + " " + of.string() +
                           " " + os.string());
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto py_f = read_f32(of, T * K), py_s = read_f32(os, T * K);
  EXPECT_LT(max_abs_diff(py_f.data(), fwd.data_ptr<float>(), T * K), 1e-5f) << "Python forward vs C++ forward";
  EXPECT_LT(max_abs_diff(py_s.data(), ref.data(), T * K), 1e-5f) << "Python step vs trained model";
}

INSTANTIATE_TEST_SUITE_P(Architectures, DeepExport,
                         ::testing::Values("mlp:hidden=8,layers=2", "cnn:conv=2,hidden=8,kernel=3",
                                           "lstm:hidden=8,rnn=2", "bilstm:hidden=8,rnn=1,window=16",
                                           "gru:hidden=8,rnn=2", "cnn-lstm:conv=2,hidden=8,rnn=2,kernel=4",
                                           "cnn-gru:conv=3,hidden=8,rnn=1,kernel=1"),
                         [](const auto& info) {
                           std::string n = info.param;
                           n = n.substr(0, n.find(':'));
                           for (auto& c : n)
                             if (c == '-') c = '_';
                           return n;
                         });

namespace {
// Episodes of 3 to 300 readings (every reading labelled), 3 classes told by
// a channel's level and an oscillation's frequency; plus, with `unlabelled`,
// one episode with no labelled reading at all.
Dataset varying_lengths(bool unlabelled) {
  Dataset ds;
  ds.classes = {"a", "b", "c"};
  ds.channels = {"x", "y"};
  ds.rate_hz = 100;
  ds.source = "test varying lengths";
  const std::size_t lengths[] = {3, 4, 6, 9, 14, 22, 35, 60, 100, 160, 230, 300};
  std::size_t e = 0;
  for (const std::size_t n : lengths)
    for (int k = 0; k < 3; ++k, ++e) {
      Rng rng(derive_seed(5, e));
      std::vector<float> rows(n * 2);
      std::vector<int32_t> rl(n, k);
      for (std::size_t t = 0; t < n; ++t) {
        rows[t * 2] = float(k + rng.normal(0, 0.3));
        rows[t * 2 + 1] = float(std::sin(0.3 * double(k + 1) * double(t)) + rng.normal(0, 0.1));
      }
      ds.add_episode(rows.data(), n, k, nullptr, rl.data());
    }
  if (unlabelled) {
    std::vector<float> rows(40 * 2, 0.5f);
    std::vector<int32_t> rl(40, kUnlabelled);
    ds.add_episode(rows.data(), 40, 1, nullptr, rl.data());
  }
  return ds;
}
}  // namespace

TEST(Deep, EveryEpisodeTrainsWhateverItsLength) {
  const Dataset ds = varying_lengths(false);
  auto o = tiny_options();
  o.window = 0;  // from the data: the cap of 128; suffixes down to 32 (a quarter), every 8
  o.stride = 0;
  o.val_frac = 0;
  o.epochs = 4;
  for (const char* spec : {"cnn-lstm:conv=2,hidden=8,rnn=1", "bilstm:hidden=6,rnn=1,window=16"}) {
    const DeepModel m = train_tiny(ds, spec, o);
    EXPECT_EQ(m.training["window"], 128) << spec;
    EXPECT_EQ(m.training["min_window"], 32) << spec;
    EXPECT_EQ(m.training["stride"], 8) << spec;
    EXPECT_EQ(m.training["train_episodes"], ds.num_episodes()) << spec;
    EXPECT_TRUE(m.training["episodes_left_out"].empty()) << spec;
    const std::string why = m.training["windowing"];
    EXPECT_NE(why.find("36 episodes of 3..300 labelled readings"), std::string::npos) << why;
    EXPECT_NE(why.find("27 shorter than the window: each trains whole"), std::string::npos) << why;
    // It learnt from them: the episodes, long and short, are told apart.
    const Evaluation ev = evaluate_deep(m, ds, all_episodes(ds));
    EXPECT_EQ(ev.episodes.size(), ds.num_episodes()) << spec;
    EXPECT_GT(ev.reading.balanced_accuracy(), 0.6) << spec;
  }
}

TEST(Deep, EpisodesLeftOutAreReported) {
  const Dataset ds = varying_lengths(true);
  auto o = tiny_options();
  o.window = 0;
  o.val_frac = 0;
  o.epochs = 1;
  testing::internal::CaptureStderr();
  const DeepModel m = train_tiny(ds, "gru:hidden=8", o);
  const std::string said = testing::internal::GetCapturedStderr();
  EXPECT_EQ(m.training["episodes_left_out"], nlohmann::json::array({ds.num_episodes() - 1}));
  EXPECT_NE(said.find("left out 1 of 37 episodes (no labelled reading): 36"), std::string::npos) << said;
}

TEST(Deep, BadInputIsRefusedClearly) {
  EXPECT_THROW(deep_arch_from_spec(ModelSpec::parse("cnn-lstm:conv=4,colour=red"), 6, 3), UsageError);
  EXPECT_THROW(deep_arch_from_spec(ModelSpec::parse("lstm:conv=2"), 6, 3), UsageError);  // lstm has no conv
  EXPECT_THROW(deep_arch_from_spec(ModelSpec::parse("cnn-lstm:hidden=0"), 6, 3), UsageError);
  EXPECT_THROW(deep_arch_from_spec(ModelSpec::parse("transformer"), 6, 3), UsageError);
  auto o = tiny_options();
  // Out-of-range options are usage errors naming the option (a negative
  // stride used to crash, a negative weight decay to print a stack trace).
  const auto refused = [](DeepTrainOptions bad) {
    try {
      train_tiny(data(), "gru:hidden=8", bad);
    } catch (const UsageError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  o = tiny_options();
  o.stride = -1;
  EXPECT_EQ(refused(o), "--stride must be at least 1 (or 0: from the episodes' lengths), not -1");
  o = tiny_options();
  o.weight_decay = -1;
  EXPECT_EQ(refused(o), "--weight-decay must be a finite number >= 0, not -1");
  o = tiny_options();
  o.lr = std::numeric_limits<double>::infinity();
  EXPECT_EQ(refused(o), "--lr must be a positive finite number, not inf");
  o = tiny_options();
  o.clip = std::nan("");
  EXPECT_EQ(refused(o), "--clip must be a finite number >= 0 (0 = off), not nan");
  o = tiny_options();
  o.window = -1;
  EXPECT_EQ(refused(o), "--window must be at least 1 (or 0: from the episodes' lengths), not -1");
  o = tiny_options();
  o.window = 0;  // 0: from the data (55 readings here), so a burn-in of 60 is refused once the window is known
  o.burn_in = 60;
  EXPECT_NE(refused(o).find("the window is 55"), std::string::npos) << refused(o);
  o = tiny_options();
  o.checkpoint = "/no/such/folder/c.ckpt";
  try {
    train_tiny(data(), "gru:hidden=8", o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()), "/no/such/folder/c.ckpt: folder /no/such/folder does not exist");
  }
  const auto ckpt = tmp("corrupt.ckpt").string();
  std::ofstream(ckpt) << "this is not a checkpoint";
  o = tiny_options();
  o.checkpoint = ckpt;
  o.resume = true;
  try {
    train_tiny(data(), "gru:hidden=8", o);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("damaged"), std::string::npos) << e.what();
  }
  const auto bad = tmp("bad.plies").string();
  std::ofstream(bad) << "garbage";
  EXPECT_THROW(load_deep_model(bad), Error);
}

// The early-stopping split takes whole groups when the grouping has groups
// of several episodes (a session, an object), as the CV around it does;
// with one episode per group it is the per-class draw it always was.
TEST(Deep, ValidationSplitKeepsGroupsWhole) {
  Dataset ds = synthetic(12, 30, 5);  // 36 episodes
  MetaColumn session;
  session.name = "session";
  session.is_numeric = true;
  for (std::size_t e = 0; e < ds.num_episodes(); ++e) session.numbers.push_back(double(e / 6));  // 6 of 6 episodes
  ds.episode_meta.push_back(session);
  const auto all = all_episodes(ds);
  const auto groups = episode_groups(ds, "session");
  std::vector<std::size_t> fit, val;
  plies::detail::split_validation(ds, all, 0.15, 3, fit, val, &groups);
  ASSERT_EQ(val.size(), 6u);  // one session: 6 >= round(0.15 * 36) = 5
  std::set<int64_t> fit_groups, val_groups;
  for (auto e : fit) fit_groups.insert(groups[e]);
  for (auto e : val) val_groups.insert(groups[e]);
  for (auto g : val_groups) EXPECT_EQ(fit_groups.count(g), 0u) << "session " << g << " on both sides";
  for (int k = 0; k < 3; ++k)
    EXPECT_GE(std::count_if(fit.begin(), fit.end(), [&](std::size_t e) { return ds.labels[e] == k; }), 2);
  // Groups larger than the share: the smallest if it is at most twice the
  // share (4 sessions of 9: one, 9 of 36), else none (2 sessions of 18: not half).
  for (const auto& [size, want] : {std::pair<std::size_t, std::size_t>{9, 9}, {18, 0}}) {
    std::vector<int64_t> big(ds.num_episodes());
    for (std::size_t e = 0; e < big.size(); ++e) big[e] = int64_t(e / size);
    std::vector<std::size_t> f, v;
    plies::detail::split_validation(ds, all, 0.15, 3, f, v, &big);
    EXPECT_EQ(v.size(), want) << "sessions of " << size;
    EXPECT_EQ(f.size() + v.size(), all.size());
  }
  // One episode per group: the per-class draw, unchanged.
  std::vector<std::size_t> fit1, val1, fit0, val0;
  const auto singles = episode_groups(ds, "episode");
  plies::detail::split_validation(ds, all, 0.15, 3, fit1, val1, &singles);
  plies::detail::split_validation(ds, all, 0.15, 3, fit0, val0);
  EXPECT_EQ(fit1, fit0);
  EXPECT_EQ(val1, val0);
  EXPECT_EQ(val0.size(), 6u);  // 2 of each class's 12
  // train_deep groups as told, and the file says by what.
  auto o = tiny_options();
  o.epochs = 1;
  o.group_column = "session";
  const DeepModel m = train_tiny(ds, "gru:hidden=8", o);
  EXPECT_EQ(m.training["val_grouped_by"], "session");
  EXPECT_EQ(m.training["val_episodes"], 6);
  o.group_column = "nope";
  EXPECT_THROW(train_tiny(ds, "gru:hidden=8", o), UsageError);
}
