"""The peer of bench/bench_resnet.cpp: torchvision's ResNet-18 in Debian's PyTorch for Python.

usage: resnet_peer.py train|infer SIZE BATCH THREADS [channels_last]

Builds torchvision.models.resnet18(num_classes=4) on THREADS intra-op threads and one batch
[BATCH, 3, SIZE, SIZE] of random input (and labels), prints "ready", then for every line read
from stdin runs one timed call and prints its seconds:
  train: one Adam step (lr 1e-3): zero_grad, forward, cross entropy, backward, step
  infer: one eval-mode forward under torch.inference_mode()
With "channels_last" the model and the input are in that memory format (torch.channels_last):
PyTorch tuned the way plies trains; without it, torchvision as users run it.
The benchmark alternates these calls with plies' own, so both sides see the same machine load.
"""
import sys
import time

import torch
import torch.nn.functional as F
import torchvision

mode, size, batch, threads = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
channels_last = len(sys.argv) > 5 and sys.argv[5] == "channels_last"
torch.set_num_threads(threads)
torch.manual_seed(0)
model = torchvision.models.resnet18(num_classes=4)
x = torch.randn(batch, 3, size, size)
y = torch.randint(0, 4, (batch,))
if channels_last:
    model = model.to(memory_format=torch.channels_last)
    x = x.contiguous(memory_format=torch.channels_last)
opt = torch.optim.Adam(model.parameters(), lr=1e-3)
model.train(mode == "train")


def step():
    opt.zero_grad()
    loss = F.cross_entropy(model(x), y)
    loss.backward()
    opt.step()


def infer():
    with torch.inference_mode():
        model(x)


call = step if mode == "train" else infer
print("ready", flush=True)
for _ in sys.stdin:
    t0 = time.perf_counter()
    call()
    print(time.perf_counter() - t0, flush=True)
