"""A dataset written from Python reads in plies (`plies info`) and in h5py,
and plies.read_dataset gives back what was written (views, no copies)."""
import json

import h5py
import numpy as np
import pytest

import plies
from conftest import fixture_file, plies_cli


def small_arrays():
    rng = np.random.default_rng(7)
    lengths = [5, 8, 3, 6]
    n = sum(lengths)
    offsets = np.concatenate([[0], np.cumsum(lengths)]).astype(np.int64)
    return dict(
        readings=rng.normal(size=(n, 3)),  # float64: converted to the file's float32
        episode_offsets=offsets,
        labels=np.array([0, 1, 2, 1], np.int32),
        classes=["0 layers", "1 layer", "2 layers"],
        channels=["bx", "by", "bz"],
        rate_hz=400.0,
        timestamps=np.concatenate([np.arange(m) / 400.0 for m in lengths]),
        reading_labels=np.concatenate([[-1] + [lab] * (m - 1) for lab, m in zip([0, 1, 2, 1], lengths)]).astype(np.int32),
        groups=np.array([0, 0, 1, 1], np.int64),
        episode_meta={"cloth": ["gray", "gray", "white", "white"], "force": np.array([1.5, 2.0, 2.5, 3.0])},
        source="python test",
    )


def test_written_from_python_reads_in_plies_and_h5py(tmp_path):
    a = small_arrays()
    path = tmp_path / "py.h5"
    plies.write_dataset(str(path), **a)

    code, out, err = plies_cli("info", path, "--json")
    assert code == 0, err
    info = json.loads(out)
    assert info["episodes"] == 4 and info["readings"] == 22 and info["channels"] == 3 and info["rate_hz"] == 400.0
    assert [c["name"] for c in info["classes"]] == a["classes"]
    assert [c["episodes"] for c in info["classes"]] == [1, 2, 1]
    assert info["labelled_readings"] == 18  # the first reading of each episode is unlabelled
    assert info["has_timestamps"] and info["has_reading_labels"] and info["has_groups"]
    assert {(m["name"], m["numeric"]) for m in info["metadata"]} == {("cloth", False), ("force", True)}

    with h5py.File(path, "r") as f:
        assert f["readings"].dtype == np.float32 and f["readings"].shape == (22, 3)
        np.testing.assert_array_equal(f["readings"][()], a["readings"].astype(np.float32))
        np.testing.assert_array_equal(f["episode_offsets"][()], a["episode_offsets"])
        np.testing.assert_array_equal(f["labels"][()], a["labels"])
        decode = lambda v: [s.decode() if isinstance(s, bytes) else s for s in v]
        assert decode(f.attrs["classes"]) == a["classes"]
        assert decode(f.attrs["channels"]) == a["channels"]
        assert float(f.attrs["rate_hz"]) == 400.0

    ds = plies.read_dataset(str(path))
    np.testing.assert_array_equal(ds.readings, a["readings"].astype(np.float32))
    np.testing.assert_array_equal(ds.episode_offsets, a["episode_offsets"])
    np.testing.assert_array_equal(ds.labels, a["labels"])
    np.testing.assert_array_equal(ds.timestamps, a["timestamps"])
    np.testing.assert_array_equal(ds.reading_labels, a["reading_labels"])
    np.testing.assert_array_equal(ds.groups, a["groups"])
    assert ds.episode_meta["cloth"] == a["episode_meta"]["cloth"]
    np.testing.assert_array_equal(ds.episode_meta["force"], a["episode_meta"]["force"])
    assert ds.classes == a["classes"] and ds.channels == a["channels"] and ds.source == "python test"


def test_real_dataset_views_and_round_trip(tmp_path):
    src = fixture_file("slip.h5")
    ds = plies.read_dataset(src)
    assert ds.readings.shape == (137 * 300, 30) and ds.readings.dtype == np.float32
    assert ds.num_episodes == 137 and len(ds.episode_offsets) == 138
    # Views of the loaded data, owned by the Dataset, read-only.
    assert np.shares_memory(ds.episode(3), ds.readings)
    assert not any(a.flags.writeable for a in (ds.readings, ds.episode(0), ds.episode_offsets, ds.labels))
    np.testing.assert_array_equal(ds.episode(-1), ds.readings[ds.episode_offsets[-2]:])
    with pytest.raises(ValueError):
        ds.readings[0, 0] = 1.0
    readings = ds.readings
    del ds  # the view keeps its Dataset alive
    assert float(readings.sum(dtype=np.float64)) == pytest.approx(float(np.asarray(readings, np.float64).sum()))

    ds = plies.read_dataset(src)
    copy = tmp_path / "copy.h5"
    plies.write_dataset(str(copy), ds)
    with h5py.File(src, "r") as a, h5py.File(copy, "r") as b:
        for name in ("readings", "episode_offsets", "labels"):
            np.testing.assert_array_equal(a[name][()], b[name][()])
    assert plies_cli("info", copy)[0] == 0


def test_grasp_is_the_labelled_segment(tmp_path):
    """ds.grasp(e): from the first labelled reading to the last, what evaluate and predict stream."""
    a = small_arrays()
    rl = a["reading_labels"].copy()
    rl[5 + 4] = -1  # episode 1: a gap inside stays in (its onset is reading 1, its end reading 7)
    rl[5 + 7] = -1  # ... and an unlabelled tail is cut: the segment ends at reading 6
    rl[13:16] = -1  # episode 2: nothing labelled
    a["reading_labels"] = rl
    plies.write_dataset(str(tmp_path / "g.h5"), **a)
    ds = plies.read_dataset(str(tmp_path / "g.h5"))
    np.testing.assert_array_equal(ds.grasp(0), ds.episode(0)[1:])
    np.testing.assert_array_equal(ds.grasp(1), ds.episode(1)[1:7])
    assert ds.grasp(2).shape == (0, 3)
    np.testing.assert_array_equal(ds.grasp(-1), ds.episode(3)[1:])
    assert np.shares_memory(ds.grasp(3), ds.readings) and not ds.grasp(3).flags.writeable
    with pytest.raises(IndexError):
        ds.grasp(4)
    # grasp_labels(e): each grasp reading's label, -1 for the gap inside it (pushed, not voted).
    y1 = ds.labels[1]
    np.testing.assert_array_equal(ds.grasp_labels(1), [y1, y1, y1, -1, y1, y1])
    assert ds.grasp_labels(2).shape == (0,)
    assert len(ds.grasp_labels(0)) == len(ds.grasp(0)) and (ds.grasp_labels(0) == ds.labels[0]).all()
    # Without stored reading labels every reading has its episode's.
    b = small_arrays()
    del b["reading_labels"]
    whole = plies.Dataset(**b)
    np.testing.assert_array_equal(whole.grasp_labels(2), np.full(len(whole.episode(2)), whole.labels[2]))


def test_dataset_is_checked_as_plies_checks_it():
    a = small_arrays()
    a["labels"] = np.array([0, 1, 5, 1], np.int32)
    with pytest.raises(plies.Error, match=r"^plies.Dataset: episode 2 has label 5, expected 0..2$"):
        plies.Dataset(**a)
    a = small_arrays()
    a["readings"] = a["readings"][:, :2]
    with pytest.raises(ValueError, match=r"readings: expected an array \[N, 3\].*shape \(22, 2\)"):
        plies.Dataset(**a)
    # Whole rows but offsets that end elsewhere: the offsets are named (it said "66 values, expected 21 x 3").
    a = small_arrays()
    a["episode_offsets"] = a["episode_offsets"].copy()
    a["episode_offsets"][-1] -= 1
    with pytest.raises(plies.Error, match=r"readings hold 22 rows, but episode_offsets end at 21 \(the last offset"):
        plies.Dataset(**a)
