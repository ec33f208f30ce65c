"""Formations in flight: formation changes, late joiners, and the slave-to-slave separation guard.

Every flight is the batch engine on the arducopter-4.7 profile, 9 UAVs, wifi_5ghz, seed 1, the
slaves broadcasting their Status every 0.5 s.  Figures per flight (from the bag's odometry):

* ``transition_s``: the planned length of the change (the master's Reform: 2 × climb + cross);
* ``closest_pair_3d_m``: the smallest 3-D distance between two airborne vehicles in Follow me
  (the goal: never under d/2 of the smaller formation);
* ``slot_error_after_m``: the largest slave's distance to its new slot, 10 s after the transition
  (the law's following lag on a moving master included);
* ``eps_mean_m``/``closest_pair_m`` for the guard cases, as ``bench_formation`` reports them.

Run: ``.venv/bin/python -m bench.bench_reform``; writes ``bench/results/reform.json``.
"""
from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import time

import numpy as np

from bench._common import commit, machine, write_results
from bench.bench_formation import closest_pair, fly, mission
from followme_core.formations import make_formation
from followme_core.headings import body_to_map
from followme_msgs_py.env import ensure_localhost_discovery

CHANGES = [("matrix 75 → linear 75", "matrix", 75.0, "linear", 75.0),
           ("matrix 75 → matrix 50", "matrix", 75.0, "matrix", 50.0),
           ("matrix 75 → circle 75", "matrix", 75.0, "circle", 75.0),
           ("linear 50 → matrix 50", "linear", 50.0, "matrix", 50.0)]
CHANGE_AT_S = 150.0  # sim s: in Follow me, the real trace's pilot flying


def follow_me_span(r, tr) -> tuple[float, float]:
    """Follow me from its start to the pilot's landing command (s): a flight's σ/ε window ends at
    the first formation change (they are measured against the setup's formation), the separation
    of a change is measured through it."""
    t0 = r.follow_window_s[0]
    return t0, (r.land_command_s if r.land_command_s is not None else float(tr.t[-1]))


def closest_3d(pos: np.ndarray, airborne: np.ndarray) -> float:
    best = math.inf
    for p, up in zip(pos, airborne):
        q = p[up]
        if len(q) < 2:
            continue
        d = np.linalg.norm(q[:, None] - q[None], axis=-1)
        np.fill_diagonal(d, np.inf)
        best = min(best, float(d.min()))
    return best


def change_flight(name: str, kind0: str, d0: float, kind1: str, d1: float) -> dict:
    from followme_sim.batch import BatchEngine

    m = mission(formation=kind0, distance_m=d0, controller="formation", governor=True, status_period_s=0.5,
                reforms=((CHANGE_AT_S, kind1, d1),))
    with tempfile.TemporaryDirectory() as tmp:
        eng = BatchEngine(m, os.path.join(tmp, "f.mcap"))
        wall0 = time.perf_counter()
        r = eng.run()
        wall = time.perf_counter() - wall0
        tr = eng.recorder.tracks()
    t0, t1 = follow_me_span(r, tr)
    sel = (tr.t >= t0) & (tr.t <= t1)
    pos = tr.pos[sel]
    rep = eng.master.formation_report()
    transition = rep["transition_s"]
    k = int(np.searchsorted(tr.t, CHANGE_AT_S + transition + 10.0))
    new = make_formation(kind1, m.n_slaves, d1).offsets
    worst = max(float(np.hypot(*(tr.pos[k, uav, :2] - tr.pos[k, 0, :2]
                                 - body_to_map(new[slot], tr.heading[k, 0]))))
                for slot, uav in enumerate(rep["slots"]) if uav is not None)
    return {"case": name, "ok": r.ok, "collisions": len(r.collisions), "transition_s": transition,
            "closest_pair_3d_m": round(closest_3d(pos, pos[:, :, 2] > 2.0), 2),
            "closest_pair_m": round(closest_pair(pos, pos[:, :, 2] > 2.0), 2),
            "half_distance_m": min(d0, d1) / 2, "slot_error_after_m": round(worst, 2),
            "slots": rep["slots"], "wall_s": round(wall, 1)}


def join_flight() -> dict:
    from followme_sim.batch import BatchEngine

    m = mission(controller="formation", governor=True, status_period_s=0.5, late_slaves=((8, 120.0),))
    with tempfile.TemporaryDirectory() as tmp:
        eng = BatchEngine(m, os.path.join(tmp, "f.mcap"))
        r = eng.run()
        tr = eng.recorder.tracks()
    joined = next(t for t, s in eng.states[8] if s == "following")
    t0, t1 = follow_me_span(r, tr)
    sel = (tr.t >= t0) & (tr.t <= t1)
    pos = tr.pos[sel]
    tr_end = eng.slaves[7].transition
    return {"case": "slave 8 starts at 120 s and joins", "ok": r.ok, "collisions": len(r.collisions),
            "following_at_s": round(joined, 1), "slot": eng.slaves[7].slot,
            "closest_pair_3d_m": round(closest_3d(pos, pos[:, :, 2] > 2.0), 2), "half_distance_m": 37.5,
            "transition_done": tr_end is None, "final_states": sorted(set(r.final_states.values()))}


def guard_flights() -> list[dict]:
    out = []
    for name, kw in (("formation", {}), ("formation + Status", dict(status_period_s=0.5)),
                     ("formation + separation guard 0.5", dict(status_period_s=0.5, separation_fraction=0.5))):
        t = time.perf_counter()
        f = fly(mission(pilot="turns", controller="formation", **kw))
        out.append({"case": f"turning pilot, {name}", "wall_s": round(time.perf_counter() - t, 1),
                    **{k: f.get(k) for k in ("eps_mean", "eps_max", "sigma_max", "closest_pair_m", "recovery_max_s",
                                             "collisions", "ok", "airtime_master_ms_per_s",
                                             "airtime_slaves_ms_per_s")}})
    return out


def main(argv=None) -> int:
    ensure_localhost_discovery()
    doc = {"benchmark": "reform", "commit": commit(), "machine_before": machine(),
           "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "changes": [], "join": None, "guard": []}
    for case in CHANGES:
        doc["changes"].append(change_flight(*case))
        print(json.dumps(doc["changes"][-1]), flush=True)
    doc["join"] = join_flight()
    print(json.dumps(doc["join"]), flush=True)
    doc["guard"] = guard_flights()
    for g in doc["guard"]:
        print(json.dumps(g), flush=True)
    doc["machine_after"] = machine()
    print(f"wrote {write_results('reform', doc)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
