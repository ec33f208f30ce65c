"""Real-firmware bring-up benchmark: the wall time from starting a flight on ArduCopter SITL to every
slave ``following``, for 3 and 9 vehicles.

Each run is one whole flight process in its own loopback-only network namespace
(``test/sitl/netns_flight.py``): it starts the SITL instances (boot, EKF and GPS start-up), brings
the swarm up in stages (heartbeats, home, parameters set and read back), takes off and forms up.
The clock starts before the first SITL instance is started and stops when the last slave enters
``following``; the run then ends there (the SITL instances are killed by their process ids).
The figure is the median of ``--repeat`` runs (at least 3), every run listed with the machine's
load before and after it and how fast SITL really ran (autopilot seconds per wall second).

Run: ``.venv/bin/python -m bench.bench_sitl [--sizes 3,9] [--repeat 3] [--speedup 1]`` with
FOLLOWME_SITL and FOLLOWME_SITL_PARM set; writes ``bench/results/sitl.json``.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import statistics
import sys
import tempfile
import time

from bench._common import ROOT, commit, machine, write_results
from followme_sim.mission import Mission
from followme_sim.pilot.trace import default_trace_path

sys.path.insert(0, os.path.join(ROOT, "test", "sitl"))
from netns_flight import run_in_netns  # noqa: E402
from sitl_missions import TEST_SITE, firmware, spec  # noqa: E402


def mission(n: int) -> Mission:
    form = "linear" if n <= 3 else "matrix"
    return Mission(uavs=n, formation=form, distance_m=30.0 if n <= 3 else 75.0, duration_s=60.0,
                   trace=str(default_trace_path()))


def one_run(n: int, speedup: float) -> dict:
    with tempfile.TemporaryDirectory(prefix="bench-sitl-") as tmp:
        t = pathlib.Path(tmp)
        sp = spec(t, mission(n), TEST_SITE, speedup=speedup, wall_timeout_s=900.0, watch_s=0.0,
                  events=[{"when": "all_following", "do": "exit"}])
        load0 = os.getloadavg()[0]
        w0 = time.monotonic()
        r = run_in_netns(sp, t / "result.json", 1000.0)
        wall = time.monotonic() - w0
        load1 = os.getloadavg()[0]
    following = {int(k): float(v) for k, v in (r.get("first_following_wall_s") or {}).items()}
    done = len(following) == n - 1
    return {"uavs": n, "all_following_s": round(max(following.values()), 2) if done else None,
            "first_following_s": {str(k): round(v, 2) for k, v in sorted(following.items())},
            "process_wall_s": round(wall, 2), "load_before": round(load0, 2), "load_after": round(load1, 2),
            "error": r.get("error"), "events": r.get("events")}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="3,9")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--speedup", type=float, default=1.0)
    a = ap.parse_args(argv)
    if firmware("4.7") is None:
        print("FOLLOWME_SITL and FOLLOWME_SITL_PARM are not set: no SITL to benchmark", file=sys.stderr)
        return 2
    doc: dict = {"benchmark": "sitl_bringup", "commit": commit(), "machine": machine(), "speedup": a.speedup,
                 "firmware": os.path.basename(firmware("4.7")[0]), "figures": []}
    for n in (int(x) for x in a.sizes.split(",")):
        runs = [one_run(n, a.speedup) for _ in range(max(a.repeat, 3))]
        ok = [x["all_following_s"] for x in runs if x["all_following_s"] is not None]
        doc["figures"].append({"name": f"start to every slave following, {n} SITL vehicles", "unit": "s",
                               "median": round(statistics.median(ok), 2) if ok else None,
                               "runs_ok": len(ok), "runs": runs})
        print(n, [x["all_following_s"] for x in runs], flush=True)
    doc["machine_after"] = machine()
    print(write_results("sitl", doc))
    return 0


if __name__ == "__main__":
    sys.exit(main())
