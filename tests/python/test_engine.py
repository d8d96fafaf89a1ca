"""plies.Engine gives the C++ engine's outputs bit for bit, on real
recordings (eFlesh slip, 30 channels) and models trained by the CLI."""
import pydoc
import threading

import numpy as np
import pytest

import plies
from conftest import bits, engine_ref, fixture_file

MODELS = ["knn.plies", "gru.plies"]
EPISODES = [0, 70, 136]


@pytest.fixture(scope="module")
def data():
    return plies.read_dataset(fixture_file("slip.h5"))


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("episode", EPISODES)
def test_push_and_predict_equal_cpp_engine_bit_for_bit(model, episode, data, tmp_path):
    path = fixture_file(model)
    ref_labels, ref_proba = engine_ref(path, fixture_file("slip.h5"), episode, tmp_path)
    x = data.episode(episode)
    assert len(ref_labels) == len(x) == 300
    eng = plies.Engine(path)
    assert eng.channels == 30 and eng.classes == ref_proba.shape[1] == 2
    assert eng.kind == model.split(".")[0]

    eng.reset()
    pushed = [eng.push(r) for r in x]
    assert [lab for lab, _ in pushed] == ref_labels.tolist()
    assert np.array_equal(bits(np.stack([p for _, p in pushed])), bits(ref_proba))

    labels, proba = eng.predict(x)  # float32 C-contiguous: read in place
    assert labels.dtype == np.int32 and proba.dtype == np.float32 and proba.shape == (300, 2)
    assert np.array_equal(labels, ref_labels)
    assert np.array_equal(bits(proba), bits(ref_proba))

    # float64 and a Fortran-ordered copy are converted; float32 -> float64 -> float32 is exact.
    for converted in (x.astype(np.float64), np.asfortranarray(x)):
        l2, p2 = eng.predict(converted)
        assert np.array_equal(l2, ref_labels) and np.array_equal(bits(p2), bits(ref_proba))

    out = np.empty(eng.classes, np.float32)
    eng.reset()
    for t, r in enumerate(x):
        assert eng.push_into(r, out) == ref_labels[t]
        assert np.array_equal(bits(out), bits(ref_proba[t]))


def test_knn_labels_equal_plies_predict(data):
    """The CLI's predict (the CV runner's predictor path) and the engine agree on every reading."""
    csv = np.genfromtxt(fixture_file("knn_predict.csv"), delimiter=",", names=True)
    eng = plies.Engine(fixture_file("knn.plies"))
    labels, proba = eng.predict(data.readings)  # kNN: each reading on its own, so one pass serves all episodes
    assert len(csv) == data.num_readings
    assert np.array_equal(labels, csv["predicted"].astype(np.int32))
    p_cols = [n for n in csv.dtype.names if n.startswith("p_")]
    np.testing.assert_allclose(proba, np.stack([csv[c] for c in p_cols], axis=1), rtol=1e-5, atol=1e-6)


def test_bad_reading_gives_invalid_and_leaves_state(data):
    eng = plies.Engine(fixture_file("gru.plies"))
    x = data.episode(5)
    ref_labels, ref_proba = eng.predict(x)
    eng.reset()
    for t, r in enumerate(x):
        if t == 100:  # a garbled frame in the middle: invalid, state untouched
            bad = r.copy()
            bad[3] = np.nan
            label, proba = eng.push(bad)
            assert label == -1 and np.isnan(proba).all()
        label, proba = eng.push(r)
        assert label == ref_labels[t] and np.array_equal(bits(proba), bits(ref_proba[t]))


def test_reset_and_state_carry(data):
    eng = plies.Engine(fixture_file("gru.plies"))
    x = data.episode(9)
    full_l, full_p = eng.predict(x)
    eng.predict(x[:120])
    tail_l, tail_p = eng.predict(x[120:], reset=False)  # the recurrent state carries across calls
    assert np.array_equal(bits(tail_p), bits(full_p[120:]))
    eng.push(x[0])
    eng.reset()
    again = eng.predict(x, reset=False)[1]
    assert np.array_equal(bits(again), bits(full_p))


def test_properties_and_help():
    eng = plies.Engine(fixture_file("gru.plies"))
    ds = plies.read_dataset(fixture_file("slip.h5"))
    assert eng.class_names == ds.classes and eng.channel_names == ds.channels
    assert eng.deep and eng.precision == "fp32" and eng.streaming_window == 0
    assert plies.Engine(fixture_file("knn.plies")).deep is False
    text = pydoc.render_doc(plies.Engine, renderer=pydoc.plaintext)
    for needle in ("push(self: plies._engine.Engine, reading: numpy.ndarray[numpy.float32]) -> tuple",
                   "push_into", "predict(self: plies._engine.Engine, readings", "reset", "class_names",
                   "one reading in, one prediction out", "UsageError"):
        assert needle in text, needle


def test_vote_matches_episode_decision(data):
    eng = plies.Engine(fixture_file("knn.plies"))
    labels, proba = eng.predict(data.episode(3))
    vote = plies.Vote(len(labels), eng.classes)
    for lab, p in zip(labels, proba):
        vote.add(int(lab), p)
    assert len(vote) == len(labels)
    counts = np.bincount(labels, minlength=eng.classes)
    assert vote.decide("mode") == int(np.argmax(counts))
    mean_log = np.mean(np.log(np.maximum(proba.astype(np.float64), 1e-4)), axis=0)
    assert vote.decide("log-proba") == int(np.argmax(mean_log))
    assert vote.decide("last") == labels[-1]
    with pytest.raises(ValueError, match="not one of mode, log-proba"):
        vote.decide("median")


def test_engine_in_use_by_predict_refuses_other_threads(data):
    """predict releases the GIL; a push into the same engine meanwhile is refused, not a data race."""
    eng = plies.Engine(fixture_file("knn.plies"))
    big = np.tile(data.readings, (8, 1))  # about half a second of kNN pushes
    result = {}
    t = threading.Thread(target=lambda: result.setdefault("p", eng.predict(big)))
    refused = 0
    t.start()
    while t.is_alive():
        try:
            eng.push(data.readings[0])
        except plies.UsageError as e:
            assert "is in use by predict() in another thread" in str(e)
            refused += 1
    t.join()
    assert refused > 0 and result["p"][0].shape == (len(big),)
    assert eng.push(data.readings[0])[0] in (0, 1)  # free again
