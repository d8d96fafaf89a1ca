"""Reference files for plies' ResNet-18 parity test (tests/models/test_resnet18.cpp).

usage: resnet_parity.py OUTDIR

With Debian's python3-torchvision, seeded, on one thread, writes into OUTDIR:
  sd4.pt        torchvision resnet18(num_classes=4) state dict (torch.save), its batch norms' weights,
                biases and running statistics randomised so that a buffer loaded under the wrong name shows
  ts4.pt        the same model as TorchScript (torch.jit.script, eval mode)
  sd1000.pt     resnet18() with ImageNet's 1000-class head (random init): the body loads, fc does not
  sd34.pt       resnet34(num_classes=4): another architecture (layer1.2.* ...)
  tampered.pt   sd4 with conv1.weight of shape [64, 3, 5, 5]
  images.u8     2 RGB images [2, 64, 64, 3] uint8
  logits.f32    sd4's model in eval mode on those images, RGB / 255 normalised with ImageNet's mean/std: [2, 4]
  small_*.pt    the shapes Python users save a state dict in, with tiny tensors (float32, float64, int64,
                a transposed view sharing its storage): a plain dict, a DataParallel "module." prefix, a
                training checkpoint {"epoch", "state_dict"}
  small.f32     the values small_*.pt hold: a [2, 3] (transposed [3, 2] view), b [4] float64, c [2] int64
"""
import collections
import os
import sys

import numpy as np
import torch
import torchvision

out = sys.argv[1]
torch.set_num_threads(1)
torch.manual_seed(1234)

m = torchvision.models.resnet18(num_classes=4)
with torch.no_grad():
    for mod in m.modules():
        if isinstance(mod, torch.nn.BatchNorm2d):
            mod.weight.uniform_(0.5, 1.5)
            mod.bias.uniform_(-0.2, 0.2)
            mod.running_mean.uniform_(-0.3, 0.3)
            mod.running_var.uniform_(0.5, 2.0)
            mod.num_batches_tracked.fill_(7)
m.eval()
torch.save(m.state_dict(), os.path.join(out, "sd4.pt"))
torch.jit.save(torch.jit.script(m), os.path.join(out, "ts4.pt"))

tampered = dict(m.state_dict())
tampered["conv1.weight"] = torch.randn(64, 3, 5, 5)
torch.save(tampered, os.path.join(out, "tampered.pt"))
torch.save(torchvision.models.resnet18().state_dict(), os.path.join(out, "sd1000.pt"))
torch.save(torchvision.models.resnet34(num_classes=4).state_dict(), os.path.join(out, "sd34.pt"))

# The reader's variants, on tiny tensors.
base = torch.arange(6, dtype=torch.float32).reshape(3, 2) * 0.5 - 1
small = {"a": base.t(), "b": torch.tensor([1.5, -2.25, 3.0, 1e-3], dtype=torch.float64),
         "c": torch.tensor([7, -9], dtype=torch.int64)}
torch.save(small, os.path.join(out, "small_dict.pt"))
torch.save({"module." + k: v for k, v in small.items()}, os.path.join(out, "small_dp.pt"))
torch.save({"epoch": 3, "lr": 0.1, "state_dict": collections.OrderedDict(small)}, os.path.join(out, "small_ckpt.pt"))
np.concatenate([small["a"].contiguous().numpy().ravel(), small["b"].numpy().ravel(),
                small["c"].numpy().ravel()]).astype(np.float32).tofile(os.path.join(out, "small.f32"))

# Two images with structure (a gradient, a bar) and noise.
rng = np.random.default_rng(5)
img = rng.integers(0, 256, size=(2, 64, 64, 3), dtype=np.uint8)
img[0, :, :, 0] = np.arange(64, dtype=np.uint8)[None, :] * 4
img[1, 20:44, 10:54, :] = (230, 40, 90)
img.tofile(os.path.join(out, "images.u8"))

mean = torch.tensor([0.485, 0.456, 0.406]).reshape(1, 3, 1, 1)
std = torch.tensor([0.229, 0.224, 0.225]).reshape(1, 3, 1, 1)
x = (torch.from_numpy(img).permute(0, 3, 1, 2).float() / 255.0 - mean) / std
with torch.no_grad():
    y = m(x)
y.numpy().astype(np.float32).tofile(os.path.join(out, "logits.f32"))
print("ok", tuple(y.shape), float(y.abs().max()))
