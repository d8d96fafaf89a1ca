// ResNet-18 (models/resnet18.hpp): torchvision's architecture and names, its
// weights loaded from what Python saves (a state dict, TorchScript) with the
// same logits, and every wrong weights file refused with a clear message.
// The reference files come from Debian's python3-torchvision
// (tests/models/resnet_parity.py).
#include <gtest/gtest.h>

#include <caffe2/serialize/inline_container.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <set>

#include "models/resnet18.hpp"
#include "src/error.hpp"
#include "src/rng.hpp"
#include "tests/test_util.hpp"
#include "train/image_trainer.hpp"

namespace fs = std::filesystem;
using namespace plies;
using plies::test::error_of;

namespace {

bool have_torchvision() {
  return std::system("/usr/bin/python3 -c 'import torchvision' >/dev/null 2>&1") == 0;
}

// The Python reference files, made once for every test process (ctest runs
// each case in its own): a folder named by the script's hash, filled in a
// private folder and renamed into place, so parallel cases never see half of it.
const fs::path& reference_dir() {
  static const fs::path dir = [] {
    const std::string script = std::string(PLIES_SOURCE_DIR) + "/tests/models/resnet_parity.py";
    std::ifstream in(script, std::ios::binary);
    const std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    char hash[32];
    std::snprintf(hash, sizeof hash, "%016llx", static_cast<unsigned long long>(fnv1a(text)));
    const fs::path d = fs::temp_directory_path() / (std::string("plies_resnet18_ref_") + hash);
    if (fs::exists(d / "logits.f32")) return d;
    if (!have_torchvision()) return fs::path();
    const fs::path mine = test::temp_file("plies_resnet18", "ref");
    fs::create_directories(mine);
    const std::string cmd = "/usr/bin/python3 " + script + " " + mine.string() + " > " + (mine / "log.txt").string() +
                            " 2>&1";
    if (std::system(cmd.c_str()) != 0) {
      std::ifstream log(mine / "log.txt");
      std::cerr << cmd << " failed:\n" << log.rdbuf() << "\n";
      return fs::path();
    }
    std::error_code ec;
    fs::rename(mine, d, ec);  // another process may have won: its folder is as good
    if (ec) fs::remove_all(mine, ec);
    return d;
  }();
  return dir;
}

// Skips cleanly only where python3-torchvision is missing (it is installed
// here and in CI); a failing script fails the test.
#define NEED_REFERENCE()                                                                     \
  if (reference_dir().empty() && !have_torchvision()) GTEST_SKIP() << "python3-torchvision not installed"; \
  ASSERT_FALSE(reference_dir().empty()) << "tests/models/resnet_parity.py failed"

std::vector<char> read_bytes(const fs::path& p) {
  std::ifstream f(p, std::ios::binary);
  return std::vector<char>((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
}


// The Python side's input: RGB uint8 [2, 64, 64, 3] -> normalised [2, 3, 64, 64].
torch::Tensor normalised(const std::vector<char>& rgb) {
  auto x = torch::from_blob(const_cast<char*>(rgb.data()), {2, 64, 64, 3}, torch::kUInt8)
               .permute({0, 3, 1, 2})
               .to(torch::kFloat32)
               .div(255.0);
  const auto mean = torch::tensor({0.485f, 0.456f, 0.406f}).reshape({1, 3, 1, 1});
  const auto sd = torch::tensor({0.229f, 0.224f, 0.225f}).reshape({1, 3, 1, 1});
  return ((x - mean) / sd).contiguous();
}

ResNet18 loaded(const fs::path& file, std::string* note = nullptr) {
  ResNet18 net(4);
  at::Generator gen = at::detail::createCPUGenerator(1);
  net->init_parameters(gen);
  const std::string n = load_torchvision_weights(net, file.string(), gen);
  if (note) *note = n;
  net->eval();
  return net;
}

}  // namespace

TEST(ResNet18, HasTorchvisionsParametersAndNames) {
  ResNet18 net(4);
  int64_t trainable = 0;
  for (const auto& p : net->parameters())
    if (p.requires_grad()) trainable += p.numel();
  EXPECT_EQ(trainable, 11178564);  // torchvision's resnet18(num_classes=4); the reference's figure
  EXPECT_EQ(resnet18_trainable_parameters(4), 11178564);
  EXPECT_EQ(resnet18_trainable_parameters(1000), 11689512);  // torchvision's ImageNet model
  // The plain table lists every parameter and float buffer of the module, same shapes.
  std::map<std::string, std::vector<int64_t>> module;
  for (const auto& p : net->named_parameters()) module[p.key()] = p.value().sizes().vec();
  for (const auto& b : net->named_buffers())
    if (b.key().find("num_batches_tracked") == std::string::npos) module[b.key()] = b.value().sizes().vec();
  const auto table = resnet18_tensor_shapes(4);
  ASSERT_EQ(table.size(), module.size());
  for (const auto& [name, shape] : table) EXPECT_EQ(module.at(name), shape) << name;
  for (const char* name : {"conv1.weight", "bn1.running_mean", "layer1.0.conv1.weight", "layer2.0.downsample.0.weight",
                           "layer2.0.downsample.1.running_var", "layer4.1.bn2.bias", "fc.weight", "fc.bias"})
    EXPECT_TRUE(module.count(name)) << name;
  EXPECT_EQ(module.at("fc.weight"), (std::vector<int64_t>{4, 512}));
  // Any input side from 16 up: [B, 3, H, W] -> [B, K].
  net->eval();
  torch::NoGradGuard g;
  EXPECT_EQ(net->forward(torch::zeros({2, 3, 56, 56})).sizes(), (std::vector<int64_t>{2, 4}));
  EXPECT_EQ(net->forward(torch::zeros({1, 3, 20, 20})).sizes(), (std::vector<int64_t>{1, 4}));
}

TEST(ResNet18, TorchvisionInitialisationIsSeeded) {
  ResNet18 a(4), b(4), c(4);
  at::Generator g1 = at::detail::createCPUGenerator(3), g2 = at::detail::createCPUGenerator(3),
                g3 = at::detail::createCPUGenerator(4);
  a->init_parameters(g1);
  b->init_parameters(g2);
  c->init_parameters(g3);
  const auto pa = a->named_parameters(), pb = b->named_parameters(), pc = c->named_parameters();
  EXPECT_TRUE(torch::equal(pa["layer3.1.conv2.weight"], pb["layer3.1.conv2.weight"]));
  EXPECT_FALSE(torch::equal(pa["layer3.1.conv2.weight"], pc["layer3.1.conv2.weight"]));
  // kaiming_normal(fan_out, relu): std sqrt(2 / (256 * 9)) = 0.0295.
  EXPECT_NEAR(pa["layer3.1.conv2.weight"].std().item<double>(), std::sqrt(2.0 / (256 * 9)), 0.001);
  EXPECT_TRUE(torch::equal(pa["bn1.weight"], torch::ones({64})));
  EXPECT_LE(pa["fc.weight"].abs().max().item<double>(), 1.0 / std::sqrt(512.0));
}

// The inference path (batch norms folded, oneDNN-prepacked weights) against
// the module it was made from: a fast kernel beside its plain reference.
TEST(ResNet18, FoldedInferenceEqualsTheModule) {
  ResNet18 net(3);
  at::Generator gen = at::detail::createCPUGenerator(9);
  net->init_parameters(gen);
  {
    torch::NoGradGuard g;  // batch norms that do something
    for (auto& b : net->named_buffers()) {
      if (b.key().find("running_mean") != std::string::npos) b.value().normal_(0.0, 0.2, gen);
      if (b.key().find("running_var") != std::string::npos) b.value().uniform_(0.5, 2.0, gen);
    }
    for (auto& p : net->named_parameters())
      if (p.key().find("bn") != std::string::npos || p.key().find("downsample.1") != std::string::npos)
        p.value().uniform_(0.5, 1.5, gen);
  }
  net->eval();
  const FoldedResNet18 folded(net);
  std::printf("[ resnet18 ] oneDNN prepacked: %s\n", folded.uses_onednn() ? "yes" : "no (dense convs)");
  torch::NoGradGuard g;
  for (const auto& shape : {std::vector<int64_t>{1, 3, 56, 56}, std::vector<int64_t>{5, 3, 20, 20},
                            std::vector<int64_t>{2, 3, 224, 224}}) {
    const auto x = torch::randn(shape, gen);
    const auto a = net->forward(x).contiguous(), b = folded.forward(x).contiguous();
    ASSERT_EQ(b.sizes(), a.sizes());
    const double scale = std::max(1.0, a.abs().max().item<double>());
    EXPECT_LT((a - b).abs().max().item<double>() / scale, 1e-5) << shape[0] << " x " << shape[2];
  }
}

// Must show: torchvision's resnet18 saved from Python (state dict and
// TorchScript) gives the same logits in plies, within 1e-4, eval mode.
TEST(ResNet18, TorchvisionWeightsGiveTorchvisionsLogits) {
  NEED_REFERENCE();
  torch::set_num_threads(1);
  const auto rgb = read_bytes(reference_dir() / "images.u8");
  const auto ref = read_bytes(reference_dir() / "logits.f32");
  ASSERT_EQ(rgb.size(), 2u * 64 * 64 * 3);
  ASSERT_EQ(ref.size(), 2u * 4 * 4);
  const float* want = reinterpret_cast<const float*>(ref.data());
  const auto x = normalised(rgb);
  for (const char* file : {"sd4.pt", "ts4.pt"}) {
    std::string note;
    ResNet18 net = loaded(reference_dir() / file, &note);
    EXPECT_EQ(note, "torchvision weights from " + (reference_dir() / file).string());
    torch::NoGradGuard g;
    const auto y = net->forward(x).contiguous();
    const float diff = test::max_abs_diff(y.data_ptr<float>(), want, 8);
    EXPECT_LT(diff, 1e-4f) << file;
    std::printf("[ resnet18 ] %s: max |plies - torchvision| logit = %.3g\n", file, double(diff));
    // Through the image model's own preparation: BGR frames in, the same logits.
    ImageModel m;
    m.classes = {"a", "b", "c", "d"};
    m.input = m.resize = m.crop = 64;
    m.frame_width = m.frame_height = 64;
    m.sensor_x = m.sensor_y = 32;
    for (const auto& [name, shape] : resnet18_tensor_shapes(4)) {
      auto all = net->named_parameters();
      auto bufs = net->named_buffers();
      const auto t = (all.contains(name) ? all[name] : bufs[name]).contiguous();
      m.weights[name].assign(t.data_ptr<float>(), t.data_ptr<float>() + t.numel());
    }
    std::vector<Image> frames(2);
    for (int i = 0; i < 2; ++i) {
      frames[std::size_t(i)].width = frames[std::size_t(i)].height = 64;
      auto& bgr = frames[std::size_t(i)].bgr;
      bgr.resize(64 * 64 * 3);
      for (std::size_t p = 0; p < 64 * 64; ++p)
        for (int c = 0; c < 3; ++c) bgr[p * 3 + std::size_t(c)] = uint8_t(rgb[std::size_t(i) * 64 * 64 * 3 + p * 3 + 2 - std::size_t(c)]);
    }
    ImagePredictor pred(m, 1);
    float logits[8];
    pred.logits(frames.data(), 2, 32, 32, logits);
    EXPECT_LT(test::max_abs_diff(logits, want, 8), 1e-4f) << file << " through ImagePredictor";
  }
}

TEST(ResNet18, ImageNetHeadLoadsTheBodyAndReinitialisesFc) {
  NEED_REFERENCE();
  std::string note;
  const auto file = reference_dir() / "sd1000.pt";
  ResNet18 net = loaded(file, &note);
  EXPECT_EQ(note, "torchvision weights from " + file.string() +
                      " (fc re-initialised for 4 classes: the file's head has 1000)");
  const auto tensors = read_torch_tensors(file.string());
  std::map<std::string, torch::Tensor> by_name(tensors.begin(), tensors.end());
  auto p = net->named_parameters();
  EXPECT_TRUE(torch::equal(p["layer4.1.conv2.weight"], by_name.at("layer4.1.conv2.weight")));
  EXPECT_TRUE(torch::equal(net->named_buffers()["bn1.running_var"], by_name.at("bn1.running_var")));
  EXPECT_EQ(p["fc.weight"].sizes(), (std::vector<int64_t>{4, 512}));
  EXPECT_EQ(by_name.at("fc.weight").sizes(), (std::vector<int64_t>{1000, 512}));
}

// Must show (bad input): another architecture, a tampered state dict, a
// corrupt or truncated file: one-line plies::Error naming the file and what
// was expected, never a crash.
TEST(ResNet18, WrongWeightsFilesAreRefusedClearly) {
  NEED_REFERENCE();
  const auto r34 = (reference_dir() / "sd34.pt").string();
  std::string e = error_of([&] { loaded(r34); });
  EXPECT_EQ(e, r34 + ": expected torchvision resnet18 weights; tensor 'layer1.2.conv1.weight' [64, 64, 3, 3] is not "
                     "part of resnet18 (the file has 218 tensors: another architecture, e.g. resnet34?)");
  const auto tampered = (reference_dir() / "tampered.pt").string();
  e = error_of([&] { loaded(tampered); });
  EXPECT_EQ(e, tampered + ": expected torchvision resnet18 weights; tensor 'conv1.weight' has shape [64, 3, 5, 5], "
                          "resnet18 has [64, 3, 7, 7] (is it torchvision's resnet18?)");
  // Truncated: half the zip (its central directory gone).
  const auto whole = read_bytes(reference_dir() / "sd4.pt");
  const auto cut = test::temp_file("plies_resnet18", "truncated.pt");
  std::ofstream(cut, std::ios::binary).write(whole.data(), std::streamsize(whole.size() / 2));
  e = error_of([&] { loaded(cut); });
  EXPECT_EQ(e.rfind(cut.string() + ": damaged or truncated PyTorch file (", 0), 0u) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  // Garbage, a legacy pickle, a missing file, a zip of something else.
  const auto junk = test::temp_file("plies_resnet18", "junk.pt");
  std::ofstream(junk, std::ios::binary) << "this is not a state dict";
  e = error_of([&] { loaded(junk); });
  EXPECT_EQ(e, junk.string() + ": not a PyTorch weights file (expected the zip of torch.save(model.state_dict(), FILE) "
                               "or of torch.jit.save)");
  const auto legacy = test::temp_file("plies_resnet18", "legacy.pt");
  std::ofstream(legacy, std::ios::binary) << "\x80\x02\x8a\x0a" << std::string(20, 'x');
  EXPECT_NE(error_of([&] { loaded(legacy); }).find("legacy (pre-1.6) format"), std::string::npos);
  EXPECT_EQ(error_of([&] { loaded("/no/such/weights.pt"); }).rfind("/no/such/weights.pt: cannot open the weights file", 0),
            0u);
  // A flipped byte inside the pickle (data.pkl of a stored zip): damaged, not a crash.
  auto flipped = whole;
  const std::string marker = "layer1.0.conv1.weight";
  const auto at = std::search(flipped.begin(), flipped.end(), marker.begin(), marker.end());
  ASSERT_NE(at, flipped.end());
  // The opcode before the name's first string: turn it into an unknown one.
  *(at - 5) = char(0xfe);
  const auto bad = test::temp_file("plies_resnet18", "flipped.pt");
  std::ofstream(bad, std::ios::binary).write(flipped.data(), std::streamsize(flipped.size()));
  e = error_of([&] { loaded(bad); });
  EXPECT_EQ(e.rfind(bad.string() + ": ", 0), 0u) << e;
  EXPECT_EQ(e.find('\n'), std::string::npos) << e;
  EXPECT_EQ(e.find("not a plies::Error"), std::string::npos) << e;
  fs::remove(cut);  // 22 and 45 MB
  fs::remove(bad);
}

// A pickle that puts a dict inside itself (found by fuzz_torch_weights: the
// unpickler's shared values formed a cycle and leaked, which the ASan job's
// leak checker reports): refused in one line, and nothing leaks.
TEST(ResNet18, SelfReferencingPickleIsRefused) {
  // PROTO 2, EMPTY_DICT, BINPUT 0, BINUNICODE "a", BINGET 0, SETITEM, STOP:
  // d = {}; d["a"] = d.
  const char bytes[] = {'\x80', '\x02', '}', 'q', '\x00', 'X', '\x01', '\x00', '\x00', '\x00', 'a', 'h', '\x00', 's', '.'};
  const std::string pkl(bytes, sizeof bytes);
  const auto file = test::temp_file("plies_resnet18", "cycle.pt");
  {
    caffe2::serialize::PyTorchStreamWriter zip(file.string());
    zip.writeRecord("data.pkl", pkl.data(), pkl.size());
    zip.writeEndOfFile();
  }
  EXPECT_EQ(error_of([&] { read_torch_tensors(file.string()); }),
            file.string() + ": holds no state dict (a dict of name -> tensor, or one under \"state_dict\" or "
                            "\"model\"); save it with torch.save(model.state_dict(), FILE)");
  fs::remove(file);
}

// A state dict in the other shapes Python users save (a plain dict, a
// DataParallel "module." prefix, a checkpoint holding it under
// "state_dict"), with float64 and int64 tensors and a view that does not
// start its storage's layout (a transpose).
TEST(ResNet18, StateDictVariantsLoad) {
  NEED_REFERENCE();
  const auto ref = read_bytes(reference_dir() / "small.f32");
  ASSERT_EQ(ref.size(), 12u * 4);
  const float* want = reinterpret_cast<const float*>(ref.data());
  for (const char* f : {"small_dict.pt", "small_dp.pt", "small_ckpt.pt"}) {
    const auto t = read_torch_tensors((reference_dir() / f).string());
    ASSERT_EQ(t.size(), 3u) << f;
    EXPECT_EQ(t[0].first, "a") << f;  // the prefix is gone, the order kept
    EXPECT_EQ(t[1].first, "b") << f;
    EXPECT_EQ(t[2].first, "c") << f;
    EXPECT_EQ(t[0].second.sizes(), (std::vector<int64_t>{2, 3})) << f;
    EXPECT_EQ(t[1].second.scalar_type(), torch::kFloat64) << f;
    EXPECT_EQ(t[2].second.scalar_type(), torch::kInt64) << f;
    const auto flat = torch::cat({t[0].second.contiguous().flatten().to(torch::kFloat32),
                                  t[1].second.to(torch::kFloat32), t[2].second.to(torch::kFloat32)});
    EXPECT_EQ(test::max_abs_diff(flat.data_ptr<float>(), want, 12), 0.0f) << f;
  }
  // Not resnet18, and said so.
  const auto p = (reference_dir() / "small_dict.pt").string();
  EXPECT_EQ(error_of([&] { loaded(p); }),
            p + ": expected torchvision resnet18 weights; tensor 'a' [2, 3] is not part of resnet18 (the file has 3 "
                "tensors: another architecture, e.g. resnet34?)");
}
