"""Formation-keeping benchmark: follower laws on the same flights, side by side.

Every flight is the batch engine on the arducopter-4.7 profile, wifi_5ghz, seed 1, the whole pilot
trace, 9 UAVs in a 3×3 matrix at 75 m unless the case says otherwise.  For each flight it
records, over the Follow-me window:

* ε̄ (the paper's table figure: mean across slaves of each slave's time-mean ε), ε max and σ max
  (the largest sample of any slave at any time), in metres;
* the closest horizontal distance between any two airborne vehicles (master included), m;
* on the turning pilot, per turn, how long after the turn's end the worst slave's ε stays ≥ 2 m, s;
* collisions (< 5 m horizontal, 20 m vertical) counted by the engine.

Run: ``.venv/bin/python -m bench.bench_formation [--only real,turns,grid,dense]``; writes
``bench/results/formation.json``.  The figures are simulated (no timing): machine load does not
change them.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import tempfile
import time
from typing import Any

import numpy as np

from bench.bench_batch import _commit

HERE = os.path.dirname(os.path.abspath(__file__))
RESULTS = os.path.join(HERE, "results", "formation.json")
RECOVERY_BELOW_M = 2.0


def mission(**changes: Any):
    """The benchmark's mission: the defaults above, with ``changes``."""
    from followme_sim.mission import Mission

    base = dict(uavs=9, distance_m=75.0, formation="matrix", loss="wifi_5ghz", seed=1, firmware="arducopter-4.7",
                collision_horizontal_m=5.0, collision_vertical_m=20.0)
    base.update(changes)
    return Mission(**base)


def closest_pair(pos: np.ndarray, airborne: np.ndarray) -> float:
    """Smallest horizontal distance (m) between two airborne vehicles over samples (T, n, 3)."""
    best = math.inf
    for p, up in zip(pos, airborne):
        q = p[up, :2]
        if len(q) < 2:
            continue
        d = np.hypot(q[:, None, 0] - q[None, :, 0], q[:, None, 1] - q[None, :, 1])
        np.fill_diagonal(d, np.inf)
        best = min(best, float(d.min()))
    return best


def recovery_times(t: np.ndarray, eps: np.ndarray, turns: list[tuple[float, float]], below_m: float = RECOVERY_BELOW_M
                   ) -> list[float]:
    """For each turn (start s, end s; flight clock): seconds from its end until the worst slave's ε
    first drops under ``below_m`` (0 if it already is; inf if not before the next turn starts)."""
    worst = eps.max(axis=1)
    out = []
    for k, (_start, end) in enumerate(turns):
        horizon = turns[k + 1][0] if k + 1 < len(turns) else math.inf
        sel = (t >= end) & (t < horizon)
        if not sel.any():
            continue
        under = np.flatnonzero(worst[sel] < below_m)
        out.append(float(t[sel][under[0]] - end) if under.size else math.inf)
    return out


def fly(m, pair_distance: bool = True) -> dict:
    """Fly ``m`` with the batch engine; the benchmark's figures for it."""
    from followme_sim.batch import BatchEngine
    from followme_sim.pilot.remote import TurningPilot

    with tempfile.TemporaryDirectory() as tmp:
        eng = BatchEngine(m, os.path.join(tmp, "f.mcap"))
        r = eng.run()
        tracks = eng.recorder.tracks()
    e = r.errors
    out: dict[str, Any] = {"ok": r.ok, "collisions": len(r.collisions), "sim_s": round(r.sim_time_s, 1),
                           "wall_s": round(r.wall_time_s, 2)}
    if e is None:
        out["note"] = "; ".join(r.notes)
        return out
    out.update(eps_mean=e.epsilon_overall.mean, eps_max=e.series_epsilon.max, sigma_mean=e.sigma_overall.mean,
               sigma_max=e.series_sigma.max)
    t0, t1 = r.follow_window_s
    if pair_distance:
        sel = (tracks.t >= t0) & (tracks.t <= t1)
        pos = tracks.pos[sel]
        out["closest_pair_m"] = closest_pair(pos, pos[:, :, 2] > 2.0)
    pilot = eng.world.pilot
    if isinstance(pilot, TurningPilot) and pilot.start_time is not None:
        turns = [(pilot.start_time + w[0], pilot.start_time + w[1]) for w in pilot.turn_windows()]
        rec = recovery_times(e.t, e.epsilon, [w for w in turns if w[1] < t1])
        out["recovery_s"] = [round(x, 1) for x in rec]
        out["recovery_max_s"] = max(rec) if rec else None
    return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in out.items()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=RESULTS)
    a = ap.parse_args(argv)
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    doc = {"benchmark": "formation keeping", "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "commit": _commit(),
           "reproduce": ".venv/bin/python -m bench.bench_formation", "cases": []}
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    with open(a.out, "w") as f:
        json.dump(doc, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
