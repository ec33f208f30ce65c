"""Sweeps on Dask against local processes: the per-run overhead of ``followme sweep --executor dask``.

Each measurement is one whole ``followme sweep`` process (start to exit, every bag closed and every
results row written) on a grid of K identical-cost short flights (3 UAVs, 20 s, batch engine), two
at a time: ``--jobs 2`` (local subprocesses) or ``--executor dask --jobs 2`` (a LocalCluster of 2
single-threaded workers on 127.0.0.1, started and closed by the sweep).  With K and 2K runs, the
slope (T(2K) − T(K)) / K is the wall time each extra run costs and the intercept the fixed cost;
the per-run overhead of Dask is its slope minus the local one, its fixed overhead the intercept
difference (cluster start-up and shut-down), also timed alone (a process that starts the 2-worker
cluster, runs one trivial task and closes it).  Median of 3 of each, every run listed with the load.

    .venv/bin/python -m bench.bench_cluster [--runs K] [--times 3]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from bench._common import commit, followme_command, machine, repeat, run_process, write_results  # noqa: E402

FLIGHT = ["--uavs", "3", "--duration", "20", "--dt", "0.05", "--engine", "batch"]


def sweep_command(k: int, executor: str, out: str) -> list[str]:
    seeds = ",".join(str(s) for s in range(1, k + 1))  # K runs of the same cost: only the seed differs
    cmd = followme_command() + ["sweep", *FLIGHT, "--seed", seeds, "--jobs", "2", "--out", out, "--no-progress"]
    return cmd + (["--executor", "dask"] if executor == "dask" else [])


def measure(k: int, executor: str, times: int) -> dict:
    def once():
        with tempfile.TemporaryDirectory() as tmp:
            run = run_process(sweep_command(k, executor, os.path.join(tmp, "sweep")))
            if run.returncode != 0:
                raise SystemExit(f"followme sweep ({executor}) failed (exit {run.returncode}): "
                                 f"{run.stderr.strip()[-500:]}")
            return run

    runs = repeat(times, once)
    walls = [round(r.wall_s, 3) for r in runs]
    return {"executor": executor, "runs_in_grid": k, "median_wall_s": round(statistics.median(walls), 3),
            "wall_s": walls, "load_before_after": [[r.load_before, r.load_after] for r in runs]}


CLUSTER_ONLY = ("import time\n"
                "if __name__ == '__main__':\n"
                "    t0 = time.perf_counter()\n"
                "    from distributed import Client\n"
                "    from followme_nodes.sweep_dask import local_cluster\n"
                "    with local_cluster(2) as cluster, Client(cluster) as client:\n"
                "        client.wait_for_workers(2)\n"
                "        assert client.submit(abs, -1).result() == 1\n")


def cluster_start_stop(times: int) -> dict:
    """A whole process that starts the sweep's 2-worker LocalCluster, runs one trivial task, closes it."""
    with tempfile.TemporaryDirectory() as tmp:
        script = os.path.join(tmp, "cluster_only.py")
        with open(script, "w") as f:
            f.write(CLUSTER_ONLY)
        runs = repeat(times, lambda: run_process([sys.executable, script]))
    walls = [round(r.wall_s, 3) for r in runs]
    return {"median_wall_s": round(statistics.median(walls), 3), "wall_s": walls,
            "load_before_after": [[r.load_before, r.load_after] for r in runs]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=4, help="K: the smaller grid's runs (the larger has 2K)")
    ap.add_argument("--times", type=int, default=3, help="repetitions of each measurement")
    ap.add_argument("--out", default=None, help="results file (default bench/results/cluster.json)")
    a = ap.parse_args()
    k = a.runs
    doc = {"benchmark": "cluster", "commit": commit(), "machine": machine(),
           "flight": "followme fly " + " ".join(FLIGHT) + " --seed S", "measurements": []}
    for executor in ("local", "dask"):
        for size in (k, 2 * k):
            m = measure(size, executor, a.times)
            doc["measurements"].append(m)
            print(f"{executor:5} K={size}: median {m['median_wall_s']:.1f} s {m['wall_s']}", flush=True)
    doc["local_cluster_start_task_close"] = cluster_start_stop(a.times)
    print(f"LocalCluster start + 1 task + close: {doc['local_cluster_start_task_close']['wall_s']}", flush=True)
    t = {(m["executor"], m["runs_in_grid"]): m["median_wall_s"] for m in doc["measurements"]}
    fit = {}
    for executor in ("local", "dask"):
        slope = (t[(executor, 2 * k)] - t[(executor, k)]) / k
        fit[executor] = {"per_run_s": round(slope, 3), "fixed_s": round(t[(executor, k)] - slope * k, 3)}
    doc["fit"] = fit
    doc["dask_overhead"] = {"per_run_s": round(fit["dask"]["per_run_s"] - fit["local"]["per_run_s"], 3),
                            "fixed_s": round(fit["dask"]["fixed_s"] - fit["local"]["fixed_s"], 3)}
    doc["machine"]["loadavg_after"] = [round(x, 2) for x in os.getloadavg()]
    path = write_results("cluster", doc, a.out)
    print(f"per run: local {fit['local']['per_run_s']:.2f} s, dask {fit['dask']['per_run_s']:.2f} s "
          f"(overhead {doc['dask_overhead']['per_run_s']:+.2f} s); fixed: local {fit['local']['fixed_s']:.1f} s, "
          f"dask {fit['dask']['fixed_s']:.1f} s; written to {path}")


if __name__ == "__main__":
    main()
