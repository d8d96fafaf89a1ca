#!/usr/bin/env python3
"""Peer for bench_hdf5_read: times h5py reading a plies dataset into numpy.

Reads the same arrays plies' read_dataset reads (readings, episode_offsets,
labels, class and channel names) REPEAT times, after one warm-up read, and
prints the median seconds on the last line. Run with Debian's /usr/bin/python3.
"""
import statistics
import sys
import time

import h5py


def read(path):
    with h5py.File(path, "r") as f:
        x = f["readings"][:]
        off = f["episode_offsets"][:]
        y = f["labels"][:]
        classes = list(f.attrs["classes"])
        channels = list(f.attrs["channels"])
    return x, off, y, classes, channels


def main():
    path, repeat = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 15
    read(path)  # warm-up: page cache and h5py's own lazy imports
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        x, *_ = read(path)
        times.append(time.perf_counter() - t0)
    assert x.shape[0] >= 1, "empty readings"
    print(f"{statistics.median(times):.9f}")


if __name__ == "__main__":
    main()
