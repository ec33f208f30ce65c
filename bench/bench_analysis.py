"""Analysis benchmark: `followme analyze` on an 11-minute (684 s) flight of 49 UAVs.

The bag is synthetic (followme_nodes.analysis.synthetic: odometry via write_odometry_batch at
10 Hz, fm_state, Coordinates every 0.25 s on the master's protocol_tx and every slave's
protocol_rx, /clock), laid out in 1 s blocks as a recorder would interleave them.  Target:
analysis ≤ 5 s.  ``--engine-bag PATH`` also times the analysis of a bag written by an engine.

Run: ``.venv/bin/python -m bench.bench_analysis``; writes ``bench/results/analysis.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

from followme_nodes.analysis import analyze_bag
from followme_nodes.analysis.synthetic import SyntheticFlight, write_synthetic_bag

TARGET_S = 5.0
CLI = "import sys; from followme_nodes.cli import main; sys.exit(main())"


def time_bag(path: str, repeats: int = 3) -> dict:
    """In-process analysis times (s), a CLI run end to end, and the figures' time."""
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        a = analyze_bag(path)
        runs.append(time.perf_counter() - t0)
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-c", CLI, "analyze", path, "--json"], capture_output=True, text=True, env=env)
    cli = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"followme analyze failed: {p.stderr.strip()}")
    with tempfile.TemporaryDirectory() as d:
        from followme_nodes.analysis.plots import write_plots

        t0 = time.perf_counter()
        write_plots(a, d)
        plots = time.perf_counter() - t0
    s = a.summary
    return {
        "bag": path, "size_mb": round(os.path.getsize(path) / 1e6, 2), "uavs": s["uavs"],
        "bag_duration_s": s["bag_duration_s"], "follow_me_s": s["duration_s"], "samples": s["samples"],
        "analysis_s": {"median": round(statistics.median(runs), 3), "max": round(max(runs), 3),
                       "runs": [round(r, 3) for r in runs]},
        "cli_json_end_to_end_s": round(cli, 3), "plots_s": round(plots, 3),
        "within_target": max(runs) <= TARGET_S,
        "sigma": s["sigma"], "epsilon": s["epsilon"], "lag_s": s["lag_s"],
        "coordinates_sent": s["message_loss"]["coordinates_sent"], "collisions": s["collisions"]["count"],
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine-bag", help="also time a bag written by `followme fly`")
    ap.add_argument("--keep", help="keep the synthetic bag at this path")
    args = ap.parse_args(argv)
    out: dict = {"target_s": TARGET_S, "python": platform.python_version(), "machine": platform.machine(),
                 "cpus": os.cpu_count()}
    with tempfile.TemporaryDirectory() as d:
        path = args.keep or os.path.join(d, "swarm49_684s.mcap")
        spec = SyntheticFlight(uavs=49, formation="matrix", distance_m=75.0, duration_s=684.0, period_s=0.25,
                               lag_s=2.0, noise_m=0.5, speed_mps=8.0, follow_start_s=20.0, follow_end_s=664.0)
        t0 = time.perf_counter()
        write_synthetic_bag(path, spec)
        out["synthetic"] = {"write_s": round(time.perf_counter() - t0, 3), **time_bag(path)}
    if args.engine_bag:
        out["engine"] = time_bag(args.engine_bag)
    os.makedirs(os.path.join(os.path.dirname(__file__), "results"), exist_ok=True)
    dst = os.path.join(os.path.dirname(__file__), "results", "analysis.json")
    with open(dst, "w") as f:
        json.dump(out, f, indent=1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
