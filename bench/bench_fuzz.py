"""Robustness at volume: 10⁶ random and mutated frames into a running follower node.

A slave node runs as its own process (``python -m followme_nodes.slave_node``, a swarm key); this
process publishes fuzzed frames (test/security/fuzz_frames.py: random bytes, genuine frames with
bits flipped, bytes replaced, truncated, extended or spliced, unsigned frames, frames signed with
a wrong key, and genuine ones replayed) onto its ``protocol_rx``, never more than ``--window``
ahead of what the node's ``~/counters`` say it has counted (its receive queue holds 256).
Figures: frames not counted (goal 0), node crashes (goal 0), RSS growth from the first 10 % to the
end (MB), throughput (frames/s).

Run: ``.venv/bin/python -m bench.bench_fuzz [--frames 1000000]``; writes ``bench/results/fuzz.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

from bench._common import ROOT, Figure, commit, machine, write_results
from followme_msgs_py.env import ensure_localhost_discovery

sys.path.insert(0, os.path.join(ROOT, "test", "security"))


def rss_mb(pid: int | str) -> float:
    """Resident set size (MB) of process ``pid`` (or ``"self"``)."""
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=1_000_000)
    ap.add_argument("--window", type=int, default=200)
    a = ap.parse_args(argv)
    ensure_localhost_discovery()
    import rclpy
    from fuzz_frames import FrameFuzzer
    from std_msgs.msg import String, UInt8MultiArray

    from followme_msgs_py import qos
    from followme_msgs_py.auth import write_key
    from followme_msgs_py.bag.cdr import encode_uint8_multiarray

    doc = {"benchmark": "fuzz", "commit": commit(), "machine_before": machine(),
           "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "figures": []}
    tmp = tempfile.mkdtemp(prefix="followme-fuzz-")
    key = write_key(os.path.join(tmp, "swarm.key"))
    node_log = open(os.path.join(tmp, "slave.log"), "wb")
    proc = subprocess.Popen([sys.executable, "-m", "followme_nodes.slave_node", "--ros-args", "-r", "__ns:=/uav7",
                             "-p", "uav_id:=7", "-p", f"key_file:={tmp}/swarm.key", "-p", "counters_period:=0.05"],
                            stdout=node_log, stderr=subprocess.STDOUT)
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("fuzzer", context=ctx)
    pub = node.create_publisher(UInt8MultiArray, "/uav7/protocol_rx", qos.PROTOCOL_QOS)
    seen = {"counted": 0, "counters": {}}

    def on_counters(m) -> None:
        c = json.loads(m.data)
        seen["counters"] = c
        seen["counted"] = int(c["dropped_frames"]) + int(c["received"])

    node.create_subscription(String, "/uav7/slave/counters", on_counters, qos.ORIGIN_QOS)
    from rclpy.executors import SingleThreadedExecutor

    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)
    deadline = time.monotonic() + 60
    while (pub.get_subscription_count() < 1 or not seen["counters"]) and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    fuzz = FrameFuzzer(key, seed=1)
    rss = [(0, rss_mb(proc.pid))]
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    sent = 0
    step = max(a.frames // 20, 1)
    stalled = False
    while sent < a.frames and proc.poll() is None:
        if sent - seen["counted"] < a.window:
            for _ in range(min(a.window - (sent - seen["counted"]), a.frames - sent)):
                pub.publish(encode_uint8_multiarray(fuzz.next()))
                sent += 1
                if sent % step == 0:
                    rss.append((sent, rss_mb(proc.pid)))
        ex.spin_once(timeout_sec=0.01)
        if time.perf_counter() - t0 > 3600:
            stalled = True
            break
    deadline = time.monotonic() + 30
    while seen["counted"] < sent and proc.poll() is None and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.05)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()[0]
    crashed = proc.poll() is not None
    rss.append((sent, rss_mb(proc.pid) if not crashed else float("nan")))
    proc.send_signal(2)
    proc.wait(timeout=30)
    node.destroy_node()
    ctx.try_shutdown()
    base = next((r for n, r in rss if n >= a.frames // 10), rss[0][1])
    loads = [[round(load0, 2), round(load1, 2)]]
    c = seen["counters"]
    detail = {"frames": sent, "counted": seen["counted"], "by_reason": {k: c.get(k) for k in
              ("malformed", "unsigned", "bad_tag", "received", "dropped_frames")}, "rss_mb": rss,
              "wall_s": round(wall, 1), "stalled": stalled, "node_exit": proc.returncode}
    for name, unit, value, goal, hib in (
            ("frames not counted", "", sent - seen["counted"], 0, False),
            ("node crashes", "", int(crashed), 0, False),
            ("RSS growth, 10 % → end", "MB", round(rss[-1][1] - base, 2), 5.0, False),
            ("throughput", "frames/s", round(sent / wall, 1), None, True)):
        doc["figures"].append(Figure(name=name, unit=unit, median=value, runs=[value], loads=loads, goal=goal,
                                     higher_is_better=hib, command="python -m bench.bench_fuzz",
                                     detail=detail).as_dict())
    doc["machine_after"] = machine()
    for f in doc["figures"]:
        print(f"{f['name']}: {f['median']} {f['unit']}", flush=True)
    print(json.dumps(detail["by_reason"]), f"rss {rss[0][1]:.1f} → {rss[-1][1]:.1f} MB")
    print(f"wrote {write_results('fuzz', doc)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
