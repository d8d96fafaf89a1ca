"""plies.train and plies.cv run the CLI's library calls: the same model
file and the same scores as `plies train` / `plies cv`, with the GIL
released while they run."""
import json
import os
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


def model_tensors(path):
    """The tensors of a plies model file (safetensors layout) as raw bytes, by name; the seal left out."""
    raw = open(path, "rb").read()
    n = int.from_bytes(raw[:8], "little")
    header = json.loads(raw[8:8 + n])
    body = raw[8 + n:]
    return {k: body[v["data_offsets"][0]:v["data_offsets"][1]]
            for k, v in header.items() if k not in ("__metadata__", "__checksum__")}


def test_train_resnet18_equals_the_cli(tmp_path):
    cam = fixture_file("cam.h5")
    out = tmp_path / "resnet18.plies"
    r = plies.train("resnet18", cam, str(out), train_frac=0.75, epochs=1, threads=1)
    assert r["image"] is True and r["deep"] is True and r["simulated"] is True
    assert r["weights_source"] == "from scratch" and r["training"]["epochs_run"] == 1
    assert r["held_out"]["sample"] == "frame" and 0.0 <= r["held_out"]["reading_balanced_accuracy"] <= 1.0
    # Same seed, same thread: every weight bit for bit as make_models.py's `plies train --model resnet18`.
    cli = model_tensors(fixture_file("resnet18.plies"))
    assert len(cli) > 100 and model_tensors(out) == cli
    # From an in-memory Dataset (its frames came with it): the same model.
    out2 = tmp_path / "resnet18_mem.plies"
    r2 = plies.train("resnet18", plies.read_dataset(cam), str(out2), train_frac=0.75, epochs=1, threads=1)
    assert r2["held_out"] == r["held_out"] and model_tensors(out2) == cli


def test_cv_resnet18_equals_plies_cv_json(tmp_path):
    cam = fixture_file("cam.h5")
    j = tmp_path / "cv.json"
    code, _, err = plies_cli("cv", "--model", "resnet18:input=16", cam, "--folds", "2", "--scheme",
                             "stratified-group-kfold", "--epochs", "1", "--threads", "1", "--json", j)
    assert code == 0, err
    cli = json.loads(j.read_text())
    py = plies.cv("resnet18:input=16", cam, folds=2, scheme="stratified-group-kfold", epochs=1, threads=1)
    assert py["sample"] == cli["sample"] == "frame"
    assert py["reading"] == cli["reading"] and py["episode"] == cli["episode"]


def test_resnet18_options_are_checked(tmp_path):
    cam = fixture_file("cam.h5")
    out = str(tmp_path / "x.plies")
    for call, message in [
        (lambda: plies.train("resnet18", cam, out, window=3),
         "'window' does not apply to resnet18 (an image model); its options are: batch, epochs, lr, patience, "
         "val_frac, weights, checkpoint, metrics, resume"),
        (lambda: plies.cv("resnet18", cam, folds=2, aug_noise=0.1),
         "'aug_noise' does not apply to resnet18 (an image model); its options are: batch, epochs, lr, patience, "
         "val_frac, weights"),
        (lambda: plies.train("gru", cam, out, weights=cam),
         "weights is for resnet18 (torchvision weights); gru has none to load"),
        (lambda: plies.train("resnet18", cam, out, batch=0), None),
    ]:
        try:
            call()
        except plies.UsageError as e:
            assert message is None or str(e) == message, str(e)
        else:
            raise AssertionError("no UsageError")
    slip = fixture_file("slip.h5")
    try:
        plies.train("resnet18", slip, out)
    except plies.Error as e:
        assert str(e) == f"{slip}: no camera frames (plies simulate --camera, or import --frames)", str(e)
    else:
        raise AssertionError("no plies.Error")
    assert not os.path.exists(out)


def test_options_are_refused_where_the_cli_refuses_them(tmp_path):
    slip = fixture_file("slip.h5")
    out = tmp_path / "x.plies"
    for call, message in [
        # A training option given to a classical model was accepted and ignored.
        (lambda: plies.train("knn", slip, out, epochs=1),
         "epochs does not apply to knn (a classical model: its SPEC holds its parameters, e.g. knn:k=10)"),
        (lambda: plies.cv("knn", slip, folds=2, scheme="group-kfold", window=5),
         "window does not apply to knn (a classical model: its SPEC holds its parameters, e.g. knn:k=10)"),
        (lambda: plies.train("gru:hidden=4", slip, out, epochs=1, resume=True),
         "resume=True needs checkpoint=FILE to resume from"),
        (lambda: plies.train("knn", slip, out, threads=-1), "threads must be in 0..1024, not -1"),
        # A value of another type: the keyword and what it takes (it was pybind11's "Unable to cast").
        (lambda: plies.train("gru:hidden=4", slip, out, epochs=1.5), "epochs takes a whole number, not 1.5"),
        (lambda: plies.train("gru:hidden=4", slip, out, checkpoint=3), "checkpoint takes a path (str or os.PathLike), not 3"),
        (lambda: plies.train("knn", slip, 7), "output takes a path (str or os.PathLike), not 7"),
        (lambda: plies.train("knn", slip, out, epochs=1.5),
         "epochs does not apply to knn (a classical model: its SPEC holds its parameters, e.g. knn:k=10)"),
        (lambda: plies.train("gru:hidden=4", slip, out, balanced=None), "balanced takes True or False, not None"),
        # Messages name the keyword as Python spells it, not the CLI's flag.
        (lambda: plies.train("gru:hidden=4", slip, out, val_frac=1.5), "val_frac must be in [0, 1), not 1.5"),
        (lambda: plies.cv("knn", slip, folds=1, scheme="group-kfold"), "folds must be at least 2 for group-kfold"),
        (lambda: plies.cv("knn", slip, train_frac=2.0), "train_frac must be in (0, 1), got 2"),
        (lambda: plies.cv("knn", slip, vote=0), "vote must be 1..16777216 predictions, not 0"),
        (lambda: plies.train("knn", slip, out, group_column="nope"),
         "group_column 'nope': no such per-episode column (known: episode, file)"),
        (lambda: plies.train("gru:hidden=4", slip, out, epochs=0), "epochs must be at least 1, not 0"),
    ]:
        try:
            call()
        except plies.UsageError as e:
            assert str(e) == message, str(e)
        else:
            raise AssertionError("no UsageError: " + message)
    assert not out.exists()
    # os.PathLike for the output, as for the data (it was a TypeError).
    r = plies.train("knn", slip, out)
    assert r["output"] == str(out) and out.exists()


def test_the_model_file_records_episodes_left_out(tmp_path):
    # train_split drops an episode with no labelled reading before the trainer: the file says so too.
    ds = plies.read_dataset(fixture_file("slip.h5"))
    rl = np.asarray(ds.reading_labels) if ds.reading_labels is not None else np.repeat(
        np.asarray(ds.labels), np.diff(np.asarray(ds.episode_offsets)))
    rl = rl.astype(np.int32).copy()
    off = np.asarray(ds.episode_offsets)
    rl[off[3]:off[4]] = -1
    d = plies.Dataset(np.asarray(ds.readings), off, np.asarray(ds.labels), ds.classes, ds.channels, ds.rate_hz,
                      reading_labels=rl, source=ds.source)
    r = plies.train("gru:hidden=4,rnn=1", d, tmp_path / "g.plies", train_frac=1.0, epochs=1, threads=1)
    assert r["unlabelled_episodes"] == [3] and r["training"]["episodes_left_out"] == [3]
    assert r["training"]["val_grouped_by"] == "episode"
    plies.write_dataset(tmp_path / "u.h5", d)
    code, _, err = plies_cli("train", "--model", "gru:hidden=4,rnn=1", tmp_path / "u.h5", "--train-frac", "1",
                             "--epochs", "1", "--threads", "1", "-o", tmp_path / "c.plies")
    assert code == 0 and "left out 1 of 137 episodes (no labelled reading): 3" in err, err
    raw = (tmp_path / "c.plies").read_bytes()
    header = json.loads(raw[8:8 + int.from_bytes(raw[:8], "little")])
    assert json.loads(header["__metadata__"]["config"])["training"]["episodes_left_out"] == [3]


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
    assert mem["reading"] == cli["reading"] and mem["data"] == data  # the file the Dataset was read from
    # vote=M is --vote M: episodes decided over their last M labelled predictions.
    code, _, err = plies_cli("cv", "--model", "knn:k=5", data, "--folds", "3", "--scheme", "group-kfold",
                             "--rule", "mode", "--vote", "20", "--json", j)
    assert code == 0, err
    cli = json.loads(j.read_text())
    py = plies.cv("knn:k=5", data, folds=3, scheme="group-kfold", rule="mode", vote=20)
    assert py["episode"] == cli["episode"] and py["episode"]["vote"] == 20
    assert strip(py["per_fold"]) == strip(cli["per_fold"])


def test_cv_deep_runs():
    r = plies.cv("gru:hidden=16,rnn=1", fixture_file("slip.h5"), folds=2, scheme="group-kfold", epochs=1, threads=1,
                 vote=40)
    assert r["folds"] == 2 and r["episode"]["vote"] == 40 and 0.0 <= r["reading"]["balanced_accuracy"]["mean"] <= 1.0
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


def test_ctrl_c_stops_train_and_cv_and_writes_nothing(tmp_path):
    """SIGINT during plies.train (and cv) raises KeyboardInterrupt at the next
    batch, fold or tree and writes no model: Python's own handler had waited
    for the call to end (a Ctrl-C at 6 s landed at 132 s, the file written)."""
    import signal
    import subprocess
    import sys
    out = tmp_path / "stopped.plies"
    script = f"""
import sys, plies
plies.cv  # LibTorch's start-up before the clock
for call in ("train", "cv"):
    print("started", call, flush=True)
    try:
        if call == "train":
            plies.train("gru:hidden=64,rnn=2", {fixture_file("slip.h5")!r}, {str(out)!r}, epochs=500, threads=1)
        else:
            plies.cv("gru:hidden=64,rnn=2", {fixture_file("slip.h5")!r}, folds=5, epochs=500, threads=1)
        print("finished", call, flush=True)
    except KeyboardInterrupt:
        print("interrupted", call, flush=True)
"""
    p = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    seen = []
    for call in ("train", "cv"):
        assert p.stdout.readline().split() == ["started", call]
        time.sleep(1.5)  # inside the training loop
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        line = p.stdout.readline().split()
        seen.append((line, time.monotonic() - t0))
    p.wait(timeout=60)
    assert [s[0] for s in seen] == [["interrupted", "train"], ["interrupted", "cv"]], (seen, p.stderr.read())
    assert all(s[1] < 20 for s in seen), seen  # one batch of a 2x64 GRU is milliseconds; 20 s for a loaded machine
    assert not out.exists()
    assert p.returncode == 0


def test_train_refuses_to_write_over_the_dataset_it_was_given(tmp_path):
    """A Dataset read from a file names that file: output= the same path is
    refused, as the CLI refuses it (the model had replaced the dataset)."""
    import shutil
    path = tmp_path / "mine.h5"
    shutil.copy(fixture_file("slip.h5"), path)
    before = path.read_bytes()
    ds = plies.read_dataset(str(path))
    try:
        plies.train("knn", ds, str(path))
        assert False, "expected plies.UsageError"
    except plies.UsageError as e:
        assert "is an input of this command" in str(e), str(e)
    assert path.read_bytes() == before
    # cv's result names the file the Dataset came from.
    assert plies.cv("knn:k=5", ds, folds=2, scheme="group-kfold")["data"] == str(path)
