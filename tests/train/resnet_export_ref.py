"""Runs a plies ResNet-18 TorchScript export in Python (Debian's torch and torchvision).

usage: resnet_export_ref.py MODEL.pt INPUT.f32 CROPS.u8 N OUT.f32

INPUT.f32 is [N, 3, S, S] float32 (normalised RGB, S = m.input), CROPS.u8 the same N centre crops as
uint8 BGR [N, S, S, 3]. Writes [3, N, K] float32: forward(INPUT), forward(preprocess(CROPS)), and
torchvision.models.resnet18(num_classes=K) loaded from m.torchvision_state_dict() on INPUT.
"""
import sys

import numpy as np
import torch
import torchvision

path, inp, crops, n, out = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5]
torch.set_num_threads(1)
m = torch.jit.load(path)
S = m.input
x = torch.from_numpy(np.fromfile(inp, dtype=np.float32).reshape(n, 3, S, S))
c = torch.from_numpy(np.fromfile(crops, dtype=np.uint8).reshape(n, S, S, 3))
tv = torchvision.models.resnet18(num_classes=len(m.classes))
tv.load_state_dict(m.torchvision_state_dict())  # strict: every name and shape
tv.eval()
with torch.no_grad():
    a = m.forward(x)
    b = m.forward(m.preprocess(c))
    t = tv(x)
assert m.arch == "resnet18" and list(m.classes), "attributes missing"
np.stack([a.numpy(), b.numpy(), t.numpy()]).astype(np.float32).tofile(out)
print("ok", tuple(a.shape), m.weights_source)
