#!/usr/bin/python3
"""Reading-level kNN check of a plies dataset, with the reference work's protocol.

k = 10, distance-weighted votes, standardised single readings (StandardScaler
fit on the training split), only labelled readings (reading_labels >= 0), 100
random episode splits with 80 % of each class's episodes for training. Reports
the average normalised confusion matrix, per-class recall and balanced
accuracy (mean +- std over splits).

    /usr/bin/python3 scripts/check_sim_knn.py gray.h5
    /usr/bin/python3 scripts/check_sim_knn.py gray.h5 --test white.h5   # train on gray, test on white

With --test, every split trains on 80 % of each class's episodes of DATA and
tests on all labelled readings of the --test file.

With --window W the same kNN classifies short windows instead of single
readings: for every 10th labelled reading, the W readings ending there (the
close before the grasp included, as a streaming model sees it) give per-channel
mean, last-minus-first and standard deviation. This is a crude sequence model:
it shows how much the signal carries over time that one reading does not. Needs h5py, numpy and
scikit-learn (Debian: python3-h5py python3-sklearn); reads the file with h5py
only, not with plies.
"""
import argparse
import json
import sys

import h5py
import numpy as np
from sklearn.metrics import balanced_accuracy_score, confusion_matrix
from sklearn.neighbors import KNeighborsClassifier
from sklearn.preprocessing import StandardScaler


def window_features(X, off, y, W, stride=10):
    """Per-window features [M', 3C] for every `stride`-th labelled reading with W readings of history."""
    feats, labels, eps = [], [], []
    for e in range(len(off) - 1):
        a, b = off[e], off[e + 1]
        idx = np.where(y[a:b] >= 0)[0][::stride]
        idx = idx[idx >= W - 1]
        for i in idx:
            w = X[a + i - W + 1:a + i + 1]
            feats.append(np.concatenate([w.mean(0), w[-1] - w[0], w.std(0)]))
            labels.append(y[a + i])
            eps.append(e)
    return np.array(feats), np.array(labels), np.array(eps)


def load(path, window=0):
    """Labelled readings [M, C] (or window features), their labels [M], episode ids [M], class names."""
    with h5py.File(path, "r") as f:
        X = f["readings"][:].astype(np.float64)
        off = f["episode_offsets"][:]
        ep_labels = f["labels"][:]
        classes = [c.decode() if isinstance(c, bytes) else str(c) for c in f.attrs["classes"]]
        source = f.attrs.get("source", b"")
        source = source.decode() if isinstance(source, bytes) else str(source)
        rl = f["reading_labels"][:] if "reading_labels" in f else None
    ep = np.repeat(np.arange(len(ep_labels)), np.diff(off))
    y = rl if rl is not None else ep_labels[ep]
    if window > 0:
        F, yl, e = window_features(X, off, y, window)
        return F, yl, e, ep_labels, classes, source
    keep = y >= 0
    return X[keep], y[keep], ep[keep], ep_labels, classes, source


def split_episodes(ep_labels, rng, frac=0.8):
    """80 % of each class's episodes for training (at least one each side)."""
    train = []
    for k in np.unique(ep_labels):
        eps = np.where(ep_labels == k)[0]
        rng.shuffle(eps)
        n = int(round(frac * len(eps)))
        n = min(max(n, 1), len(eps) - 1) if len(eps) > 1 else len(eps)
        train.extend(eps[:n])
    return np.array(sorted(train))


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("data")
    ap.add_argument("--test", help="test on this file instead of the held-out episodes")
    ap.add_argument("--splits", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--k", type=int, default=10)
    ap.add_argument("--window", type=int, default=0, help="classify windows of W readings (see above)")
    ap.add_argument("--json", help="write the figures here")
    a = ap.parse_args()

    X, y, ep, ep_labels, classes, source = load(a.data, a.window)
    K = len(classes)
    if a.test:
        Xt_all, yt_all, _, _, classes_t, source_t = load(a.test, a.window)
        if classes_t != classes:
            sys.exit(f"{a.test}: classes {classes_t} differ from {a.data}'s {classes}")
    rng = np.random.default_rng(a.seed)
    cms, bals = [], []
    for s in range(a.splits):
        tr_eps = split_episodes(ep_labels, rng)
        tr = np.isin(ep, tr_eps)
        if a.test:
            Xtr, ytr, Xte, yte = X[tr], y[tr], Xt_all, yt_all
        else:
            Xtr, ytr, Xte, yte = X[tr], y[tr], X[~tr], y[~tr]
        sc = StandardScaler().fit(Xtr)
        knn = KNeighborsClassifier(n_neighbors=a.k, weights="distance").fit(sc.transform(Xtr), ytr)
        pred = knn.predict(sc.transform(Xte))
        cm = confusion_matrix(yte, pred, labels=range(K)).astype(float)
        cm /= np.maximum(cm.sum(1, keepdims=True), 1)
        cms.append(cm)
        bals.append(balanced_accuracy_score(yte, pred))
    cm = np.mean(cms, 0)
    bal = np.array(bals)
    rec = np.array([np.diag(c) for c in cms])
    print(f"train: {a.data}  [{source}]")
    if a.test:
        print(f"test:  {a.test}  [{source_t}]")
    if a.window:
        print(f"window features: W = {a.window} readings (mean, last-first, std per channel), every 10th labelled reading")
    print(f"readings: {len(y)} labelled, per class {np.bincount(y, minlength=K).tolist()}; "
          f"{a.splits} episode splits (80 % of each class's episodes for training)")
    print(f"kNN k={a.k} distance-weighted on standardised readings  [results on SIMULATED data]" if
          source.startswith("simulated") else f"kNN k={a.k} distance-weighted on standardised readings")
    print("average normalised confusion matrix (rows true, columns predicted):")
    print("| true \\ predicted | " + " | ".join(str(i) for i in range(K)) + " |")
    print("|---|" + "---|" * K)
    for i in range(K):
        print(f"| {classes[i]} | " + " | ".join(f"{v:.3f}" for v in cm[i]) + " |")
    print("recall per class: " + ", ".join(f"{classes[i]} {rec[:, i].mean():.3f} +- {rec[:, i].std():.3f}" for i in range(K)))
    print(f"balanced accuracy: {bal.mean():.3f} +- {bal.std():.3f}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"train": a.data, "test": a.test, "simulated": source.startswith("simulated"),
                       "classes": classes, "confusion": cm.tolist(),
                       "recall": rec.mean(0).tolist(), "recall_std": rec.std(0).tolist(),
                       "balanced_accuracy": bal.mean(), "balanced_accuracy_std": bal.std(),
                       "splits": a.splits, "window": a.window}, f, indent=2)


if __name__ == "__main__":
    main()
