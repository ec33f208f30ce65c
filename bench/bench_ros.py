"""ROS-engine benchmark: real-time factor of `followme fly` (the ROS graph in one process) over
the whole pilot trace at N = 9, 100 and 1000, as a whole process timed from outside.

Each figure is the median of ``--repeat`` runs (at least 3 to be judged) of the command a user
types, timed from its start to its exit (nodes down, bag closed, σ/ε computed), with every run and
the machine's load beside it.  RTF = simulated seconds (the flight's ``sim_time_s``) / that wall
time.  Mission: a matrix (75 m; 20 m above 200 UAVs, so the whole swarm stays in wifi_5ghz range),
wifi_5ghz, seed 1, the default record rate (10 Hz up to 100 UAVs, 1 Hz at 1000).  Each run has its
own ROS_DOMAIN_ID (BENCH_DOMAIN unless ROS_DOMAIN_ID is set), so other ROS processes on the machine
add no endpoints to discover.

``--diagnostics`` also flies each size once in this process with a probe node: the master-publish →
slave-setpoint latency (p50/p99, radio delay and one sim step of queueing included) and where the
start-up time goes.  These are diagnostics, not figures.

Run: ``.venv/bin/python -m bench.bench_ros [--sizes 9,100] [--repeat 3]``; writes
``bench/results/ros.json``.  Goals: RTF >= 50 at N = 9, >= 10 at N = 100, >= 1 at N = 1000.
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import resource
import subprocess
import sys
import tempfile
import time

from bench._common import bench_env, commit, flight_figure, machine, write_results

GOALS = {9: 50.0, 100: 10.0, 1000: 1.0}
BENCH_DOMAIN = 87


def distance_m(n: int) -> float:
    return 75.0 if n <= 200 else 20.0


PROBED_MAX = 50  # slaves whose setpoints the probe subscribes (evenly spread): its endpoints cost bring-up too


def probed(n: int) -> list[int]:
    """The slave ids whose setpoint latency is sampled: all up to PROBED_MAX, else an even spread."""
    if n - 1 <= PROBED_MAX:
        return list(range(1, n))
    return sorted({1 + round(k * (n - 2) / (PROBED_MAX - 1)) for k in range(PROBED_MAX)})


def make_probe(n: int, store: dict):
    def probe(ctx, context_of=None):
        import rclpy
        from nav_msgs.msg import Odometry  # noqa: F401
        from rclpy.parameter import Parameter
        from rosgraph_msgs.msg import Clock
        from std_msgs.msg import UInt8MultiArray
        from trajectory_msgs.msg import MultiDOFJointTrajectory

        from followme_core.messages import Coordinates
        from followme_msgs_py import qos
        from followme_msgs_py.carrier import carrier_payload
        from followme_msgs_py.codec import decode

        kw = dict(start_parameter_services=False, enable_rosout=False,
                  parameter_overrides=[Parameter("start_type_description_service", value=False)])
        node = rclpy.create_node("bench_probe", context=ctx, **kw)
        made = [node]
        by_ctx = {id(ctx): node}  # one probe node per context holding probed vehicles (vehicle blocks)
        store.update(lat=[], coord=None, clock0=None, clock1=None, spin0=None, probe_at=time.perf_counter())

        def on_tx(data):
            try:
                msg = decode(carrier_payload(data))
            except Exception:
                return
            if isinstance(msg, Coordinates):
                store["coord"] = time.perf_counter()

        def on_sp(_data):
            if store["coord"] is not None:
                store["lat"].append(time.perf_counter() - store["coord"])

        def on_clock(data):
            import struct

            sec, nsec = struct.unpack_from("<iI", data, 4)
            t = sec + nsec * 1e-9
            if store["spin0"] is None:  # the first /clock the probe gets: the executor is spinning
                store["spin0"] = time.perf_counter()
            if t > 0 and store["clock0"] is None:
                store["clock0"] = (t, time.perf_counter())
            store["clock1"] = (t, time.perf_counter())

        node.create_subscription(UInt8MultiArray, "/uav0/protocol_tx", on_tx, qos.PROTOCOL_QOS, raw=True)
        for i in probed(n):
            c = ctx if context_of is None else context_of(i)
            if id(c) not in by_ctx:
                by_ctx[id(c)] = rclpy.create_node(f"bench_probe{len(made)}", context=c, **kw)
                made.append(by_ctx[id(c)])
            by_ctx[id(c)].create_subscription(MultiDOFJointTrajectory, f"/uav{i}/setpoint", on_sp,
                                              qos.SETPOINT_QOS, raw=True)
        node.create_subscription(Clock, "/clock", on_clock, qos.CLOCK_QOS, raw=True)
        return made
    return probe


def one(n: int, duration: float | None, block_size: int | None = None, record_rate: float | None = None) -> dict:
    from followme_msgs_py.env import ensure_localhost_discovery

    ensure_localhost_discovery()
    import numpy as np

    from followme_nodes.launch import run_ros
    from followme_sim.mission import Mission

    m = Mission(uavs=n, formation="matrix", duration_s=duration, loss="wifi_5ghz", seed=1, distance_m=distance_m(n),
                **({"record_rate_hz": record_rate} if record_rate else {}))
    store: dict = {}
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        r = run_ros(m, pathlib.Path(d) / "bench.mcap", progress=False, probe=make_probe(n, store),
                    wall_timeout_s=3600, block_size=block_size)
    wall = time.perf_counter() - t0
    lat = np.asarray(store["lat"]) * 1e3
    (s0, w0), (s1, w1) = store["clock0"], store["clock1"]
    from followme_nodes.launch import BLOCK_ABOVE, BLOCK_SIZE

    blocks = (BLOCK_SIZE if n > BLOCK_ABOVE else 0) if block_size is None else block_size
    return {"uavs": n, "duration_s": duration, "block_size": blocks, "odom_hz": m.record_rate_hz, "ok": r.ok,
            "sim_time_s": round(r.sim_time_s, 1),
            "wall_time_s": round(wall, 2),
            "rtf_stepping": round((s1 - s0) / (w1 - w0), 1), "bringup_s": round(wall - (w1 - w0), 2),
            "startup_s": round(w0 - t0, 2), "teardown_s": round(t0 + wall - w1, 2),
            "startup_split_s": {"to_sim_and_recorder_created": round(store["probe_at"] - t0, 2),
                                "to_spinning": round(store["spin0"] - store["probe_at"], 2),
                                "to_first_tick": round(w0 - store["spin0"], 2)},
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
            "latency_ms": {"p50": round(float(np.percentile(lat, 50)), 3),
                           "p99": round(float(np.percentile(lat, 99)), 3),
                           "samples": int(lat.size)} if lat.size else None,
            "sigma_mean": r.errors.sigma_overall.mean if r.errors else None,
            "epsilon_mean": r.errors.epsilon_overall.mean if r.errors else None,
            "collisions": len(r.collisions), "notes": r.notes}


NOTES = [
    "Above 200 UAVs run_ros puts each block of 50 followers (the sim's vehicle-interface endpoints for them and "
    "one SlaveGroupNode) in its own rclpy Context on DDS domain ROS_DOMAIN_ID + 1 + k, all on one executor: "
    "Fast DDS pairs every new endpoint with every endpoint of the other kind in its participant, so one "
    "participant holding the whole swarm costs writers x readers at bring-up and teardown.",
    "The sim's odometry rate is Mission.record_rate_hz: 10 Hz up to 100 UAVs, then 1000 messages a second for "
    "the swarm (1 Hz at N = 1000).",
]


def fly_args(n: int, duration: float | None) -> list[str]:
    return (["fly", "--engine", "ros", "--no-progress", "--uavs", str(n), "--formation", "matrix",
             "--distance", f"{distance_m(n):g}", "--loss", "wifi_5ghz", "--seed", "1"]
            + (["--duration", f"{duration:g}"] if duration else []))


def ros_env() -> dict[str, str]:
    env = bench_env()
    env.setdefault("ROS_DOMAIN_ID", str(BENCH_DOMAIN))
    return env


def diagnostics(n: int, duration: float | None) -> dict:
    """One in-process flight with the probe (its own process, for a clean peak RSS)."""
    env = ros_env()
    cmd = [sys.executable, "-m", "bench.bench_ros", "--one", str(n)]
    cmd += ["--duration", str(duration)] if duration else []
    load0 = [round(x, 2) for x in os.getloadavg()]
    p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=pathlib.Path(__file__).resolve().parent.parent)
    line = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    res = json.loads(line[-1]) if line else {"uavs": n, "error": p.stderr[-2000:]}
    res["loadavg_before_after"] = [load0, [round(x, 2) for x in os.getloadavg()]]
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="9,100", help="comma list of swarm sizes N (N = 1000 takes many minutes a run)")
    ap.add_argument("--duration", type=float, default=None, help="pilot seconds (default: the whole trace)")
    ap.add_argument("--repeat", type=int, default=3, help="runs per figure; fewer than 3 are not judged")
    ap.add_argument("--diagnostics", action="store_true", help="also one in-process flight per size with the probe")
    ap.add_argument("--merge", action="store_true", help="keep the other sizes' figures of the existing results")
    ap.add_argument("--out", default=None, help="results file (default bench/results/ros.json)")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.one:
        print(json.dumps(one(a.one, a.duration)))
        return 0
    sizes = [int(x) for x in a.sizes.split(",") if x]
    doc = {"benchmark": "ros engine", "commit": commit(), "machine_before": machine(),
           "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "figures": [], "diagnostics": [], "notes": NOTES}
    path = pathlib.Path(a.out) if a.out else pathlib.Path(__file__).resolve().parent / "results" / "ros.json"
    if a.merge and path.exists():
        old = json.loads(path.read_text())
        doc["figures"] = [f for f in old.get("figures", []) if f["detail"]["n"] not in sizes]
        doc["diagnostics"] = [d for d in old.get("diagnostics", []) if d.get("uavs") not in sizes]
    for n in sizes:
        fig = flight_figure(n, fly_args(n, a.duration), None if a.duration else GOALS.get(n), a.repeat, ros_env())
        doc["figures"].append(fig)
        print(f"N = {n}: median {fig['median']:.2f}x, runs {fig['runs']}, load {fig['loads']}", flush=True)
        if a.diagnostics:
            doc["diagnostics"].append(diagnostics(n, a.duration))
    doc["figures"].sort(key=lambda f: f["detail"]["n"])
    doc["machine_after"] = machine()
    print(f"wrote {write_results('ros', doc, str(path))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
