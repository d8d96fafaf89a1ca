#!/usr/bin/python3
"""scikit-learn peer of `plies cv --scheme paper` (bench/bench_cv.cpp runs it).

Usage: sklearn_cv.py DATA.h5 [--folds 100] [--k 10] [--weights distance]
                     [--train-frac 0.8] [--seed 0]

The reference protocol with scikit-learn: each fold draws, per class, a random
round(train_frac * n) of that class's episodes for training (at least 1, at
most n - 1); StandardScaler fitted on the training readings only;
KNeighborsClassifier(k, weights) on single standardised readings; balanced
accuracy and the row-normalised confusion matrix on the test readings. Only
labelled readings (reading_labels >= 0, when stored) train and test.
With --splits CV.json (written by `plies cv --json`), replays plies' own
folds (each fold's test_episode_ids) instead of drawing new ones, so both
tools score the very same splits.
Prints one JSON line: balanced accuracy mean/std (ddof=0), the mean
normalised confusion matrix, and `seconds`, the wall time of the fold loop
(data loading excluded). Uses Debian's python3-sklearn (/usr/bin/python3).
"""
import argparse
import json
import time

import h5py
import numpy as np
from sklearn.metrics import balanced_accuracy_score, confusion_matrix
from sklearn.neighbors import KNeighborsClassifier
from sklearn.preprocessing import StandardScaler


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("data")
    ap.add_argument("--folds", type=int, default=100)
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--weights", default="distance")
    ap.add_argument("--train-frac", type=float, default=0.8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--splits", help="plies cv --json output: replay its folds")
    a = ap.parse_args()

    with h5py.File(a.data, "r") as f:
        x = f["readings"][...].astype(np.float32)
        off = f["episode_offsets"][...]
        labels = f["labels"][...]
        rl = f["reading_labels"][...] if "reading_labels" in f else None
        n_classes = len(f.attrs["classes"])
    ep = np.repeat(np.arange(len(labels)), np.diff(off))
    y = labels[ep] if rl is None else rl
    keep = y >= 0
    x, y, ep = x[keep], y[keep], ep[keep]
    episodes = np.unique(ep)

    replay = None
    if a.splits:
        replay = [np.array(f["test_episode_ids"]) for f in json.load(open(a.splits))["per_fold"]]
        a.folds = len(replay)
    rng = np.random.default_rng(a.seed)
    t0 = time.perf_counter()
    scores, cms = [], []
    for fold in range(a.folds):
        if replay is not None:
            tr = ~np.isin(ep, replay[fold])
        else:
            train_eps = []
            for k in range(n_classes):
                eps = episodes[labels[episodes] == k]
                if len(eps) == 0:
                    continue
                n_train = int(np.clip(round(a.train_frac * len(eps)), 1, len(eps) - 1))
                train_eps.extend(rng.permutation(eps)[:n_train])
            tr = np.isin(ep, train_eps)
        scaler = StandardScaler().fit(x[tr])
        clf = KNeighborsClassifier(n_neighbors=a.k, weights=a.weights).fit(scaler.transform(x[tr]), y[tr])
        pred = clf.predict(scaler.transform(x[~tr]))
        scores.append(balanced_accuracy_score(y[~tr], pred))
        cms.append(confusion_matrix(y[~tr], pred, labels=np.arange(n_classes), normalize="true"))
    seconds = time.perf_counter() - t0
    print(json.dumps({
        "balanced_accuracy_mean": float(np.mean(scores)),
        "balanced_accuracy_std": float(np.std(scores)),
        "confusion_normalised_mean": np.nan_to_num(np.mean(cms, axis=0)).round(4).tolist(),
        "folds": a.folds,
        "seconds": seconds,
    }))


if __name__ == "__main__":
    main()
