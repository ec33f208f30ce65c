"""Vehicle-model benchmark: steps/s for n = 9, 100, 1000 and the 684 s swarm flight.

Run: ``.venv/bin/python -m bench.bench_vehicle``; writes ``bench/results/vehicle.json``.
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

from followme_sim.vehicle import SwarmModel


def bench(n: int, dt: float, seconds: float) -> dict:
    """Fly ``n`` airborne vehicles in GUIDED with a new position target every step."""
    rng = np.random.default_rng(0)
    p0 = np.c_[rng.uniform(-50, 50, (n, 2)), np.full(n, 15.0)]
    m = SwarmModel(n, dt=dt, initial_positions=p0)
    idx = np.arange(n)
    steps = int(round(seconds / dt))
    t0 = time.perf_counter()
    for k in range(steps):
        tt = k * dt
        tgt = p0 + np.array([5.0 * tt, 2.0 * np.sin(0.1 * tt), 0.0])
        m.set_position_target(idx, tgt)
        m.step()
    wall = time.perf_counter() - t0
    return {"n": n, "dt": dt, "sim_s": seconds, "wall_s": wall, "steps_per_s": steps / wall,
            "realtime_factor": seconds / wall}


def main() -> None:
    out = {"runs": [bench(n, 0.02, 60.0) for n in (9, 100, 1000)]}
    out["flight_684s_n1000_dt0.02"] = bench(1000, 0.02, 684.0)
    out["flight_684s_n1000_dt0.05"] = bench(1000, 0.05, 684.0)
    os.makedirs(os.path.join(os.path.dirname(__file__), "results"), exist_ok=True)
    path = os.path.join(os.path.dirname(__file__), "results", "vehicle.json")
    with open(path, "w") as f:
        json.dump(out, f, indent=1)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
