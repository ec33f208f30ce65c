"""Batch-engine benchmark: real-time factor of the whole 684 s pilot trace at N = 9, 100 and 1000,
peak RSS, bag write throughput, and a cProfile of what limits it.

Each figure is the fastest of ``--repeat`` (3) flights, each in a fresh subprocess (so peak RSS is
that flight's own; every run's RTF is kept in ``rtf_engine_all``), with the mission
defaults (matrix, 75 m, 1 s, paper law, wifi_5ghz, arducopter-4.7, dt 0.02 s) except ``uavs``
(and 20 m above 200 UAVs, see :func:`bench_mission`):
once writing a bag and once without one (``bag=None``); the difference is what recording costs, so
bag throughput = bag bytes / (wall with bag - wall without).  The machine (nproc, CPU, python,
load average before and after) is recorded beside every figure, as other jobs may share it.

Run: ``.venv/bin/python -m bench.bench_batch [--sizes 9,100,1000] [--profile-n 9]``;
writes ``bench/results/batch.json``.  Goals: RTF >= 1000 at N = 9, >= 50 at N = 1000.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import json
import os
import platform
import pstats
import resource
import subprocess
import sys
import tempfile
import time

from followme_sim.mission import Mission

GOALS = {9: 1000.0, 1000: 50.0}
HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results", "batch.json")


def bench_mission(n: int, duration: float | None, record_rate: float | None = None) -> Mission:
    """The mission defaults, except that swarms over 200 UAVs fly a 20 m matrix: at 75 m a
    1000-UAV matrix spans 2.4 km and its far corners are beyond wifi_5ghz range (loss 100 %).
    ``record_rate`` None is the default record rate (10 Hz up to 100 UAVs, 1 Hz at 1000)."""
    return Mission(uavs=n, duration_s=duration, distance_m=75.0 if n <= 200 else 20.0, record_rate_hz=record_rate)


def parse_size(spec: str) -> tuple[int, float | None]:
    """``"1000"`` → (1000, None); ``"1000@10"`` → (1000, 10.0): N UAVs, recorded at 10 Hz."""
    n, _, rate = spec.partition("@")
    return int(n), (float(rate) if rate else None)


def _commit() -> str | None:
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=os.path.dirname(HERE), capture_output=True,
                              text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None


def machine() -> dict:
    cpu = "unknown"
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"nproc": os.cpu_count(), "cpu": cpu, "python": platform.python_version(),
            "platform": platform.platform(), "loadavg": list(os.getloadavg())}


def one(n: int, bag: str | None, duration: float | None, record_rate: float | None = None) -> dict:
    """One flight in this process (the child side of :func:`measure`)."""
    from followme_sim.batch import run_batch

    m = bench_mission(n, duration, record_rate)
    t0 = time.perf_counter()
    r = run_batch(m, bag)
    total = time.perf_counter() - t0
    out = {"n": n, "sim_s": r.sim_time_s, "engine_wall_s": r.wall_time_s, "total_wall_s": total,
           "rtf_engine": r.rtf, "rtf_total": r.sim_time_s / total, "ok": r.ok,
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
           "record_rate_hz": m.record_rate_hz}
    if bag:
        out["bag_bytes"] = os.path.getsize(bag)
    return out


def measure(n: int, with_bag: bool, duration: float | None, record_rate: float | None = None,
            repeat: int = 3) -> dict:
    """The fastest of ``repeat`` fresh-process flights (wall time on a shared VM varies by ±10 %
    between identical back-to-back runs; the fastest is the least disturbed), with every run's
    real-time factor kept beside it."""
    runs = [_measure_once(n, with_bag, duration, record_rate) for _ in range(max(1, repeat))]
    best = max(runs, key=lambda r: r["rtf_engine"])
    best = dict(best, rtf_engine_all=[round(r["rtf_engine"], 1) for r in runs], repeats=len(runs))
    return best


def _measure_once(n: int, with_bag: bool, duration: float | None, record_rate: float | None) -> dict:
    cmd = [sys.executable, "-m", "bench.bench_batch", "--one", str(n)]
    if duration:
        cmd += ["--duration", str(duration)]
    if record_rate:
        cmd += ["--record-rate", str(record_rate)]
    with tempfile.TemporaryDirectory() as tmp:
        if with_bag:
            cmd += ["--bag", os.path.join(tmp, f"n{n}.mcap")]
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST", OMP_NUM_THREADS="1",
                   OPENBLAS_NUM_THREADS="1")
        load0 = os.getloadavg()[0]
        p = subprocess.run(cmd, cwd=os.path.dirname(HERE), env=env, capture_output=True, text=True, check=True)
        res = json.loads(p.stdout.strip().splitlines()[-1])
    res["loadavg_1min_before_after"] = [round(load0, 2), round(os.getloadavg()[0], 2)]
    res["command"] = " ".join(["python -m bench.bench_batch --one", str(n)] +
                              (["--duration", str(duration)] if duration else []) +
                              (["--record-rate", str(record_rate)] if record_rate else []) +
                              (["--bag X.mcap"] if with_bag else []))
    return res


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
            "command": f"python -m bench.bench_batch --profile-only --profile-n {n} --profile-duration {duration}"}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="9,100,1000,1000@10",
                    help="comma list of N, or N@HZ to record at HZ instead of the default rate")
    ap.add_argument("--duration", type=float, default=None, help="pilot duration (default: the whole trace)")
    ap.add_argument("--profile-n", default="9,1000", help="N values to profile (comma list; empty: none)")
    ap.add_argument("--profile-duration", type=float, default=120.0)
    ap.add_argument("--profile-only", action="store_true")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--bag", help=argparse.SUPPRESS)
    ap.add_argument("--record-rate", type=float, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--out", default=RESULTS)
    ap.add_argument("--repeat", type=int, default=3, help="flights per figure; the fastest is reported (default 3)")
    a = ap.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    if a.one is not None:
        print(json.dumps(one(a.one, a.bag, a.duration, a.record_rate)))
        return 0
    doc = {"benchmark": "batch engine", "machine_before": machine(), "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
           "reproduce": "make bench  (or: .venv/bin/python -m bench.bench_batch)", "runs": [], "profiles": []}
    previous = None
    if os.path.exists(a.out):
        with open(a.out) as f:
            old = json.load(f)
        if a.profile_only:
            doc = old
            doc["profiles"] = []
        else:  # the last run's figures stay beside the new ones, as the baseline
            previous = {"started": old.get("started"), "commit": old.get("commit"),
                        "runs": [{**{k: r.get(k) for k in ("n", "rtf", "rtf_no_bag", "bag_mb")},
                                  "record_rate_hz": r.get("record_rate_hz") or 10.0}  # 10 Hz: the old default
                                 for r in old.get("runs", [])]}
    if previous is not None:
        doc["previous"] = previous
    doc["commit"] = _commit()
    if not a.profile_only:
        for spec in [x for x in a.sizes.split(",") if x]:
            n, rate = parse_size(spec)
            with_bag = measure(n, True, a.duration, rate, a.repeat)
            without = measure(n, False, a.duration, rate, a.repeat)
            extra = with_bag["engine_wall_s"] - without["engine_wall_s"]
            entry = {"n": n, "record_rate_hz": with_bag.get("record_rate_hz"), "with_bag": with_bag,
                     "without_bag": without,
                     "rtf": round(with_bag["rtf_engine"], 1), "rtf_no_bag": round(without["rtf_engine"], 1),
                     "peak_rss_mb": round(with_bag["peak_rss_mb"], 1),
                     "bag_mb": round(with_bag["bag_bytes"] / 1e6, 2),
                     "bag_write_cost_s": round(extra, 3),
                     "bag_write_mb_per_s": round(with_bag["bag_bytes"] / 1e6 / extra, 1) if extra > 0 else None,
                     "goal_rtf": GOALS.get(n) if rate is None else None,
                     "goal_met": (with_bag["rtf_engine"] >= GOALS[n]) if n in GOALS and rate is None else None}
            doc["runs"].append(entry)
            print(json.dumps({k: v for k, v in entry.items() if k not in ("with_bag", "without_bag")}), flush=True)
    for n in [int(x) for x in a.profile_n.split(",") if x]:
        doc["profiles"].append(profile(n, a.profile_duration))
    doc["machine_after"] = machine()
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(doc, f, indent=1)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
