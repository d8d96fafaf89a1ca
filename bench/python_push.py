#!/usr/bin/python3
"""The overhead of one plies.Engine.push call from Python against the C++ push.

Usage: PYTHONPATH=build/python bench/python_push.py MODEL DATA [--episodes 4] [--rounds 15]

The same readings (the first --episodes episodes of DATA, float32 rows
prepared before timing) are pushed, from reset(), in the same process, by:
  cpp          plies._engine._time_push: a C++ loop timing each Engine::push with steady_clock
  py push      eng.push(row) -> (label, proba), each call timed with perf_counter_ns
  py push_into eng.push_into(row, out) -> label, nothing allocated per call
and, with no per-call timer, a whole pass of each: the Python loop over the
rows versus eng.predict(X) (one C++ loop over the same pushes).
Rounds alternate between them so drift on this shared machine hits all alike.
Per-call figures subtract the timer's own cost (an empty perf_counter_ns pair,
measured the same way). Prints a table and one JSON line: medians (us) over
all calls, the overhead (Python - C++) and the ratio (Python / C++).
Debian's python3 (NumPy); the module from the build (PYTHONPATH).
"""
import argparse
import json
import statistics
import time

import numpy as np

import plies
from plies import _engine


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("data")
    ap.add_argument("--episodes", type=int, default=4)
    ap.add_argument("--rounds", type=int, default=15)
    a = ap.parse_args()

    ds = plies.read_dataset(a.data)
    X = np.ascontiguousarray(ds.readings[: ds.episode_offsets[min(a.episodes, ds.num_episodes)]])
    rows = list(X)  # 1-D float32 views, made before timing
    eng = plies.Engine(a.model)
    out = np.empty(eng.classes, np.float32)
    clock = time.perf_counter_ns
    push, push_into = eng.push, eng.push_into

    cpp, py, py_into, timer = [], [], [], []
    pass_py, pass_cpp = [], []
    for _ in range(a.rounds):
        eng.reset()
        cpp.extend(_engine._time_push(eng, X).tolist())
        eng.reset()
        for r in rows:
            t0 = clock()
            push(r)
            py.append(clock() - t0)
        eng.reset()
        for r in rows:
            t0 = clock()
            push_into(r, out)
            py_into.append(clock() - t0)
        for _r in rows:
            t0 = clock()
            timer.append(clock() - t0)
        eng.reset()
        t0 = clock()
        for r in rows:
            push(r)
        pass_py.append((clock() - t0) / len(rows))
        t0 = clock()
        eng.predict(X)
        pass_cpp.append((clock() - t0) / len(rows))

    us = lambda ns: ns / 1e3
    t_timer = statistics.median(timer)
    m = {
        "model": a.model, "kind": eng.kind, "channels": eng.channels, "classes": eng.classes,
        "pushes_per_round": len(rows), "rounds": a.rounds,
        "cpp_push_us": us(statistics.median(cpp)),
        "py_push_us": us(statistics.median(py) - t_timer),
        "py_push_into_us": us(statistics.median(py_into) - t_timer),
        "timer_pair_us": us(t_timer),
        "pass_py_push_us": us(statistics.median(pass_py)),
        "pass_cpp_predict_us": us(statistics.median(pass_cpp)),
    }
    m["overhead_push_us"] = m["py_push_us"] - m["cpp_push_us"]
    m["overhead_push_into_us"] = m["py_push_into_us"] - m["cpp_push_us"]
    m["ratio_push"] = m["py_push_us"] / m["cpp_push_us"]
    m["ratio_push_into"] = m["py_push_into_us"] / m["cpp_push_us"]
    m["overhead_pass_us"] = m["pass_py_push_us"] - m["pass_cpp_predict_us"]
    m["ratio_pass"] = m["pass_py_push_us"] / m["pass_cpp_predict_us"]

    print(f"{eng.kind} ({a.model}): {len(rows)} pushes x {a.rounds} rounds, medians per push")
    print(f"  C++ Engine::push                 {m['cpp_push_us']:8.2f} us")
    print(f"  Python eng.push (label, proba)   {m['py_push_us']:8.2f} us  overhead {m['overhead_push_us']:6.2f} us"
          f"  ratio {m['ratio_push']:5.2f}")
    print(f"  Python eng.push_into(r, out)     {m['py_push_into_us']:8.2f} us  overhead "
          f"{m['overhead_push_into_us']:6.2f} us  ratio {m['ratio_push_into']:5.2f}")
    print(f"  (timer pair subtracted: {m['timer_pair_us']:.2f} us)")
    print(f"  whole pass: Python loop {m['pass_py_push_us']:.2f} us/push, eng.predict {m['pass_cpp_predict_us']:.2f}"
          f" us/push: overhead {m['overhead_pass_us']:.2f} us, ratio {m['ratio_pass']:.2f}")
    print(json.dumps(m))


if __name__ == "__main__":
    main()
