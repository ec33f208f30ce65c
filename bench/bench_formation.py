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

from bench._common import commit as _commit
from followme_msgs_py.env import ensure_localhost_discovery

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
                           "wall_s": round(r.wall_time_s, 2),
                           "coordinates_sent": eng.master.counters["coordinates_sent"],
                           "coordinates_early": eng.master.counters["coordinates_early"],
                           "coordinates_repeated": eng.master.counters["coordinates_repeated"],
                           # 802.11a air time of every transmission, per second of flight (master; all slaves)
                           "airtime_master_ms_per_s": round(1e3 * eng.world.radio.stats.airtime_s[0] / r.sim_time_s, 3),
                           "airtime_slaves_ms_per_s": round(1e3 * eng.world.radio.stats.airtime_s[1:].sum()
                                                            / r.sim_time_s, 3)}
    if e is None:
        out["note"] = "; ".join(r.notes)
        return out
    out.update(eps_mean=e.epsilon_overall.mean, eps_max=e.series_epsilon.max, sigma_mean=e.sigma_overall.mean,
               sigma_max=e.series_sigma.max)
    t0, t1 = r.follow_window_s
    if pair_distance:
        sel = np.flatnonzero((tracks.t >= t0) & (tracks.t <= t1))
        if m.uavs > 100:  # n² distances a sample: every 10th record sample of a large swarm
            sel = sel[::10]
            out["closest_pair_sampled_every_s"] = round(10.0 / m.record_rate_hz, 2)
        pos = tracks.pos[sel]
        out["closest_pair_m"] = closest_pair(pos, pos[:, :, 2] > 2.0)
    pilot = eng.world.pilot
    if isinstance(pilot, TurningPilot) and pilot.start_time is not None:
        turns = [(pilot.start_time + w[0], pilot.start_time + w[1]) for w in pilot.turn_windows()]
        rec = recovery_times(e.t, e.epsilon, [w for w in turns if w[1] < t1])
        out["recovery_s"] = [round(x, 1) for x in rec]
        out["recovery_max_s"] = max(rec) if rec else None
    return {k: (round(v, 3) if isinstance(v, float) else v) for k, v in out.items()}


LAWS = {"predictive": dict(controller="predictive"), "formation": dict(controller="formation"),
        "formation+governor": dict(controller="formation", governor=True)}


def cases(groups: set[str]) -> list[tuple[str, str, dict]]:
    """(group, law, mission changes) of every flight of the benchmark."""
    out: list[tuple[str, str, dict]] = []
    if "real" in groups:
        for period in (0.25, 0.5, 1.0, 2.0):
            for law, kw in LAWS.items():
                out.append(("real", law, dict(kw, period_s=period)))
    if "turns" in groups:
        out.append(("turns", "paper", dict(controller="paper", pilot="turns")))
        out.append(("turns", "predictive+governor", dict(controller="predictive", governor=True, pilot="turns")))
        for law, kw in LAWS.items():
            out.append(("turns", law, dict(kw, pilot="turns")))
        out.append(("turns", "formation+separation guard", dict(LAWS["formation"], pilot="turns", status_period_s=0.5,
                                                                separation_fraction=0.5)))
    if "grid" in groups:
        # the paper grids' geometries (sweeps/*.yaml, arducopter-4.7), flown with the recommended law
        geometries = ([("matrix", 9, 75.0, p) for p in (0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 1.75, 2.0)]
                      + [("linear", n, 75.0, 1.0) for n in (3, 5, 7, 9, 11, 13, 15)]
                      + [("matrix", 9, d, 1.0) for d in (25.0, 50.0, 100.0, 125.0, 150.0, 160.0, 225.0)]
                      + [("matrix", n, 75.0, 1.0) for n in (25, 49)]
                      + [(f, 9, 50.0, 1.0) for f in ("linear", "matrix", "circle")])
        for formation, n, d, period in geometries:
            out.append(("grid", "formation+governor", dict(LAWS["formation+governor"], formation=formation, uavs=n,
                                                           distance_m=d, period_s=period, telemetry_hz=4.0,
                                                           speed_mps=10.0)))
    if "dense" in groups:
        for law in ("predictive", "formation+governor"):
            out.append(("dense", law, dict(LAWS[law], uavs=1000, distance_m=20.0)))
    return out


def goals(results: list[dict]) -> list[dict]:
    """Each goal of the benchmark, its measured value and whether it is met."""
    defaults = mission().to_dict()

    def find(group, law, **kw):
        for r in results:
            if r["group"] == group and r["law"] == law and all(
                    r["mission"].get(k, defaults.get(k)) == v for k, v in kw.items()):
                return r
        return None

    out = []

    def goal(text, value, ok):
        out.append({"goal": text, "value": value, "met": bool(ok) if value is not None else None})

    for law in ("formation", "formation+governor"):
        r1, r2 = find("real", law, period_s=1.0), find("real", law, period_s=2.0)
        if r1:
            goal(f"{law}, real trace, T = 1 s: eps mean <= 0.2 m", r1["eps_mean"], r1["eps_mean"] <= 0.2)
            goal(f"{law}, real trace, T = 1 s: eps max <= 2 m", r1["eps_max"], r1["eps_max"] <= 2.0)
            goal(f"{law}, real trace, T = 1 s: sigma max <= 1 m", r1["sigma_max"], r1["sigma_max"] <= 1.0)
        if r2:
            goal(f"{law}, real trace, T = 2 s: eps mean <= 0.5 m", r2["eps_mean"], r2["eps_mean"] <= 0.5)
        series = [find("real", law, period_s=p) for p in (0.25, 0.5, 1.0, 2.0)]
        if all(series):
            means = [r["eps_mean"] for r in series]
            goal(f"{law}, real trace: eps mean falls as the rate rises (T = 2, 1, 0.5, 0.25 s)", means[::-1],
                 all(a <= b for a, b in zip(means, means[1:])))
    on, off = find("turns", "formation+governor"), find("turns", "formation")
    if on:
        goal("turning pilot, governor on: eps mean <= 1 m", on["eps_mean"], on["eps_mean"] <= 1.0)
        goal("turning pilot, governor on: eps max <= 5 m", on["eps_max"], on["eps_max"] <= 5.0)
    if off:
        goal("turning pilot, governor off: eps mean <= 6 m", off["eps_mean"], off["eps_mean"] <= 6.0)
        goal("turning pilot, governor off: worst slave under 2 m within 8 s of each turn's end",
             off.get("recovery_max_s"), (off.get("recovery_max_s") or math.inf) <= 8.0)
    for law in ("formation", "formation+governor"):
        r = find("turns", law)
        if r:
            goal(f"turning pilot, {law}: no two vehicles closer than d/2 (37.5 m)", r["closest_pair_m"],
                 r["closest_pair_m"] >= 37.5)
    grid = [r for r in results if r["group"] == "grid"]
    if grid:
        worst = min(grid, key=lambda r: r["closest_pair_m"] / (r["mission"]["distance_m"] / 2))
        ratio = worst["closest_pair_m"] / (worst["mission"]["distance_m"] / 2)
        goal(f"paper grids ({len(grid)} flights), formation+governor: closest pair / (d/2) >= 1",
             round(ratio, 3), ratio >= 1.0)
    dense = find("dense", "formation+governor")
    if dense:
        goal("1000 UAVs, 20 m matrix, formation+governor: 0 collisions (< 5 m)", dense["collisions"],
             dense["collisions"] == 0)
    return out


def _fmt(v: Any, digits: int = 2) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return "∞" if math.isinf(v) else f"{v:.{digits}f}"
    return str(v)


def tables(doc: dict) -> str:
    """The benchmark's results as Markdown tables (docs/formation-control.md)."""
    res = doc.get("results", [])
    lines = ["| flight | law | ε̄ (m) | ε max (m) | σ max (m) | closest pair (m) | Coordinates sent (early, repeated) |",
             "|---|---|---|---|---|---|---|"]
    for r in res:
        if r["group"] not in ("real", "turns"):
            continue
        m = r["mission"]
        flight = ("real trace" if r["group"] == "real" else "turning pilot") + f", T = {m.get('period_s', 1.0):g} s"
        lines.append(f"| {flight} | {r['law']} | {_fmt(r.get('eps_mean'))} | {_fmt(r.get('eps_max'))} | "
                     f"{_fmt(r.get('sigma_max'))} | {_fmt(r.get('closest_pair_m'), 1)} | "
                     f"{r.get('coordinates_sent')} ({r.get('coordinates_early')}, "
                     f"{r.get('coordinates_repeated', 0)}) |")
    turns = [r for r in res if r["group"] == "turns"]
    if turns:
        lines += ["", "| turning pilot, T = 1 s | worst slave back under 2 m after each turn's end (s) |", "|---|---|"]
        for r in turns:
            lines.append(f"| {r['law']} | {', '.join(_fmt(x, 1) for x in r.get('recovery_s', []))} |")
    grid = [r for r in res if r["group"] == "grid"]
    if grid:
        lines += ["", "| paper-grid geometry (formation+governor) | T (s) | ε̄ (m) | ε max (m) | closest pair (m) "
                      "| d/2 (m) |", "|---|---|---|---|---|---|"]
        for r in grid:
            m = r["mission"]
            geo = f"{m.get('formation', 'matrix')}, {m.get('uavs', 9)} UAVs, d = {m['distance_m']:g} m"
            lines.append(f"| {geo} | {m.get('period_s', 1.0):g} | {_fmt(r.get('eps_mean'))} | "
                         f"{_fmt(r.get('eps_max'))} | {_fmt(r.get('closest_pair_m'), 1)} | {m['distance_m'] / 2:g} |")
    dense = [r for r in res if r["group"] == "dense"]
    if dense:
        lines += ["", "| 1000 UAVs, 20 m matrix | ε̄ (m) | ε max (m) | collisions < 5 m | closest pair (m) |",
                  "|---|---|---|---|---|"]
        for r in dense:
            lines.append(f"| {r['law']} | {_fmt(r.get('eps_mean'))} | {_fmt(r.get('eps_max'))} | "
                         f"{r.get('collisions')} | {_fmt(r.get('closest_pair_m'), 1)} |")
    goals_ = doc.get("goals", [])
    if goals_:
        lines += ["", "| goal | measured | met |", "|---|---|---|"]
        for g in goals_:
            v = g["value"]
            shown = ", ".join(_fmt(x) for x in v) if isinstance(v, list) else _fmt(v)
            lines.append(f"| {g['goal']} | {shown} | {'yes' if g['met'] else 'no' if g['met'] is not None else '–'} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", default="real,turns,grid,dense", help="comma list of groups (default: all)")
    ap.add_argument("--out", default=RESULTS)
    ap.add_argument("--tables", action="store_true",
                    help="score the goals of the results file again (rewriting it), print it as Markdown tables, exit")
    a = ap.parse_args(argv)
    if a.tables:
        with open(a.out) as f:
            doc = json.load(f)
        doc["goals"] = goals(doc["results"])
        with open(a.out, "w") as f:
            json.dump(doc, f, indent=1)
        print(tables(doc))
        return 0
    ensure_localhost_discovery()
    groups = {g for g in a.only.split(",") if g}
    old: list[dict] = []
    if os.path.exists(a.out):
        with open(a.out) as f:
            old = [r for r in json.load(f).get("results", []) if r["group"] not in groups]
    doc = {"benchmark": "formation keeping", "started": time.strftime("%Y-%m-%dT%H:%M:%S"), "commit": _commit(),
           "reproduce": ".venv/bin/python -m bench.bench_formation [--only real,turns,grid,dense]",
           "defaults": mission().to_dict(), "results": old}
    os.makedirs(os.path.dirname(a.out), exist_ok=True)
    for group, law, kw in cases(groups):
        m = mission(**kw)
        figures = fly(m)
        changed = {k: v for k, v in m.to_dict().items() if v != doc["defaults"].get(k)}
        doc["results"].append({"group": group, "law": law, "mission": dict(changed, distance_m=m.distance_m),
                               **figures})
        print(json.dumps(doc["results"][-1]), flush=True)
        doc["goals"] = goals(doc["results"])
        with open(a.out, "w") as f:  # after every flight: a long run keeps what it has
            json.dump(doc, f, indent=1)
    doc["goals"] = goals(doc["results"])
    doc["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S")
    with open(a.out, "w") as f:
        json.dump(doc, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
