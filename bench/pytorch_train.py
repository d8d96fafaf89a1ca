#!/usr/bin/env python3
"""Peer for bench_deep_train: the same model, batch, window and thread count
trained in PyTorch for Python (Debian's python3-torch 1.13).

usage: pytorch_train.py ARCH CONV HIDDEN LAYERS KERNEL C K BATCH WINDOW THREADS STEPS
Prints the median readings/s over STEPS timed training steps (after 3
warm-up steps) on the last line. A training step = assemble a batch of
windows from a standardised array, forward, class-weighted cross entropy,
backward, gradient clipping at 1.0, Adam step: what plies' trainer does.
"""
import statistics
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F


class Net(nn.Module):
    def __init__(self, arch, conv, hidden, layers, kernel, C, K):
        super().__init__()
        self.kernel = kernel
        self.convs = nn.ModuleList()
        cin = C
        if arch in ("cnn", "cnn-lstm", "cnn-gru"):
            for _ in range(conv):
                self.convs.append(nn.Conv1d(cin, hidden, kernel))
                cin = hidden
        self.rnn = None
        if arch in ("lstm", "cnn-lstm"):
            self.rnn = nn.LSTM(cin, hidden, layers, batch_first=True, dropout=0.1 if layers > 1 else 0.0)
            cin = hidden
        elif arch in ("gru", "cnn-gru"):
            self.rnn = nn.GRU(cin, hidden, layers, batch_first=True, dropout=0.1 if layers > 1 else 0.0)
            cin = hidden
        self.drop = nn.Dropout(0.1)
        self.head = nn.Linear(cin, K)

    def forward(self, x):
        if len(self.convs):
            h = x.transpose(1, 2)
            for c in self.convs:
                h = torch.relu(c(F.pad(h, (self.kernel - 1, 0))))
            x = self.drop(h.transpose(1, 2))
        if self.rnn is not None:
            x = self.rnn(x)[0]
        return self.head(self.drop(x))


def main():
    a = sys.argv[1:]
    arch, conv, hidden, layers, kernel, C, K, B, T, threads, steps = a[0], *map(int, a[1:])
    torch.set_num_threads(threads)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    n = 40 * T
    z = rng.standard_normal((n, C)).astype(np.float32)
    y = rng.integers(0, K, n).astype(np.int64)
    net = Net(arch, conv, hidden, layers, kernel, C, K)
    opt = torch.optim.Adam(net.parameters(), lr=2e-3)
    weight = torch.ones(K)
    net.train()
    rates = []
    for s in range(steps + 3):
        t0 = time.perf_counter()
        starts = rng.integers(0, n - T, B)
        xb = torch.from_numpy(np.stack([z[i:i + T] for i in starts]))
        yb = torch.from_numpy(np.stack([y[i:i + T] for i in starts])).reshape(-1)
        logits = net(xb).reshape(-1, K)
        loss = F.cross_entropy(logits, yb, weight=weight, ignore_index=-1)
        opt.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(net.parameters(), 1.0)
        opt.step()
        loss.item()
        if s >= 3:
            rates.append(B * T / (time.perf_counter() - t0))
    print(f"{statistics.median(rates):.3f}")


if __name__ == "__main__":
    main()
