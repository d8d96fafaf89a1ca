"""Failures raise Python exceptions carrying plies' one-line message: the
same text the CLI prints for the same mistake."""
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
    with pytest.raises(plies.UsageError, match="unknown option 'epoch'"):
        plies.cv("gru", fixture_file("slip.h5"), folds=2, epoch=3)
