#!/usr/bin/python3
"""The ROS 1 classifier node against a real roscore (docs/ros.md).

Starts roscore on a free loopback port, two plies_classifier_node processes
over models trained on the real eFlesh recordings (tests/util/eflesh_heldout.sh),
then acts as the reference robot's ReSkin driver: per held-out episode,
`start` on /classifier_commands, the 300 recorded readings as 20-float
Float64MultiArray messages at 400 Hz (a temperature before each chip's x, y,
z, which the node must drop), `end`. Checks, per episode:
  - node A (the kNN, default topics, ~rule mode) and node B (a logistic
    regression, its own topic names, ~rule log-proba) publish the decision
    `plies predict --episodes` makes with the same model and rule;
  - every per-reading probability message equals plies predict's row (the
    logreg's differ from reading to reading, so a lost or shifted reading shows);
and that a bad ~model makes the node exit 1 with one ROS_FATAL line naming it.
Prints the latency from publishing a reading to receiving node A's
probability message (p50, p99; rospy's own cost on both ends included).
Everything started runs in its own process group, killed on every exit path.

  ros_node_test.py --plies BUILD/plies --node BUILD/ros/plies_classifier_node --data BUILD/data --src SRC
"""
import argparse
import csv
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time

RATE_HZ = 400.0
HELD = ["seq_003.csv", "seq_090.csv"]  # held.h5's episodes 0 and 1 (tests/util/eflesh_heldout.sh)
TEMPERATURE = 31.5  # the eFlesh boards report none; a plausible ReSkin value the node must drop

procs = []  # every process group this test started
tmp_dirs = []


def stop_all():
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGINT)  # roscore and nodes shut down cleanly on SIGINT
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + 5
    for p in procs:
        try:
            p.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(p.pid, signal.SIGKILL)  # whatever is left in the group (rosmaster, rosout)
        except ProcessLookupError:
            pass
        p.wait()


def on_signal(signum, frame):
    raise SystemExit(f"ros_node_test: signal {signum}")


def start(cmd, log_path, env):
    log = open(log_path, "w")
    p = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    procs.append(p)
    return p


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fail(msg, logs=()):
    for path in logs:
        print(f"---- {path}", file=sys.stderr)
        with open(path) as f:
            print(f.read()[-4000:], file=sys.stderr)
    raise SystemExit(f"FAIL: {msg}")


def wait_for(cond, timeout, what, logs=()):
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            fail(f"timed out after {timeout} s waiting for {what}", logs)
        time.sleep(0.02)


def read_csv(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--plies", required=True)
    ap.add_argument("--node", required=True)
    ap.add_argument("--data", required=True)
    ap.add_argument("--src", required=True)
    ap.add_argument("--roscore", default="roscore")
    a = ap.parse_args()
    for s in (signal.SIGTERM, signal.SIGHUP, signal.SIGINT):
        signal.signal(s, on_signal)

    tmp = tempfile.mkdtemp(prefix="plies_ros_test.")
    tmp_dirs.append(tmp)
    work = os.path.join(tmp, "m")
    subprocess.run(["bash", os.path.join(a.src, "tests/util/eflesh_heldout.sh"), a.plies, a.data, work], check=True)
    models = {"a": os.path.join(work, "knn.plies"), "b": os.path.join(work, "logreg.plies")}
    rules = {"a": "mode", "b": "log-proba"}
    held_h5 = os.path.join(work, "held.h5")
    want, want_rows = {}, {}  # per node: decisions per episode, plies predict's rows
    for k in ("a", "b"):
        ep, rd = os.path.join(tmp, f"ep_{k}.csv"), os.path.join(tmp, f"pred_{k}.csv")
        subprocess.run([a.plies, "predict", models[k], held_h5, "-o", rd, "--episodes", ep, "--rule", rules[k]],
                       check=True, stdout=subprocess.DEVNULL)
        want[k] = [int(r["decided"]) for r in read_csv(ep)]
        want_rows[k] = read_csv(rd)
    episodes = []  # [e] -> list of 20-float messages
    for f in HELD:
        msgs = []
        for r in read_csv(os.path.join(work, "held", f)):
            m = []
            for chip in range(5):
                m.append(TEMPERATURE)
                m.extend(float(r[f"b0_m{chip}_{ax}"]) for ax in "xyz")
            msgs.append(m)
        episodes.append(msgs)

    port = free_port()
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{port}", ROS_IP="127.0.0.1", ROS_HOSTNAME="127.0.0.1",
               ROS_HOME=os.path.join(tmp, "ros_home"), ROS_LOG_DIR=os.path.join(tmp, "ros_log"))
    os.environ.update({k: env[k] for k in ("ROS_MASTER_URI", "ROS_IP", "ROS_HOSTNAME", "ROS_HOME", "ROS_LOG_DIR")})
    logs = {n: os.path.join(tmp, f"{n}.log") for n in ("roscore", "node_a", "node_b", "node_bad")}
    start([a.roscore, "-p", str(port)], logs["roscore"], env)
    import rosgraph  # after ROS_MASTER_URI is set

    master = rosgraph.Master("/plies_ros_test", master_uri=env["ROS_MASTER_URI"])
    wait_for(master.is_online, 30, f"roscore on port {port}", [logs["roscore"]])

    def expect_fatal(args, what, needle):
        """The node with `args` exits 1 with one ROS_FATAL line holding `needle`; returns that line."""
        bad = start([a.node, *args], logs["node_bad"], env)
        try:
            rc = bad.wait(20)
        except subprocess.TimeoutExpired:
            fail(f"the node with {what} did not exit", [logs["node_bad"]])
        with open(logs["node_bad"]) as f:
            out = [l for l in f.read().splitlines() if l.strip()]
        if rc != 1 or len(out) != 1 or "FATAL" not in out[0] or needle not in out[0]:
            fail(f"{what}: exit {rc}, expected 1 and one FATAL line with '{needle}'", [logs["node_bad"]])
        return re.sub(r"\x1b\[[0-9;]*m", "", out[0]).strip()  # without rosconsole's colours

    # A bad model path: ROS_FATAL, one line naming the file, exit 1.
    line = expect_fatal(["__name:=plies_bad", "_model:=/nonexistent/knn.plies"], "a bad ~model", "/nonexistent/knn.plies")
    print("bad model: exit 1, " + line)
    # A parameter of the wrong type: one FATAL line naming it (it had run with the default).
    expect_fatal(["__name:=plies_bad_vote", f"_model:={models['a']}", "_vote_length:=abc"], "_vote_length:=abc",
                 "~vote_length is not an integer")

    start([a.node, "__name:=plies_a", f"_model:={models['a']}", "_rule:=mode", "_vote_length:=300"], logs["node_a"], env)
    start([a.node, "__name:=plies_b", f"_model:={models['b']}", "_rule:=log-proba", "_vote_length:=300",
           "_commands_topic:=/b/commands", "_output_topic:=/b/output", "_proba_topic:=/b/proba"], logs["node_b"], env)

    import rospy
    from std_msgs.msg import Float32MultiArray, Float64MultiArray, Int64, String

    rospy.init_node("plies_ros_test", disable_signals=True)
    lock = threading.Lock()
    got = {"a": [], "b": []}          # decisions
    proba = {"a": [], "b": []}        # (receive time, data) per reading
    def on_proba(key):
        def cb(m):
            t = time.perf_counter()
            with lock:
                proba[key].append((t, m.data))
        return cb
    def on_output(key):
        def cb(m):
            with lock:
                got[key].append(m.data)
        return cb
    subs = [rospy.Subscriber("/classifier_proba", Float32MultiArray, on_proba("a"), queue_size=2000, tcp_nodelay=True),
            rospy.Subscriber("/b/proba", Float32MultiArray, on_proba("b"), queue_size=2000, tcp_nodelay=True),
            rospy.Subscriber("/classifier_output", Int64, on_output("a"), queue_size=10),
            rospy.Subscriber("/b/output", Int64, on_output("b"), queue_size=10)]
    reskin = rospy.Publisher("/reskin", Float64MultiArray, queue_size=2000, tcp_nodelay=True)
    cmd_a = rospy.Publisher("/classifier_commands", String, queue_size=10)
    cmd_b = rospy.Publisher("/b/commands", String, queue_size=10)
    node_logs = [logs["node_a"], logs["node_b"]]
    wait_for(lambda: reskin.get_num_connections() == 2 and cmd_a.get_num_connections() == 1
             and cmd_b.get_num_connections() == 1 and all(s.get_num_connections() == 1 for s in subs),
             30, "both nodes to connect", node_logs)
    def logged(path, text):
        with open(path) as f:
            return text in f.read()
    for k, path in zip(("a", "b"), node_logs):
        wait_for(lambda: logged(path, "plies: loaded " + models[k]), 10, f"{path} to log the model it loaded", [path])

    latencies = []
    period = 1.0 / RATE_HZ
    for e, msgs in enumerate(episodes):
        with lock:
            for k in proba:
                proba[k].clear()
        cmd_a.publish(String("start"))
        cmd_b.publish(String("start"))
        time.sleep(0.2)  # separate connections: `start` must be handled before the first reading arrives
        sent = []
        m = Float64MultiArray()
        nxt = time.perf_counter()
        for r in msgs:
            nxt += period
            m.data = r
            sent.append(time.perf_counter())
            reskin.publish(m)
            delay = nxt - time.perf_counter()
            if delay > 0:
                time.sleep(delay)
        # `end` only once every reading is handled: /reskin and the commands are separate connections.
        wait_for(lambda: len(proba["a"]) >= len(msgs) and len(proba["b"]) >= len(msgs), 30,
                 f"{len(msgs)} probability messages of episode {e}", node_logs)
        n_before = (len(got["a"]), len(got["b"]))
        cmd_a.publish(String("end"))
        cmd_b.publish(String("end"))
        wait_for(lambda: len(got["a"]) > n_before[0] and len(got["b"]) > n_before[1], 30,
                 f"the decisions of episode {e}", node_logs)
        with lock:
            pa, pb = list(proba["a"]), list(proba["b"])
        if len(pa) != len(msgs) or len(pb) != len(msgs):
            fail(f"episode {e}: {len(pa)} / {len(pb)} probability messages for {len(msgs)} readings", node_logs)
        latencies += [t - s for (t, _), s in zip(pa, sent)]
        for k, received in (("a", pa), ("b", pb)):
            rows = [r for r in want_rows[k] if int(r["episode"]) == e]
            for i, ((_, q), row) in enumerate(zip(received, rows)):
                expect = [row[c] for c in row if c.startswith("p_")]
                if ["%.6g" % x for x in q] != expect:
                    fail(f"episode {e} reading {i}: node {k.upper()} sent {list(q)}, plies predict {expect}", node_logs)
        distinct = len({q[0] for _, q in pb})
        da, db = got["a"][-1], got["b"][-1]
        print(f"episode {e} ({HELD[e]}): node A (knn, mode) decided {da}, plies predict {want['a'][e]}; "
              f"node B (logreg, log-proba) decided {db}, plies predict {want['b'][e]}; "
              f"{len(msgs)} probability messages each equal plies predict's rows ({distinct} distinct p_0 from B)")
        if da != want["a"][e] or db != want["b"][e]:
            fail(f"episode {e}: decisions differ from plies predict", node_logs)
        if distinct < 100:
            fail(f"episode {e}: node B's probabilities take only {distinct} values: the check could not tell readings apart")
    if len(set(want["a"])) < 2:
        fail("the held-out episodes are decided alike: the check could not tell a constant answer")
    latencies.sort()
    q = lambda f: latencies[min(len(latencies) - 1, int(f * len(latencies)))] * 1e6
    print(f"latency publish -> node A's probability message, {len(latencies)} readings at {RATE_HZ:.0f} Hz "
          f"(rospy on both ends): p50 {q(0.5):.0f} us, p99 {q(0.99):.0f} us, max {latencies[-1] * 1e6:.0f} us")
    rospy.signal_shutdown("done")
    print("PASS")


if __name__ == "__main__":
    try:
        main()
    finally:
        stop_all()
        for d in tmp_dirs:
            shutil.rmtree(d, ignore_errors=True)
