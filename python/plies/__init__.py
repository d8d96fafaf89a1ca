"""plies for Python: the real-time engine, the episode vote, the dataset file,
cross-validation and training of plies (a C++ library; this package is a
thin pybind11 adapter over it, docs/python.md).

    import plies
    eng = plies.Engine("gru.plies")
    eng.reset()
    label, proba = eng.push(reading)            # one reading, [channels]
    labels, proba = eng.predict(episode)        # [N, channels] -> [N], [N, classes]

    ds = plies.read_dataset("data.h5")          # ds.readings: float32 [N, C] (a view)
    plies.write_dataset("copy.h5", ds)
    result = plies.cv("knn:k=10,weights=distance", "data.h5", folds=10)
    summary = plies.train("gru", "data.h5", "gru.plies", epochs=5)

Errors raise plies.Error (a RuntimeError: a bad file or bad data) or
plies.UsageError (a ValueError: a bad option, a reading of the wrong width),
each carrying plies' one-line message.
"""

from plies._engine import (  # noqa: F401  (the package's API)
    __version__,
    Dataset,
    Engine,
    Error,
    UsageError,
    Vote,
    default_episode_rule,
    episode_rules,
    read_dataset,
    write_dataset,
)

__all__ = ["__version__", "Engine", "Vote", "Dataset", "read_dataset", "write_dataset", "cv", "train", "Error", "UsageError",
           "episode_rules", "default_episode_rule"]


# cv and train link LibTorch, whose start-up costs 0.5-4 s: plies._train is
# imported on their first use only, so `import plies` for the engine stays fast.
def __getattr__(name):
    if name in ("cv", "train"):
        from plies import _train
        return getattr(_train, name)
    raise AttributeError(f"module 'plies' has no attribute '{name}'")


def __dir__():
    return sorted(list(globals()) + ["cv", "train"])
