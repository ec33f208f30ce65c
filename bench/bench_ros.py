"""Benchmark of the ROS engine (not a test): real-time factor, peak RSS and the
master-publish → slave-setpoint latency of the whole graph in one process.

    .venv/bin/python -m bench.bench_ros            # N = 9 (whole trace), 100 (120 s), 1000 (60 s)
    .venv/bin/python -m bench.bench_ros --sizes 9 --duration 0

Each size runs in its own subprocess (clean peak RSS).  Writes bench/results/ros.json.
RTF "stepping" = sim time advanced / wall time while the sim steps (bring-up excluded);
RTF "total" = FlightResult.rtf (bring-up, discovery and bag writing included).  bringup_s = wall time
outside the stepping window = startup_s (run_ros called → first tick) + teardown_s (last tick →
run_ros returned: node teardown, bag close, σ/ε from the bag).  startup_split_s: run_ros called →
sim and recorder created (the probe is made next) → master, followers, executor up (the probe's
first /clock) → first tick (the sim's start-up wait, the world's first steps).
Latency: wall time from the probe's receipt of the master's Coordinates on /uav0/protocol_tx to its
receipt of each slave's setpoint (one probe node on the same executor; radio delay + one sim step
of queueing included, since the medium releases frames after a world step); above 50 slaves only an
even spread of 50 slaves' setpoints is subscribed.
Above 200 UAVs run_ros puts every block of BLOCK_SIZE followers (their vehicle interfaces and one
SlaveGroupNode) in its own Context on DDS domain ROS_DOMAIN_ID + 1 + k, on the one executor
(block_size in each entry; --block-sizes compares block sizes, 0 = one participant for everything).
odom_hz: the sim's odometry rate = Mission.record_rate_hz (by default 10 Hz up to 100 UAVs, then
1000 messages a second for the swarm: 1 Hz at N = 1000); --record-rate overrides it.
Each size runs with its own ROS_DOMAIN_ID (BENCH_DOMAIN unless ROS_DOMAIN_ID is set), so other ROS
processes on the machine (tests, other benchmarks) add no endpoints to discover and match; load
average before and after each size is recorded.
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

RESULTS = pathlib.Path(__file__).resolve().parent / "results" / "ros.json"
DEFAULT = {9: None, 100: 120.0, 1000: 60.0}
DISTANCE = {1000: 20.0, 2000: 20.0}
BENCH_DOMAIN = 87  # formation distance (m) where the mission default does not fit the radio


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

    # N = 1000: 20 m spacing (with the default 75 m the far corners of the matrix are out of wifi_5ghz range)
    m = Mission(uavs=n, formation="matrix", duration_s=duration, loss="wifi_5ghz", seed=1,
                **({"distance_m": DISTANCE[n]} if n in DISTANCE else {}),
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
            "wall_time_s": round(wall, 2), "rtf_total": round(r.sim_time_s / wall, 1),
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
    "Blocks: above 200 UAVs run_ros puts each block of 50 followers (the sim's vehicle-interface endpoints for "
    "them and one SlaveGroupNode) in its own rclpy Context on DDS domain ROS_DOMAIN_ID + 1 + k, all on one "
    "EventsExecutor. Cause: Fast DDS 2.14 pairs every new endpoint with every endpoint of the other kind in its "
    "participant (EDP::pairing_*_with_any_local_*, copying each one's proxy data), and a deletion visits them "
    "again, so one participant with the whole swarm costs writers x readers (~1e8 pairs at N = 1000) at bring-up "
    "and teardown: block_size 0 below.",
    "odom_hz is Mission.record_rate_hz, the sim's odometry rate: 10 Hz up to 100 UAVs, then 1000 messages a "
    "second for the swarm (1 Hz at N = 1000); the N = 1000 entry with odom_hz 10 is the old rate.",
    "Latency above 50 slaves: an even spread of 50 slaves' setpoints is probed.",
    "Collisions at N = 1000 are the mission's (20 m matrix; the pilot flies the master within 10 m of its nearest "
    "followers): the batch engine on the same missions counts 2 in the 60 s flight (here 2 to 3) and 20 in the "
    "whole trace (here 20).",
]


def summary(results: list[dict]) -> dict[str, str]:
    """One line per run: the figures that matter, for the report."""
    out = {}
    for r in results:
        if "error" in r:
            out[f"N={r.get('uavs')}"] = "error (see the entry)"
            continue
        lat = r.get("latency_ms") or {}
        pilot = f"{r['duration_s']:g} s pilot" if r.get("duration_s") else "whole pilot trace"
        key = (f"N={r['uavs']}, {pilot}, blocks {r.get('block_size')}, "
               f"odom {r.get('odom_hz', 0):.3g} Hz")
        out[key] = (f"stepping {r['rtf_stepping']}x, total {r['rtf_total']}x, bring-up {r['bringup_s']} s "
                    f"(start {r['startup_s']} + teardown {r['teardown_s']}), latency p50/p99 "
                    f"{lat.get('p50')}/{lat.get('p99')} ms, peak RSS {r['peak_rss_mb']} MB, ok {r['ok']}, "
                    f"collisions {r['collisions']}, load {(r.get('loadavg_before_after') or [[None]])[0][0]}")
    return out


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=int, nargs="*", default=list(DEFAULT))
    ap.add_argument("--duration", type=float, default=None, help="pilot seconds for every size (0: whole trace)")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--one-duration", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--block-size", type=int, default=None,
                    help="followers per Context/DDS domain (run_ros block_size; default: run_ros's choice)")
    ap.add_argument("--block-sizes", type=int, nargs="*", default=None,
                    help="run every size once per block size (a comparison; entries keep their block_size)")
    ap.add_argument("--record-rate", type=float, default=None,
                    help="Mission.record_rate_hz = the sim's odometry rate (default: the mission's, by swarm size)")
    ap.add_argument("--no-write", action="store_true")
    ap.add_argument("--merge", action="store_true", help="replace only the sizes run in the existing results file")
    a = ap.parse_args()
    if a.one:
        print(json.dumps(one(a.one, a.one_duration or None, a.block_size, a.record_rate)))
        return 0
    results = []
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(BENCH_DOMAIN))
    runs = [(n, b) for n in a.sizes for b in (a.block_sizes if a.block_sizes else [a.block_size])]
    for n, block in runs:
        dur = DEFAULT.get(n) if a.duration is None else (a.duration or None)
        cmd = [sys.executable, "-m", "bench.bench_ros", "--one", str(n)] + (["--one-duration", str(dur)] if dur else [])
        cmd += ["--block-size", str(block)] if block is not None else []
        cmd += ["--record-rate", str(a.record_rate)] if a.record_rate else []
        load0 = [round(x, 2) for x in os.getloadavg()]
        p = subprocess.run(cmd, env=env, capture_output=True, text=True, cwd=RESULTS.parent.parent.parent)
        line = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
        res = json.loads(line[-1]) if line else {"uavs": n, "error": p.stderr[-2000:]}
        res["loadavg_before_after"] = [load0, [round(x, 2) for x in os.getloadavg()]]
        print(json.dumps(res), flush=True)
        results.append(res)
    if not a.no_write:
        RESULTS.parent.mkdir(parents=True, exist_ok=True)
        if a.merge and RESULTS.exists():  # keep the other (size, duration, block size) entries of the previous file
            def key(r):
                return r.get("uavs"), r.get("duration_s"), r.get("block_size"), r.get("odom_hz")

            ran = {key(r) for r in results}
            old = [r for r in json.loads(RESULTS.read_text()).get("results", []) if key(r) not in ran]
            results = sorted(old + results, key=lambda r: (r.get("uavs", 0), r.get("duration_s") or 1e9,
                                                           r.get("block_size") or 0, r.get("odom_hz") or 0))
        import platform

        machine = {"cpus": os.cpu_count(), "python": platform.python_version(), "platform": platform.platform(),
                   "written": time.strftime("%Y-%m-%d %H:%M")}
        RESULTS.write_text(json.dumps({"machine": machine, "summary": summary(results), "notes": NOTES,
                                       "results": results}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
