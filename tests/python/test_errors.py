"""Failures raise Python exceptions carrying plies' one-line message: the
same text the CLI prints for the same mistake."""
import os

import numpy as np
import pytest

import plies
from conftest import cli_message, fixture_file, plies_cli


def one_line(e):
    msg = str(e.value)
    assert msg and "\n" not in msg
    return msg


def test_exception_classes():
    assert issubclass(plies.Error, RuntimeError) and issubclass(plies.UsageError, ValueError)


def test_missing_model_file_names_it_like_the_cli(tmp_path):
    missing = str(tmp_path / "no_such_model.plies")
    with pytest.raises(plies.Error) as e:
        plies.Engine(missing)
    msg = one_line(e)
    assert missing in msg
    code, _, err = plies_cli("run", "--model", missing, "--replay", fixture_file("slip.h5"))
    assert code == 1 and cli_message(err) == msg


def test_not_a_model_file(tmp_path):
    bad = tmp_path / "bad.plies"
    bad.write_text("this is not a model\n")
    with pytest.raises(plies.Error) as e:
        plies.Engine(str(bad))
    assert str(bad) in one_line(e)


def test_missing_dataset_like_plies_info(tmp_path):
    missing = str(tmp_path / "none.h5")
    with pytest.raises(plies.Error) as e:
        plies.read_dataset(missing)
    code, _, err = plies_cli("info", missing)
    assert code == 1 and cli_message(err) == one_line(e)


def test_wrong_width_raises_value_error():
    eng = plies.Engine(fixture_file("knn.plies"))
    model = fixture_file("knn.plies")
    with pytest.raises(plies.UsageError) as e:
        eng.push(np.zeros(29, np.float32))
    assert one_line(e) == f"plies.Engine.push: a reading of 29 values, the model {model} expects 30 channels"
    with pytest.raises(ValueError, match="a reading of 31 values"):
        eng.push([0.0] * 31)
    with pytest.raises(ValueError, match=r"expected readings \[N, 30\], got 2-D with 15 columns"):
        eng.predict(np.zeros((10, 15), np.float32))
    with pytest.raises(ValueError, match="out holds 3 values"):
        eng.push_into(np.zeros(30, np.float32), np.zeros(3, np.float32))
    with pytest.raises(TypeError):
        eng.push_into(np.zeros(30, np.float32), np.zeros(2, np.float64))  # `out` is never converted
    with pytest.raises(TypeError):
        eng.push("thirty numbers")
    # The refused pushes left the engine usable.
    assert eng.push(np.zeros(30, np.float32))[0] in (0, 1)


def test_bad_precision_and_spec_like_the_cli():
    with pytest.raises(ValueError, match="precision: 'fp8' is not one of fp32, bf16, int8"):
        plies.Engine(fixture_file("gru.plies"), precision="fp8")
    with pytest.raises(plies.UsageError) as e:
        plies.train("knn:k=0", fixture_file("slip.h5"), "unused.plies")
    code, _, err = plies_cli("train", "--model", "knn:k=0", fixture_file("slip.h5"), "-o", "unused.plies")
    assert code == 2 and cli_message(err) == one_line(e)
    with pytest.raises(plies.UsageError, match="unknown option 'epoch': not an argument of this function"):
        plies.cv("gru", fixture_file("slip.h5"), folds=2, epoch=3)


def test_a_path_that_is_not_a_file_is_named_as_such(tmp_path):
    # A directory's size reads as 2^63 and a FIFO blocks its reader: both are
    # refused before they are opened, with the CLI's message.
    with pytest.raises(plies.Error) as e:
        plies.Engine(str(tmp_path))
    assert one_line(e) == f"{tmp_path}: is a directory, not a model file"
    code, _, err = plies_cli("evaluate", tmp_path, fixture_file("slip.h5"))
    assert code == 1 and cli_message(err) == str(e.value)
    fifo = tmp_path / "model.plies"
    os.mkfifo(fifo)
    with pytest.raises(plies.Error, match=r"not a regular file \(a FIFO, socket or device\), not a model file$"):
        plies.Engine(fifo)  # os.PathLike is a path too
    with pytest.raises(plies.Error, match=r"is a directory, not a dataset file$"):
        plies.read_dataset(tmp_path)


def test_readings_and_probabilities_are_numbers_of_the_right_shape():
    eng = plies.Engine(fixture_file("knn.plies"))
    r = np.zeros(30, np.float32)
    with pytest.raises(TypeError, match="expected an array of numbers"):
        eng.push(["100"] * 30)  # NumPy would parse the strings
    with pytest.raises(TypeError, match="expected an array of numbers"):
        eng.push(None)
    with pytest.raises(plies.UsageError, match="reading must be 1-D, got 2-D"):
        eng.push(r.reshape(5, 6))
    with pytest.raises(plies.UsageError, match="out must be 1-D, got 2-D"):
        eng.push_into(r, np.empty((1, 2), np.float32))
    out = np.zeros(2, np.float32)
    out.setflags(write=False)
    with pytest.raises(plies.UsageError, match="^plies.Engine.push_into: out is read-only$"):
        eng.push_into(r, out)
    assert not out.any()
    v = plies.Vote(4, 2)
    with pytest.raises(TypeError):
        v.add(0, ["0.5", "0.5"])
    with pytest.raises(plies.UsageError, match="proba must be 1-D"):
        v.add(0, np.full((1, 2), 0.5, np.float32))
    assert len(v) == 0


def test_vote_sizes_and_nan_probabilities():
    for m, k in [(0, 4), (4, 0), (4, 33), (2**40, 4)]:
        with pytest.raises(plies.UsageError) as e:
            plies.Vote(m, k)
        assert one_line(e) == f"plies.Vote: M must be 1..16777216 and K 1..32, not {m} and {k}"
    v = plies.Vote(5, 3)
    assert v.add(1, [0.2, 0.7, 0.1])
    for bad in ([np.nan, 0.1, 0.8], [np.inf, 0.0, 0.0], [-0.5, 0.75, 0.75]):
        assert not v.add(0, bad), bad  # refused: it would decide mean-proba while held
    assert len(v) == 1 and v.decide("mean-proba") == 1 and v.decide("log-proba") == 1
    # The label is an integer class id: True would have counted as class 1.
    for bad in (True, 1.0, "1", None):
        with pytest.raises(TypeError, match=r"^plies.Vote.add: label must be an integer class id \(-1: none\), not "):
            v.add(bad, [0.2, 0.7, 0.1])
    assert v.add(np.int64(2), [0.1, 0.1, 0.8]) and v.decide("last") == 2
    assert not v.add(-1, [0.1, 0.1, 0.8]) and not v.add(3, [0.1, 0.1, 0.8]) and not v.add(2**70, [0.1, 0.1, 0.8])
    assert len(v) == 2


def test_reduced_precision_is_for_deep_models_only_like_plies_run():
    # It was accepted and ignored for a classical model; `plies run --precision int8` refuses it.
    with pytest.raises(plies.UsageError, match=r"^precision int8: .*knn.plies is a knn model, which runs exactly"):
        plies.Engine(fixture_file("knn.plies"), precision="int8")
    assert plies.Engine(fixture_file("knn.plies"), precision="fp32").precision == "fp32"
    assert plies.Engine(fixture_file("gru.plies"), precision="int8").precision == "int8"
    with pytest.raises(plies.UsageError, match="precision: 'i8' is not one of fp32, bf16, int8"):
        plies.Engine(fixture_file("gru.plies"), precision="i8")


def test_dataset_labels_must_be_integers_and_meta_columns_one_kind(tmp_path):
    from test_dataset import small_arrays

    a = small_arrays()
    a["labels"] = np.array([0.5, 1.7, 2.0, 1.0])
    with pytest.raises(plies.UsageError, match=r"^labels: expected integers, got an array of dtype float64$"):
        plies.write_dataset(tmp_path / "x.h5", **a)
    a = small_arrays()
    a["episode_meta"] = {"cloth": ["gray", 1.0, "white", "white"]}
    with pytest.raises(plies.UsageError, match=r"^episode_meta\['cloth'\]: entry 1 is 1.0, but the column holds text"):
        plies.Dataset(**a)
    a["episode_meta"] = {"cloth": 5}
    with pytest.raises(plies.UsageError, match="one entry per episode"):
        plies.Dataset(**a)
    assert not (tmp_path / "x.h5").exists()
    # Integers past the file's int32 labels wrapped to valid ones (2**32 + 1 read as 1).
    a = small_arrays()
    a["labels"] = np.array([0, 2**32 + 1, 2, 1])
    with pytest.raises(plies.UsageError, match=r"^labels: 4294967297 does not fit a 32-bit integer$"):
        plies.Dataset(**a)
    a = small_arrays()
    a["reading_labels"] = np.full(22, -(2**40))
    with pytest.raises(plies.UsageError, match=r"^reading_labels: -1099511627776 does not fit a 32-bit integer$"):
        plies.Dataset(**a)
    a = small_arrays()
    for big in (2**64 - 1, 2**63):  # 2**63 passed a float comparison and wrapped to -2**63
        a["groups"] = np.array([0, big, 1, 1], np.uint64)
        with pytest.raises(plies.UsageError, match=rf"^groups: {big} does not fit a 64-bit integer$"):
            plies.Dataset(**a)
    # A float64 value past float32's range is named as too large, not as NaN or Inf (the cast made it Inf).
    a = small_arrays()
    a["readings"] = a["readings"].astype(np.float64)
    a["readings"][5, 1] = -1e300
    with pytest.raises(plies.UsageError, match=r"^readings: row 5 channel by: -1e\+300 is too large for a 32-bit "
                                               r"float reading \(at most 3.4e38 in magnitude\)$"):
        plies.Dataset(**a)
    a["readings"][5, 1] = np.inf  # a real Inf is still called one
    with pytest.raises(plies.Error, match=r"reading 5 channel by is not finite$"):
        plies.Dataset(**a)
    # Time runs forward within an episode; a metadata column has a name.
    a = small_arrays()
    a["timestamps"][2], a["timestamps"][3] = 0.5, 0.25
    with pytest.raises(plies.Error, match=r"timestamp 3 \(0.25 s\) is before the one before it \(0.5 s\) in episode 0"):
        plies.Dataset(**a)
    a = small_arrays()
    a["episode_meta"] = {"": [1.0, 2.0, 3.0, 4.0]}
    with pytest.raises(plies.Error, match=r"metadata column 0 is named '' \(a name must be non-empty, not '\.', "
                                          r"and hold no '/'\)"):
        plies.Dataset(**a)
    # A NumPy text column is text, as a list of str is.
    a = small_arrays()
    a["episode_meta"] = {"cloth": np.array(["gray", "gray", "white", "white"]), "n": np.array([1, 2, 3, 4])}
    assert plies.Dataset(**a).episode_meta["cloth"] == ["gray", "gray", "white", "white"]
    a = small_arrays()
    plies.write_dataset(tmp_path / "ok.h5", **a)  # os.PathLike
    assert plies.read_dataset(tmp_path / "ok.h5").labels.tolist() == [0, 1, 2, 1]


def test_data_of_another_type_and_the_version_are_named():
    """data= neither a file name nor a Dataset is a TypeError naming the
    argument (pybind had said "Unable to cast Python instance to C++ type");
    __version__ is the project's, as `plies --version` prints it."""
    for bad in (5, np.zeros((10, 4))):
        with pytest.raises(TypeError, match=r"^data takes a dataset file name \(str or os.PathLike\) or a plies.Dataset, not "):
            plies.train("knn", bad, "never.plies")
    assert not os.path.exists("never.plies")
    code, out, _ = plies_cli("--version")
    assert code == 0 and out.split() == ["plies", plies.__version__]
    assert repr(plies.Vote(5, 3)) == "<plies.Vote 0 of the last 5 predictions, 3 classes>"


def test_named_arguments_of_the_wrong_type_are_named():
    """train's and cv's own arguments of the wrong type get the keyword
    options' one line (they had got pybind's overload list), before any
    data is read; their signatures are in the docstrings."""
    slip = fixture_file("slip.h5")
    for kw, msg in [({"seed": -1}, "seed takes a whole number in 0..2^64-1, not -1"),
                    ({"seed": 1.5}, "seed takes a whole number in 0..2^64-1, not 1.5"),
                    ({"seed": True}, "seed takes a whole number in 0..2^64-1, not True"),
                    ({"seed": None}, "seed takes a whole number in 0..2^64-1, not None"),
                    ({"train_frac": "x"}, "train_frac takes a number, not 'x'"),
                    ({"group_column": 3}, "group_column takes a str, not 3"),
                    ({"threads": "2"}, "threads takes a whole number, not '2'"),
                    ({"progress": 1}, "progress takes True or False, not 1")]:
        with pytest.raises(plies.UsageError) as e:
            plies.train("knn", slip, "never.plies", **kw)
        assert one_line(e) == msg, kw
    for kw, msg in [({"folds": "5"}, "folds takes a whole number, not '5'"),
                    ({"folds": -3}, "folds must be in [1, 100000], not -3"),
                    ({"vote": 2.5}, "vote takes a whole number, not 2.5"),
                    ({"rule": None}, "rule takes a str, not None"),
                    ({"scheme": 5}, "scheme takes a str, not 5")]:
        with pytest.raises(plies.UsageError) as e:
            plies.cv("knn", slip, **kw)
        assert one_line(e) == msg, kw
    assert not os.path.exists("never.plies")
    assert plies.train.__doc__.startswith("train(spec: str, data, output, *, train_frac: float = 0.95, seed: int = 0,")
    assert f"rule: str = '{plies.default_episode_rule}'" in plies.cv.__doc__
