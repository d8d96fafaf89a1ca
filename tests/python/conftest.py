"""Shared helpers of the Python tests (ctest sets the environment:
PYTHONPATH at the built package, PLIES_BIN, PLIES_ENGINE_REF, PLIES_PY_FIXTURE
holding slip.h5 and the models make_models.py trained with the CLI)."""
import os
import subprocess

import numpy as np
import pytest

FIXTURE = os.environ.get("PLIES_PY_FIXTURE", "")
PLIES = os.environ.get("PLIES_BIN", "")


def fixture_file(name):
    path = os.path.join(FIXTURE, name)
    if not os.path.exists(path):
        pytest.fail(f"{path} is missing: run through ctest (the python_fixture_models test makes it)")
    return path


def plies_cli(*args):
    """Runs the real `plies` binary; returns (exit code, stdout, stderr)."""
    r = subprocess.run([PLIES, *map(str, args)], capture_output=True, text=True)
    return r.returncode, r.stdout, r.stderr


def cli_message(stderr):
    """The one-line message of a failed plies command, without its 'plies: [error: ]' prefix."""
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    line = lines[0]
    for prefix in ("plies: error: ", "plies: "):
        if line.startswith(prefix):
            return line[len(prefix):]
    return line


def engine_ref(model, data, episode, tmp_path, precision=None):
    """The C++ engine's labels [n] and proba [n, K] on one episode (tests/python/engine_ref.cpp)."""
    out = tmp_path / f"ref_{os.path.basename(model)}_{episode}.bin"
    args = [os.environ["PLIES_ENGINE_REF"], model, data, str(episode), str(out)] + ([precision] if precision else [])
    subprocess.run(args, check=True)
    raw = out.read_bytes()
    n, k = np.frombuffer(raw[:8], dtype="<i4")
    labels = np.frombuffer(raw[8:8 + 4 * n], dtype="<i4")
    proba = np.frombuffer(raw[8 + 4 * n:], dtype="<f4").reshape(n, k)
    return labels, proba


def bits(a):
    """float32 values as their bit patterns: equality of these is equality bit for bit (NaNs included)."""
    return np.ascontiguousarray(a, dtype=np.float32).view(np.uint32)
