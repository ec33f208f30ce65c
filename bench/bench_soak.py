"""Soak: 100 UAVs on the ROS engine (in-process, real time) for ``--minutes`` of wall time.

The swarm flies a scripted figure-eight pilot at ``rtf`` 1 for the whole soak, recorded to a bag.
A probe node samples this process's RSS every ``--sample`` s (the whole ROS engine runs in it).
Figures: RSS growth over the second half (MB per hour, from a least-squares line) and messages
the recorder dropped: for every vehicle, gaps in its recorded ``odom`` stamps longer than 1.5
odometry periods (each such gap counted as the messages it is missing).

An hour (``--minutes 60``) is the soak proper: run it only on an otherwise idle machine.
Run: ``.venv/bin/python -m bench.bench_soak [--minutes 60] [--uavs 100]``; writes
``bench/results/soak.json``.
"""
from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np

from bench._common import Figure, commit, machine, write_results
from bench.bench_fuzz import rss_mb
from followme_msgs_py.env import ensure_localhost_discovery


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=60.0)
    ap.add_argument("--uavs", type=int, default=100)
    ap.add_argument("--sample", type=float, default=10.0, help="RSS sample period, wall s")
    a = ap.parse_args(argv)
    ensure_localhost_discovery()
    from followme_msgs_py.bag import BagReader
    from followme_nodes.launch import run_ros
    from followme_sim.mission import Mission

    sim_s = a.minutes * 60.0
    # the scripted pilot's climb levels off near 10 m: Follow me starts at 8 m
    m = Mission(uavs=a.uavs, formation="matrix", distance_m=75.0, pilot="figure_eight", duration_s=sim_s,
                loss="unrestricted", seed=3, follow_altitude_m=8.0, governor=True)
    samples: list[tuple[float, float]] = []
    t0 = time.monotonic()

    def probe(ctx):
        import rclpy
        from rclpy.clock import Clock, ClockType

        node = rclpy.create_node("soak_probe", context=ctx)
        node.create_timer(a.sample, lambda: samples.append((time.monotonic() - t0, rss_mb("self"))),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        return node

    doc = {"benchmark": "soak", "commit": commit(), "machine_before": machine(),
           "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "figures": []}
    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as d:
        bag = os.path.join(d, "soak.mcap")
        r = run_ros(m, bag, rtf=1.0, progress=False, probe=probe, wall_timeout_s=2 * sim_s + 900)
        missing, recorded = 0, 0
        with BagReader(bag) as reader:
            odo = reader.odometry_arrays(r"/uav[0-9]+/odom")
        period = 1.0 / m.record_rate_hz
        for o in odo.values():
            t = np.sort(o.stamp_ns * 1e-9)
            recorded += len(t)
            gaps = np.diff(t)
            missing += int(np.sum(np.round(gaps[gaps > 1.5 * period] / period) - 1))
    load1 = os.getloadavg()[0]
    s = np.array(samples)
    half = s[s[:, 0] >= s[-1, 0] / 2] if len(s) > 3 else s
    slope = float(np.polyfit(half[:, 0], half[:, 1], 1)[0] * 3600.0) if len(half) >= 3 else float("nan")
    loads = [[round(load0, 2), round(load1, 2)]]
    detail = {"uavs": a.uavs, "minutes": a.minutes, "ok": r.ok, "follow_window_s": r.follow_window_s,
              "collisions": len(r.collisions),
              "sim_time_s": r.sim_time_s, "wall_s": round(r.wall_time_s, 1), "rss_mb": [[round(x, 1) for x in p]
                                                                                        for p in samples],
              "odom_recorded": recorded, "odom_missing": missing, "final_states": list(set(r.final_states.values()))}
    for name, unit, value, goal in (("RSS growth over the second half", "MB/h", round(slope, 2), 10.0),
                                    ("odometry messages the recorder dropped", "", missing, 0)):
        doc["figures"].append(Figure(name=f"{name} ({a.uavs} UAVs, {a.minutes:g} min)", unit=unit, median=value,
                                     runs=[value], loads=loads, goal=goal, higher_is_better=False,
                                     command=f"python -m bench.bench_soak --minutes {a.minutes:g}",
                                     detail=detail).as_dict())
    doc["machine_after"] = machine()
    for f in doc["figures"]:
        print(f"{f['name']}: {f['median']} {f['unit']}", flush=True)
    print(f"ok {r.ok}, sim {r.sim_time_s:.0f} s in {r.wall_time_s:.0f} s, RSS {samples[0][1]:.0f} → "
          f"{samples[-1][1]:.0f} MB, odom recorded {recorded}, missing {missing}")
    print(f"wrote {write_results('soak', doc)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
