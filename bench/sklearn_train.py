#!/usr/bin/python3
"""scikit-learn peer for bench_classical_train: fit times on the same arrays.

Usage: sklearn_train.py MODEL DIR REPS
  DIR: train_x.f32 [n, C], train_y.i32 [n], shape.txt "n C" (written by the benchmark)
  MODEL: svm (SVC rbf, C=1, gamma=scale) | forest (RandomForestClassifier(100, random_state=0), n_jobs=1)
         | forest2 (the same with n_jobs=2)
Prints the median fit seconds over REPS fits on the last line.
"""
import os
import sys
import time

import numpy as np


def main():
    model, d, reps = sys.argv[1], sys.argv[2], int(sys.argv[3])
    n, c = (int(v) for v in open(os.path.join(d, "shape.txt")).read().split())
    x = np.fromfile(os.path.join(d, "train_x.f32"), dtype="<f4").reshape(n, c)
    y = np.fromfile(os.path.join(d, "train_y.i32"), dtype="<i4")
    if model == "svm":
        from sklearn.svm import SVC
        make = lambda: SVC(kernel="rbf", C=1.0, gamma="scale")
        x = x.astype(np.float64)
    elif model in ("forest", "forest2"):
        from sklearn.ensemble import RandomForestClassifier
        jobs = 2 if model == "forest2" else None
        make = lambda: RandomForestClassifier(n_estimators=100, random_state=0, n_jobs=jobs)
    else:
        sys.exit("unknown model " + model)
    times = []
    for _ in range(reps):
        clf = make()
        t0 = time.perf_counter()
        clf.fit(x, y)
        times.append(time.perf_counter() - t0)
    print("%.6f" % sorted(times)[len(times) // 2])


if __name__ == "__main__":
    main()
