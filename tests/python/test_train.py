"""plies.train and plies.cv run the CLI's library calls: the same model
file and the same scores as `plies train` / `plies cv`, with the GIL
released while they run."""
import json
import threading
import time

import numpy as np

import plies
from conftest import bits, fixture_file, plies_cli


def same_outputs(model_a, model_b, ds, episodes=(0, 77)):
    a, b = plies.Engine(model_a), plies.Engine(model_b)
    for e in episodes:
        la, pa = a.predict(ds.episode(e))
        lb, pb = b.predict(ds.episode(e))
        if not (np.array_equal(la, lb) and np.array_equal(bits(pa), bits(pb))):
            return False
    return True


def test_train_knn_writes_the_clis_model(tmp_path):
    ds = plies.read_dataset(fixture_file("slip.h5"))
    out = tmp_path / "knn.plies"
    r = plies.train("knn:k=5", fixture_file("slip.h5"), str(out), train_frac=0.8)
    assert r["spec"] == "knn:k=5" and r["deep"] is False and r["output"] == str(out)
    assert len(r["train_episodes"]) + len(r["test_episodes"]) == 137 and r["unlabelled_episodes"] == []
    assert 0.5 < r["held_out"]["reading_balanced_accuracy"] <= 1.0
    assert same_outputs(str(out), fixture_file("knn.plies"), ds)
    # From an in-memory Dataset: the same split and model.
    out2 = tmp_path / "knn2.plies"
    r2 = plies.train("knn:k=5", ds, str(out2), train_frac=0.8)
    assert r2["train_episodes"] == r["train_episodes"] and r2["held_out"] == r["held_out"]
    assert out2.read_bytes() == out.read_bytes()


def test_train_gru_equals_the_cli(tmp_path):
    ds = plies.read_dataset(fixture_file("slip.h5"))
    out = tmp_path / "gru.plies"
    r = plies.train("gru:hidden=32,rnn=1", fixture_file("slip.h5"), str(out), train_frac=0.8, epochs=2, threads=1)
    assert r["deep"] is True and r["training"]["epochs_run"] == 2
    assert "episode_balanced_accuracy" in r["held_out"]
    # Same seed, same threads: the same weights as make_models.py's `plies train`.
    assert same_outputs(str(out), fixture_file("gru.plies"), ds)


def test_cv_knn_equals_plies_cv_json(tmp_path):
    data = fixture_file("slip.h5")
    j = tmp_path / "cv.json"
    code, _, err = plies_cli("cv", "--model", "knn:k=5", data, "--folds", "3", "--scheme", "group-kfold",
                             "--json", j)
    assert code == 0, err
    cli = json.loads(j.read_text())
    py = plies.cv("knn:k=5", data, folds=3, scheme="group-kfold")
    assert py["folds"] == 3 and py["model"] == "knn:k=5"
    assert py["reading"] == cli["reading"] and py["episode"] == cli["episode"]
    strip = lambda folds: [{k: v for k, v in f.items() if not k.endswith("_seconds")} for f in folds]
    assert strip(py["per_fold"]) == strip(cli["per_fold"])
    mem = plies.cv("knn:k=5", plies.read_dataset(data), folds=3, scheme="group-kfold")
    assert mem["reading"] == cli["reading"] and mem["data"] == ""


def test_cv_deep_runs():
    r = plies.cv("gru:hidden=16,rnn=1", fixture_file("slip.h5"), folds=2, scheme="group-kfold", epochs=1, threads=1)
    assert r["folds"] == 2 and 0.0 <= r["reading"]["balanced_accuracy"]["mean"] <= 1.0
    assert len(r["per_fold"]) == 2 and all(f["test_episodes"] > 0 for f in r["per_fold"])


def test_cv_releases_the_gil():
    """While cv runs in a thread, this thread keeps running Python: the
    longest pause it sees is far below cv's run time (with the GIL held it
    would be about all of it)."""
    data = plies.read_dataset(fixture_file("slip.h5"))
    cv = plies.cv  # imports plies._train (LibTorch's start-up holds the GIL) before timing
    done = {}

    def work():
        t0 = time.monotonic()
        done["r"] = cv("knn:k=5", data, folds=20, threads=1)
        done["seconds"] = time.monotonic() - t0

    t = threading.Thread(target=work)
    longest, last, spins = 0.0, time.monotonic(), 0
    t.start()
    while t.is_alive():
        now = time.monotonic()
        longest = max(longest, now - last)
        last = now
        spins += 1
    t.join()
    assert done["r"]["folds"] == 20
    assert done["seconds"] > 0.3, "cv ran too briefly to tell"
    # Measured: about 0.6 of the run with the GIL held (json.loads of the result
    # holds it too), 0.01-0.05 s with it released.
    assert longest < 0.25 * done["seconds"], (longest, done["seconds"], spins)
