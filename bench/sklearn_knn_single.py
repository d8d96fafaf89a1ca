#!/usr/bin/python3
"""scikit-learn peer of bench/bench_knn.cpp: KNeighborsClassifier.predict on ONE reading.

Usage: sklearn_knn_single.py DIR [--k 10] [--weights distance] [--reps 200]

DIR holds raw little-endian arrays written by the benchmark:
  train_x.f32 [n, C], train_y.i32 [n], test_x.f32 [m, C], shape.txt "n m C".
Fits KNeighborsClassifier(k, weights) (algorithm='auto': a KD-tree here), then
times predict(test_x[i:i+1]) for `reps` readings (cycling through test_x).
Prints one JSON line: median, p90 and mean microseconds per single-reading
predict, the fit time and scikit-learn's chosen algorithm.
Uses Debian's python3-sklearn (/usr/bin/python3).
"""
import argparse
import json
import os
import time

import numpy as np
from sklearn.neighbors import KNeighborsClassifier


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--weights", default="distance")
    ap.add_argument("--reps", type=int, default=200)
    a = ap.parse_args()
    n, m, c = (int(v) for v in open(os.path.join(a.dir, "shape.txt")).read().split())
    x = np.fromfile(os.path.join(a.dir, "train_x.f32"), dtype="<f4").reshape(n, c)
    y = np.fromfile(os.path.join(a.dir, "train_y.i32"), dtype="<i4")
    t = np.fromfile(os.path.join(a.dir, "test_x.f32"), dtype="<f4").reshape(m, c)
    t0 = time.perf_counter()
    clf = KNeighborsClassifier(n_neighbors=a.k, weights=a.weights).fit(x, y)
    fit_s = time.perf_counter() - t0
    for i in range(10):  # warm up
        clf.predict(t[i % m : i % m + 1])
    times = []
    for i in range(a.reps):
        q = t[i % m : i % m + 1]
        s = time.perf_counter()
        clf.predict(q)
        times.append(time.perf_counter() - s)
    us = np.array(times) * 1e6
    print(json.dumps({"median_us": float(np.median(us)), "p90_us": float(np.percentile(us, 90)),
                      "mean_us": float(us.mean()), "fit_s": fit_s, "algorithm": clf._fit_method, "n": n}))


if __name__ == "__main__":
    main()
