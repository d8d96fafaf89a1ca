"""CTest fixture of the Python tests: imports the real eFlesh slip recordings
and trains a classical and a deep model with the real `plies` CLI, so that
the tests compare the module against what the project itself produces.

    make_models.py OUTDIR     (PLIES_BIN, PLIES_DATA_DIR from the environment)

OUTDIR is emptied first: every run trains afresh, never on a stale model.
"""
import os
import shutil
import subprocess
import sys
import time


def run(*args):
    t0 = time.monotonic()
    r = subprocess.run([os.environ["PLIES_BIN"], *args], capture_output=True, text=True)
    print(f"$ plies {' '.join(args)}  ({time.monotonic() - t0:.1f} s)\n{r.stdout}{r.stderr}", flush=True)
    if r.returncode != 0:
        sys.exit(f"make_models: plies {args[0]} failed with exit code {r.returncode}")


def main():
    out = sys.argv[1]
    shutil.rmtree(out, ignore_errors=True)
    os.makedirs(out)
    slip = os.path.join(os.environ["PLIES_DATA_DIR"], "eflesh", "slip")
    data = os.path.join(out, "slip.h5")
    run("import", "csv", slip, "--labels", os.path.join(slip, "labels.csv"), "--label-column", "slip", "-o", data)
    run("train", "--model", "knn:k=5", data, "--train-frac", "0.8", "-o", os.path.join(out, "knn.plies"))
    # A small GRU for a few epochs: the tests compare outputs, not accuracy.
    run("train", "--model", "gru:hidden=32,rnn=1", data, "--train-frac", "0.8", "--epochs", "2", "--threads", "1",
        "-o", os.path.join(out, "gru.plies"))
    # The image baseline on a small simulated camera set (32 x 24 frames), one epoch on one thread.
    cam = os.path.join(out, "cam.h5")
    run("simulate", "--camera", "--camera-width", "32", "--episodes-per-class", "4", "--seed", "3", "-o", cam)
    run("train", "--model", "resnet18", cam, "--train-frac", "0.75", "--epochs", "1", "--threads", "1",
        "-o", os.path.join(out, "resnet18.plies"))
    # What `plies predict` writes, for a cross-check of the labels (it prints 6 significant digits).
    run("predict", os.path.join(out, "knn.plies"), data, "-o", os.path.join(out, "knn_predict.csv"))


if __name__ == "__main__":
    main()
