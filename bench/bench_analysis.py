"""Analysis benchmark: `followme analyze` on an 11-minute (684 s) flight of 49 UAVs.

The bag is synthetic (followme_nodes.analysis.synthetic: odometry via write_odometry_batch at
10 Hz, fm_state, Coordinates every 0.25 s on the master's protocol_tx and every slave's
protocol_rx, /clock), laid out in 1 s blocks as a recorder would interleave them.  The figure is
`followme analyze BAG --json` as a whole process timed from outside, the median of ``--repeat``
runs (at least 3), every run with the machine's load beside it.  Goal: ≤ 5 s.  The in-process
analysis time and the figures' drawing time are kept as details.  ``--engine-bag PATH`` also times
the analysis of a bag written by an engine.

Run: ``.venv/bin/python -m bench.bench_analysis``; writes ``bench/results/analysis.json``.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time

from bench._common import commit, figure, followme_command, machine, repeat, run_process, write_results
from followme_nodes.analysis import analyze_bag
from followme_nodes.analysis.synthetic import SyntheticFlight, write_synthetic_bag

TARGET_S = 5.0


def time_bag(path: str, repeats: int = 3) -> tuple[dict, dict]:
    """The whole-process figure of `followme analyze --json`, and the details: in-process analysis
    times (s), the figures' drawing time, the bag's σ/ε."""

    def once():
        run = run_process(followme_command() + ["analyze", path, "--json"])
        if run.returncode != 0:
            raise SystemExit(f"followme analyze failed: {run.stderr.strip()}")
        return run

    cli_runs = repeat(repeats, once)
    fig = figure(f"followme analyze, {os.path.basename(path)}", "s", [r.wall_s for r in cli_runs], cli_runs,
                 TARGET_S, higher_is_better=False, command="followme analyze BAG --json").as_dict()
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        a = analyze_bag(path)
        runs.append(time.perf_counter() - t0)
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
        "plots_s": round(plots, 3),
        "sigma": s["sigma"], "epsilon": s["epsilon"], "lag_s": s["lag_s"],
        "coordinates_sent": s["message_loss"]["coordinates_sent"], "collisions": s["collisions"]["count"],
    }, fig


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--engine-bag", help="also time a bag written by `followme fly`")
    ap.add_argument("--keep", help="keep the synthetic bag at this path")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each timing (default %(default)s)")
    args = ap.parse_args(argv)
    out: dict = {"benchmark": "analysis", "commit": commit(), "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
                 "machine_before": machine(), "figures": []}
    with tempfile.TemporaryDirectory() as d:
        path = args.keep or os.path.join(d, "swarm49_684s.mcap")
        spec = SyntheticFlight(uavs=49, formation="matrix", distance_m=75.0, duration_s=684.0, period_s=0.25,
                               lag_s=2.0, noise_m=0.5, speed_mps=8.0, follow_start_s=20.0, follow_end_s=664.0)
        t0 = time.perf_counter()
        write_synthetic_bag(path, spec)
        write_s = round(time.perf_counter() - t0, 3)
        detail, fig = time_bag(path, args.repeat)
        out["synthetic"] = {"write_s": write_s, **detail}
        out["figures"].append(fig)
    if args.engine_bag:
        out["engine"], fig = time_bag(args.engine_bag, args.repeat)
        out["figures"].append(fig)
    out["machine_after"] = machine()
    print(json.dumps(out["figures"], indent=1))
    print(f"wrote {write_results('analysis', out)}")


if __name__ == "__main__":
    main()
