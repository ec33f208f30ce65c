"""Vehicle-model benchmark: steps/s of both SwarmModel backends (numpy reference, numba kernel)
at n = 9, 100, 1000, the 684 s swarm flight, and the numba compile / cache-load time.

The machine is shared, so the two backends are measured in the same process, alternating in
short blocks (``--rounds`` rounds of numpy block, numba block); per-step times are the median
over rounds (``min`` is also kept: the least-disturbed block) and the speed-up is the median of
the per-round ratios.  Two workloads: ``step`` (``model.step()`` only) and ``target+step`` (a new
GUIDED position target to every vehicle every step, then ``step()``, as the earlier benchmark).
Compile time is measured in fresh subprocesses with an empty and then a warm numba cache.

Run: ``.venv/bin/python -m bench.bench_vehicle [--rounds 7] [--quick]``; writes
``bench/results/vehicle.json``.  Goals (model step): <= 10 us at n = 9, <= 150 us at n = 1000.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import numpy as np

from bench import _common
from followme_sim.vehicle import SwarmModel, kernels

HERE = os.path.dirname(os.path.abspath(__file__))
BACKENDS = ("numpy", "numba")
GOALS_US = {9: 10.0, 1000: 150.0}  # one model step, µs


def machine() -> dict:
    return {**_common.machine(), "numpy": np.__version__, "numba": kernels.NUMBA_VERSION}


def step_figures(steps: list[dict], load: list[float]) -> list[dict]:
    """The model-step goals, judged on the median over rounds (each round's load: the run's range)."""
    figs = []
    for n, goal in GOALS_US.items():
        r = next(x for x in steps if x["n"] == n)["numba"]
        figs.append(_common.Figure(name=f"model step, n = {n} (numba)", unit="µs", median=r["us_per_step"],
                                   runs=r["rounds_us"], loads=[load] * len(r["rounds_us"]), goal=goal,
                                   higher_is_better=False, command="python -m bench.bench_vehicle").as_dict())
    return figs


def _model(n: int, dt: float, backend: str):
    rng = np.random.default_rng(0)
    p0 = np.c_[rng.uniform(-50, 50, (n, 2)), np.full(n, 15.0)]
    return SwarmModel(n, dt=dt, initial_positions=p0, backend=backend), p0


def _block(m, p0, idx, k0: int, steps: int, targets: bool) -> float:
    """Wall seconds per step of ``steps`` steps starting at step ``k0``."""
    dt = m.dt
    t0 = time.perf_counter()
    if targets:
        off = np.zeros(3)
        for k in range(k0, k0 + steps):
            tt = k * dt
            off[0] = 5.0 * tt
            off[1] = 2.0 * np.sin(0.1 * tt)
            m.set_position_target(idx, p0 + off)
            m.step()
    else:
        for _ in range(steps):
            m.step()
    return (time.perf_counter() - t0) / steps


def compare(n: int, dt: float, rounds: int, targets: bool) -> dict:
    """Alternate numpy and numba blocks; per-step times (us) and the speed-up."""
    models = {b: _model(n, dt, b) for b in BACKENDS}
    idx = np.arange(n)
    # blocks of ~40 ms each
    steps = {"numpy": max(20, int(0.04 / (1.5e-4 + 4e-7 * n))), "numba": max(200, int(0.04 / (3e-6 + 1.5e-7 * n)))}
    k = {b: 0 for b in BACKENDS}
    for b in BACKENDS:    # warm-up (and the numba cache load)
        m, p0 = models[b]
        _block(m, p0, idx, 0, 5, targets)
        k[b] = 5
    per = {b: [] for b in BACKENDS}
    for _ in range(rounds):
        for b in BACKENDS:
            m, p0 = models[b]
            per[b].append(_block(m, p0, idx, k[b], steps[b], targets))
            k[b] += steps[b]
    ratios = [a / c for a, c in zip(per["numpy"], per["numba"])]
    out = {"n": n, "dt": dt, "workload": "target+step" if targets else "step", "rounds": rounds}
    for b in BACKENDS:
        med = float(np.median(per[b]))
        out[b] = {"us_per_step": round(med * 1e6, 2), "us_per_step_min": round(min(per[b]) * 1e6, 2),
                  "rounds_us": [round(x * 1e6, 2) for x in per[b]],
                  "steps_per_s": round(1.0 / med), "realtime_factor": round(dt / med, 1)}
    out["speedup_numba_vs_numpy"] = round(float(np.median(ratios)), 1)
    out["speedup_range"] = [round(min(ratios), 1), round(max(ratios), 1)]
    return out


def flight(n: int, dt: float, seconds: float = 684.0, backend: str = "numba") -> dict:
    """The whole flight with a target every step (numba; the numpy figure is extrapolated)."""
    m, p0 = _model(n, dt, backend)
    idx = np.arange(n)
    _block(m, p0, idx, 0, 5, True)
    steps = int(round(seconds / dt))
    t0 = time.perf_counter()
    _block(m, p0, idx, 5, steps, True)
    wall = time.perf_counter() - t0
    return {"n": n, "dt": dt, "sim_s": seconds, "backend": backend, "wall_s": round(wall, 3),
            "steps_per_s": round(steps / wall), "realtime_factor": round(seconds / wall, 1)}


_COMPILE_SNIPPET = """
import time
t0 = time.perf_counter()
from followme_sim.vehicle import SwarmModel
t1 = time.perf_counter()
m = SwarmModel(3, backend="numba")
m.step()
t2 = time.perf_counter()
m.step()
t3 = time.perf_counter()
print(t1 - t0, t2 - t1, t3 - t2)
"""


def compile_time() -> dict:
    """First-call time of the kernel with an empty numba cache (JIT compile) and a warm one."""
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        res = {}
        for label in ("cold_cache", "warm_cache"):
            out = subprocess.run([sys.executable, "-c", _COMPILE_SNIPPET], env=env, capture_output=True,
                                 text=True, check=True).stdout.split()
            imp, first, second = (float(x) for x in out)
            res[label] = {"import_s": round(imp, 3), "first_step_s": round(first, 3),
                          "second_step_us": round(second * 1e6, 1)}
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--quick", action="store_true", help="fewer rounds, no 684 s flights")
    args = ap.parse_args()
    rounds = 3 if args.quick else args.rounds
    out = {"commit": _common.commit(), "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "machine_before": machine()}
    out["compile"] = compile_time()
    out["step"] = [compare(n, 0.02, rounds, False) for n in (9, 100, 1000)]
    out["target_step"] = [compare(n, 0.02, rounds, True) for n in (9, 100, 1000)]
    if not args.quick:
        for n in (9, 1000):
            f = flight(n, 0.02)
            sps = next(r for r in out["target_step"] if r["n"] == n)["numpy"]["steps_per_s"]
            f["numpy_estimated_wall_s"] = round(f["steps_per_s"] / sps * f["wall_s"], 2)
            out[f"flight_684s_n{n}_dt0.02"] = f
        out["flight_684s_n1000_dt0.05"] = flight(1000, 0.05)
    out["machine_after"] = machine()
    out["figures"] = step_figures(out["step"], [out["machine_before"]["loadavg"][0],
                                                out["machine_after"]["loadavg"][0]])
    print(json.dumps(out, indent=1))
    print(f"wrote {_common.write_results('vehicle', out)}")


if __name__ == "__main__":
    main()
