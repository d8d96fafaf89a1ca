// plies export MODEL --format torchscript|native -o FILE
#include <cstdio>

#include "cli/commands.hpp"
#include "infer/classical.hpp"
#include "infer/deep_model.hpp"
#include "infer/model_file.hpp"
#include "src/atomic_file.hpp"
#include "src/error.hpp"
#include "train/image_trainer.hpp"
#include "train/torchscript_export.hpp"

namespace plies::cli {

void add_export(CLI::App& app) {
  auto* sub = app.add_subcommand(
      "export",
      "Export a trained model.\n"
      "  torchscript: a self-contained .pt for torch.jit.load (Python) / torch::jit::load (C++): forward(window)\n"
      "               gives per-step logits, init_state() + step(reading, state) stream one reading at a time;\n"
      "               the scaler and class names are inside (deep models). resnet18: forward(x) takes float32\n"
      "               [B, 3, input, input] RGB normalised with ImageNet's mean/std (m.mean, m.std) and gives logits\n"
      "               [B, K]; preprocess(crop) makes x from uint8 [B, input, input, 3] BGR crops;\n"
      "               torchvision_state_dict() gives torchvision's names (docs/image-baseline.md).\n"
      "  native:      the engine's file (safetensors layout, readable without LibTorch), checked and rewritten.\n"
      "Example: plies export model.plies --format torchscript -o model.pt");
  auto model = std::make_shared<std::string>();
  auto format = std::make_shared<std::string>();
  auto out = std::make_shared<std::string>();
  sub->add_option("MODEL", *model, "Model file written by plies train")->required();
  sub->add_option("--format", *format, "torchscript or native")
      ->required()
      ->check(CLI::IsMember({"torchscript", "native"}));
  sub->add_option("-o,--output", *out, "File to write")->check(non_empty_path())->required();
  sub->callback([=] {
    check_outputs_spare_inputs({{"-o", *out}}, {*model});
    const ModelFile f = read_model_file(*model);
    if (*format == "torchscript") {
      if (f.kind == kImageModelKind) {
        export_torchscript(image_model_from_file(f), *out);
      } else {
        if (f.kind != "deep")
          throw UsageError("TorchScript export is for deep and resnet18 models; " + *model + " holds a " + f.kind +
                           " model (use --format native)");
        export_torchscript(deep_model_from_file(f), *out);
      }
    } else {
      // The checks evaluate and the engine make, so export never writes a
      // file they would refuse.
      if (f.kind == "deep") (void)deep_model_from_file(f);
      else if (f.kind == kImageModelKind) (void)image_model_from_file(f);
      else (void)classical_model_from_file(f);
      write_model_file(f, *out);
    }
    std::printf("wrote %s (%s, %s model)\n", out->c_str(), format->c_str(), f.kind.c_str());
  });
}

}  // namespace plies::cli
