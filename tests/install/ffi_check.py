#!/usr/bin/env python3
"""ffi_check: the installed libplies_infer_c.so through Python's ctypes (tests/install).

    ffi_check.py LIB MODEL EPISODE.csv

What an FFI user writes: no plies Python module, no compiler, only the shared
library and plies_infer.h's functions. It prints what `engine_check MODEL run
EPISODE.csv` prints (one row per reading: index,label,p_0..p_K-1, then
"decision RULE NAME" for each rule over the whole episode), so the two outputs
must be identical. The columns are picked by the model's channel names
(plies_channel_name) from the CSV's header.
"""
import csv
import ctypes
import sys

PLIES_MAX_CLASSES = 32
RULES = ("mode", "log-proba", "mean-proba", "last")  # the order engine_check prints them


def load(path):
    lib = ctypes.CDLL(path)
    c_float_p = ctypes.POINTER(ctypes.c_float)
    for name, res, args in [
        ("plies_open", ctypes.c_void_p, [ctypes.c_char_p]),
        ("plies_close", None, [ctypes.c_void_p]),
        ("plies_last_error", ctypes.c_char_p, []),
        ("plies_channels", ctypes.c_int, [ctypes.c_void_p]),
        ("plies_classes", ctypes.c_int, [ctypes.c_void_p]),
        ("plies_channel_name", ctypes.c_char_p, [ctypes.c_void_p, ctypes.c_int]),
        ("plies_class_name", ctypes.c_char_p, [ctypes.c_void_p, ctypes.c_int]),
        ("plies_reset", None, [ctypes.c_void_p]),
        ("plies_push", ctypes.c_int, [ctypes.c_void_p, c_float_p, ctypes.c_int, c_float_p, ctypes.c_int]),
        ("plies_vote_new", ctypes.c_void_p, [ctypes.c_int, ctypes.c_int]),
        ("plies_vote_free", None, [ctypes.c_void_p]),
        ("plies_vote_reset", None, [ctypes.c_void_p]),
        ("plies_vote_add", ctypes.c_int, [ctypes.c_void_p, ctypes.c_int, c_float_p, ctypes.c_int]),
        ("plies_vote_decide", ctypes.c_int, [ctypes.c_void_p, ctypes.c_int]),
        ("plies_rule_from_name", ctypes.c_int, [ctypes.c_char_p]),
    ]:
        f = getattr(lib, name)
        f.restype, f.argtypes = res, args
    return lib


def main(argv):
    if len(argv) != 4:
        print("usage: ffi_check.py LIB MODEL EPISODE.csv", file=sys.stderr)
        return 2
    lib = load(argv[1])
    e = lib.plies_open(argv[2].encode())
    if not e:
        print(f"ffi_check: {lib.plies_last_error().decode()}", file=sys.stderr)
        return 1
    C, K = lib.plies_channels(e), lib.plies_classes(e)
    names = [lib.plies_channel_name(e, c).decode() for c in range(C)]
    with open(argv[3], newline="") as f:
        rows = list(csv.reader(f))
    header, rows = rows[0], [r for r in rows[1:] if r]
    missing = [n for n in names if n not in header]
    if missing:
        print(f"ffi_check: {argv[3]}: no column '{missing[0]}' (a channel of the model)", file=sys.stderr)
        return 1
    cols = [header.index(n) for n in names]
    reading = (ctypes.c_float * C)()
    proba = (ctypes.c_float * PLIES_MAX_CLASSES)()
    vote = lib.plies_vote_new(len(rows), K)  # the whole episode, as `plies predict --episodes`
    lib.plies_reset(e)
    lib.plies_vote_reset(vote)
    for i, r in enumerate(rows):
        for j, c in enumerate(cols):
            reading[j] = float(r[c])  # short decimals: the float32 that from_chars gives
        k = lib.plies_push(e, reading, C, proba, PLIES_MAX_CLASSES)
        print(f"{i},{k if k >= 0 else -1}" + "".join(f",{proba[j]:.6g}" for j in range(K)))
        if k >= 0:
            lib.plies_vote_add(vote, k, proba, K)
    for rule in RULES:
        d = lib.plies_vote_decide(vote, lib.plies_rule_from_name(rule.encode()))
        print(f"decision {rule} {lib.plies_class_name(e, d).decode() if d >= 0 else '(none)'}")
    lib.plies_vote_free(vote)
    lib.plies_close(e)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv))
