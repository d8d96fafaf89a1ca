#!/usr/bin/python3
"""scikit-learn reference for plies' classical-model parity tests.

Usage: sklearn_reference.py MODEL DIR [key=value ...]

DIR holds raw little-endian arrays written by the C++ test:
  train_x.f32 [n, C], train_y.i32 [n], test_x.f32 [m, C], shape.txt "n m C".
MODEL and its outputs (written to DIR):
  svm     C= gamma= probability=   -> svm_pred.i32 [m], svm_proba.f64 [m, K] (probability=1)
  logreg  C= max_iter= tol=        -> logreg_proba.f64 [m, K], logreg_iter.txt
  forest  folds=F                  -> DIR/fold<f>/ holds the arrays above (plus test_y.i32);
                                      forest_bacc.txt: one balanced accuracy per fold
Uses Debian's python3-sklearn (run with /usr/bin/python3).
"""
import os
import sys
import warnings

import numpy as np


def load(d):
    n, m, c = (int(v) for v in open(os.path.join(d, "shape.txt")).read().split())
    x = np.fromfile(os.path.join(d, "train_x.f32"), dtype="<f4").reshape(n, c)
    y = np.fromfile(os.path.join(d, "train_y.i32"), dtype="<i4")
    t = np.fromfile(os.path.join(d, "test_x.f32"), dtype="<f4").reshape(m, c)
    return x, y, t


def main():
    model, d = sys.argv[1], sys.argv[2]
    kv = dict(a.split("=", 1) for a in sys.argv[3:])
    warnings.simplefilter("ignore")
    if model == "svm":
        from sklearn.svm import SVC
        x, y, t = load(d)
        g = kv.get("gamma", "scale")
        g = g if g in ("scale", "auto") else float(g)
        prob = kv.get("probability", "0") == "1"
        clf = SVC(kernel="rbf", C=float(kv.get("C", "1")), gamma=g, probability=prob, random_state=0)
        clf.fit(x.astype(np.float64), y)
        clf.predict(t.astype(np.float64)).astype("<i4").tofile(os.path.join(d, "svm_pred.i32"))
        if prob:
            clf.predict_proba(t.astype(np.float64)).astype("<f8").tofile(os.path.join(d, "svm_proba.f64"))
    elif model == "logreg":
        from sklearn.linear_model import LogisticRegression
        x, y, t = load(d)
        clf = LogisticRegression(multi_class="multinomial", C=float(kv.get("C", "1")),
                                 max_iter=int(kv.get("max_iter", "250")), tol=float(kv.get("tol", "1e-4")))
        clf.fit(x.astype(np.float64), y)
        clf.predict_proba(t.astype(np.float64)).astype("<f8").tofile(os.path.join(d, "logreg_proba.f64"))
        open(os.path.join(d, "logreg_iter.txt"), "w").write(str(int(clf.n_iter_[0])))
    elif model == "forest":
        from sklearn.ensemble import RandomForestClassifier
        from sklearn.metrics import balanced_accuracy_score
        out = []
        for f in range(int(kv["folds"])):
            fd = os.path.join(d, "fold%d" % f)
            x, y, t = load(fd)
            ty = np.fromfile(os.path.join(fd, "test_y.i32"), dtype="<i4")
            clf = RandomForestClassifier(n_estimators=int(kv.get("trees", "100")), random_state=0)
            clf.fit(x, y)
            out.append(balanced_accuracy_score(ty, clf.predict(t)))
        open(os.path.join(d, "forest_bacc.txt"), "w").write("\n".join("%.10f" % v for v in out))
    else:
        sys.exit("unknown model " + model)


if __name__ == "__main__":
    main()
