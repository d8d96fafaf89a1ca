"""Loads a plies TorchScript export in Python (Debian's torch) and runs it.

usage: deep_ref.py MODEL.pt INPUT.f32 T C OUT_FORWARD.f32 OUT_STEP.f32
Writes forward(window) [T, K] and the streamed step() logits [T, K].
"""
import sys

import numpy as np
import torch

path, inp, T, C, out_f, out_s = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), sys.argv[5], sys.argv[6]
m = torch.jit.load(path)
x = torch.from_numpy(np.fromfile(inp, dtype=np.float32).reshape(T, C))
with torch.no_grad():
    f = m.forward(x)
    state = m.init_state()
    steps = []
    for t in range(T):
        y, state = m.step(x[t], state)
        steps.append(y)
    s = torch.stack(steps)
assert list(m.classes) and list(m.channels), "names missing"
f.numpy().astype(np.float32).tofile(out_f)
s.numpy().astype(np.float32).tofile(out_s)
print("ok", m.arch, tuple(f.shape))
