// The PyTorch weights reader of the image baseline (`plies train --model
// resnet18 --weights FILE`): load_torchvision_weights, i.e. read_torch_tensors
// (LibTorch's zip reader, then plies' own unpickler in models/resnet18.cpp or
// torch::jit::load) and the loader's checks. Byte 0 picks the mode:
//   even: the rest is the file, as is (the zip reader and both paths);
//   odd:  the rest is data.pkl, sealed by the harness into a zip of the
//         layout torch.save writes, beside four tensor records data/0..3.
//         Mutations of the pickle then reach the unpickler: a mutated zip
//         fails its CRC-32 in LibTorch's reader and stops there.
#include <caffe2/serialize/inline_container.h>

#include "fuzz/fuzz_util.hpp"
#include "models/resnet18.hpp"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, std::size_t size) {
  if (size == 0) return 0;
  static const std::string path = (plies::fuzz::work_dir() / "weights.pt").string();
  const uint8_t* body = data + 1;
  const std::size_t n = size - 1;
  if (data[0] % 2 == 0) {
    plies::fuzz::write_file(path, body, n);
  } else {
    // 64 float32 zeros and ones in each record: any dtype, shape and offset
    // a mutated pickle names either fits or is refused by the bounds check.
    static const std::vector<uint8_t> record = [] {
      std::vector<uint8_t> r(256, 0);
      for (std::size_t i = 128; i < r.size(); i += 4) r[i + 3] = 0x3f, r[i + 2] = 0x80;
      return r;
    }();
    caffe2::serialize::PyTorchStreamWriter zip(path);
    zip.writeRecord("data.pkl", body, n);
    for (int k = 0; k < 4; ++k) zip.writeRecord("data/" + std::to_string(k), record.data(), record.size());
    zip.writeEndOfFile();
  }
  // load_torchvision_weights reads the file with read_torch_tensors, then
  // runs the loader's checks (names, shapes, dtypes, finiteness) on a
  // 2-class net: one read of each input, not two.
  static at::Generator gen = at::detail::createCPUGenerator(1);
  static plies::ResNet18 net(2);
  plies::fuzz::expect_plies_error([&] { plies::load_torchvision_weights(net, path, gen); });
  return 0;
}
