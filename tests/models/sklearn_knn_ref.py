#!/usr/bin/python3
"""scikit-learn reference for plies' kNN parity test (tests/models/test_knn_sklearn.cpp).

Usage: sklearn_knn_ref.py DIR K WEIGHTS

DIR holds raw little-endian arrays written by the C++ test:
  train_x.f32 [n, C], train_y.i32 [n], test_x.f32 [m, C], shape.txt "n m C".
Writes (to DIR), from KNeighborsClassifier(n_neighbors=K, weights=WEIGHTS)
with the default algorithm='auto' (a KD-tree in float64 for C <= 15):
  knn_pred.i32 [m], knn_proba.f64 [m, K], knn_ind.i64 [m, K], knn_dist.f64 [m, K]
Uses Debian's python3-sklearn (run with /usr/bin/python3).
"""
import os
import sys

import numpy as np
from sklearn.neighbors import KNeighborsClassifier


def main():
    d, k, weights = sys.argv[1], int(sys.argv[2]), sys.argv[3]
    n, m, c = (int(v) for v in open(os.path.join(d, "shape.txt")).read().split())
    x = np.fromfile(os.path.join(d, "train_x.f32"), dtype="<f4").reshape(n, c)
    y = np.fromfile(os.path.join(d, "train_y.i32"), dtype="<i4")
    t = np.fromfile(os.path.join(d, "test_x.f32"), dtype="<f4").reshape(m, c)
    clf = KNeighborsClassifier(n_neighbors=k, weights=weights).fit(x, y)
    clf.predict(t).astype("<i4").tofile(os.path.join(d, "knn_pred.i32"))
    proba = np.zeros((m, int(y.max()) + 1))
    proba[:, clf.classes_] = clf.predict_proba(t)
    proba.astype("<f8").tofile(os.path.join(d, "knn_proba.f64"))
    dist, ind = clf.kneighbors(t)
    ind.astype("<i8").tofile(os.path.join(d, "knn_ind.i64"))
    dist.astype("<f8").tofile(os.path.join(d, "knn_dist.f64"))
    print(clf._fit_method)


if __name__ == "__main__":
    main()
