"""Batch-engine benchmark: real-time factor of `followme fly --engine batch` over the whole
pilot trace at N = 9, 100 and 1000, as a whole process timed from outside.

Each figure is the median of ``--repeat`` runs (at least 3) of the command a user types, timed from
its start to its exit (bag closed, σ/ε computed), with every run and the machine's load beside it.
RTF = simulated seconds (the flight's own ``sim_time_s``) / that wall time.  The mission is the
default (matrix, 75 m, 1 s, paper law, wifi_5ghz, arducopter-4.7) except ``uavs``, and a 20 m
matrix above 200 UAVs (at 75 m a 1000-UAV matrix spans 2.4 km, beyond wifi_5ghz range).
``--profile-n`` adds a cProfile of the engine alone (a diagnostic, not a figure).

Run: ``.venv/bin/python -m bench.bench_batch [--sizes 9,100,1000] [--repeat 5]``;
writes ``bench/results/batch.json``.  Goals: RTF >= 1000 at N = 9, >= 50 at N = 1000.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import sys
import tempfile
import time

from bench._common import commit, flight_figure, machine, write_results
from followme_sim.mission import Mission

GOALS = {9: 1000.0, 1000: 50.0}
NOTES = ["A fresh process spends about 2 s before the flight starts (interpreter, imports, numba loading its "
         "compiled kernels from the cache): docs/batch-engine.md breaks the time down."]
HERE = os.path.dirname(os.path.abspath(__file__))


def distance_m(n: int) -> float:
    """75 m (the default) up to 200 UAVs, then 20 m, so the whole matrix stays in radio range."""
    return 75.0 if n <= 200 else 20.0


def bench_mission(n: int, duration: float | None) -> Mission:
    return Mission(uavs=n, duration_s=duration, distance_m=distance_m(n))


def fly_args(n: int, duration: float | None) -> list[str]:
    return (["fly", "--engine", "batch", "--no-progress", "--uavs", str(n), "--distance", f"{distance_m(n):g}"]
            + (["--duration", f"{duration:g}"] if duration else []))


def profile(n: int, duration: float, top: int = 20) -> dict:
    from followme_sim.batch import run_batch

    with tempfile.TemporaryDirectory() as tmp:
        pr = cProfile.Profile()
        pr.enable()
        r = run_batch(bench_mission(n, duration), os.path.join(tmp, "p.mcap"))
        pr.disable()
    s = io.StringIO()
    st = pstats.Stats(pr, stream=s)
    total = sum(v[2] for v in st.stats.values())  # type: ignore[attr-defined]
    rows = []
    for (file, line, func), (_cc, nc, tt, ct, _callers) in sorted(st.stats.items(),  # type: ignore[attr-defined]
                                                                 key=lambda kv: -kv[1][2])[:top]:
        rows.append({"function": f"{os.path.relpath(file, os.path.dirname(HERE)) if file.startswith('/') else file}"
                                 f":{line}({func})", "calls": nc, "tottime_s": round(tt, 3),
                     "cumtime_s": round(ct, 3), "share_of_total": round(tt / total, 3) if total else None})
    return {"n": n, "duration_s": duration, "sim_s": r.sim_time_s, "profiled_wall_s": r.wall_time_s,
            "total_tottime_s": round(total, 3), "top_by_tottime": rows,
            "command": f"python -m bench.bench_batch --sizes '' --profile-n {n} --profile-duration {duration}"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="9,100,1000", help="comma list of swarm sizes N")
    ap.add_argument("--duration", type=float, default=None, help="pilot duration (default: the whole trace)")
    ap.add_argument("--repeat", type=int, default=5, help="runs per figure, at least 3 (default %(default)s)")
    ap.add_argument("--profile-n", default="", help="N values whose engine is also profiled (comma list)")
    ap.add_argument("--profile-duration", type=float, default=120.0)
    ap.add_argument("--out", default=None, help="results file (default bench/results/batch.json)")
    a = ap.parse_args(argv)
    doc = {"benchmark": "batch engine", "commit": commit(), "machine_before": machine(),
           "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "figures": [], "profiles": [], "notes": NOTES}
    for n in [int(x) for x in a.sizes.split(",") if x]:
        fig = flight_figure(n, fly_args(n, a.duration), None if a.duration else GOALS.get(n), a.repeat)
        doc["figures"].append(fig)
        print(f"N = {n}: median {fig['median']:.1f}x, runs {fig['runs']}, load {fig['loads']}", flush=True)
    for n in [int(x) for x in a.profile_n.split(",") if x]:
        doc["profiles"].append(profile(n, a.profile_duration))
    doc["machine_after"] = machine()
    print(f"wrote {write_results('batch', doc, a.out)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
