"""The vehicle model against real SITL slaves, on the setpoints SITL really got.

A SITL flight's bag holds every slave's setpoints (``/uav{i}/setpoint``, log time on the flight's
clock) and every vehicle's odometry.  This drives a one-vehicle :class:`SwarmModel` per slave with
that slave's own setpoints (position, velocity and heading, as sent), from the slave's state at its
first setpoint, and compares:

* ε of the real slave and of the model's slave against the slot of the real master (the slot the
  ε of ``bench.real_firmware`` is measured against), time-mean over the Follow-me window, m;
* the horizontal distance between the model's path and the real slave's (mean, max), m;
* each one's 99th-percentile horizontal speed, m/s.

So the follower model is judged apart from everything else (the master's flight, the protocol's
timing): when the model's slave matches the real one here but the batch engine's ε̄ does not
match SITL, the difference lies before the setpoints.  The setpoint's altitude is not used (the
slave's own altitude is held).  ENU metres, compass headings, as the bag.

Run: ``.venv/bin/python -m bench.sitl_replay BAG [--firmware arducopter-4.7]``.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from followme_core.formations import FormationKind, make_formation
from followme_msgs_py.bag import BagReader
from followme_msgs_py.vehicle_io import setpoint_from_msg
from followme_nodes.launch_common import follow_window
from followme_sim.vehicle import SwarmModel, load_profile

GRID_S = 0.1


def read_flight(path: str) -> dict:
    """TakeOff, the Follow-me window (first Coordinates to first Land, s), odometry arrays and each
    slave's setpoints as rows (log s, x, y, vx, vy, compass yaw rad; NaN velocity or yaw when none
    was sent)."""
    with BagReader(path) as r:
        takeoff, t0, t1 = follow_window(r)  # (a SITL flight has no Reform: first Coordinates to first Land)
        odo = r.odometry_arrays(r"/uav[0-9]+/odom")
        sp: dict[int, list] = {}
        for topic, t_ns, msg in r.messages([t for t in r.topics if t.endswith("/setpoint")]):
            try:
                p = setpoint_from_msg(msg)
            except ValueError:
                continue
            v = p.velocity if p.velocity is not None else (np.nan, np.nan)
            sp.setdefault(int(topic.split("/")[1][3:]), []).append(
                (t_ns * 1e-9, p.position[0], p.position[1], v[0], v[1], np.nan if p.yaw is None else p.yaw))
    if takeoff is None or t0 is None:
        raise ValueError(f"{path}: the master never sent TakeOff and Coordinates")
    master = odo["/uav0/odom"]
    t1 = t1 if t1 is not None else float(master.stamp_ns[-1]) * 1e-9
    return {"takeoff": takeoff, "window": (t0, t1), "odom": odo, "setpoints": {k: np.array(v) for k, v in sp.items()}}


def model_path(setpoints: np.ndarray, odom_t: np.ndarray, odom: np.ndarray, profile, grid: np.ndarray) -> np.ndarray:
    """The model's slave flown on a real slave's ``setpoints`` (rows as :func:`read_flight` gives
    them), from the real slave's state at the first one (``odom_t`` s; ``odom`` rows x, y, z, vx, vy,
    vz ENU m and m/s, compass heading rad), holding the real slave's altitude: its horizontal
    position on ``grid`` (s), ``(len(grid), 2)`` ENU m (NaN before the first setpoint)."""
    a = setpoints
    i0 = int(np.clip(np.searchsorted(odom_t, a[0, 0]), 0, len(odom_t) - 1))
    x0 = odom[i0]
    model = SwarmModel(1, profile=profile, dt=0.02, initial_positions=x0[None, :3], initial_yaw=x0[None, 6])
    model.vel[0] = x0[3:6]
    model.vd[0] = x0[3:5]
    model.time = float(a[0, 0])
    z = np.interp(a[:, 0], odom_t, odom[:, 2])
    path_xy = np.full((len(grid), 2), np.nan)
    j = g = 0
    while model.time < grid[-1]:
        while j < len(a) and a[j, 0] <= model.time + 1e-9:
            vel = None if np.isnan(a[j, 3]) else np.array([[a[j, 3], a[j, 4], 0.0]])
            yaw = None if np.isnan(a[j, 5]) else np.array([a[j, 5]])
            model.set_position_target(0, np.array([[a[j, 1], a[j, 2], z[j]]]), vel, yaw)
            j += 1
        model.step()
        while g < len(grid) and grid[g] <= model.time + 1e-9:
            path_xy[g] = model.pos[0, :2]
            g += 1
    return path_xy


def replay_slaves(path: str, firmware: str = "arducopter-4.7") -> list[dict]:
    """One row per slave: ε of the real slave and of the model's, path difference, speeds."""
    f = read_flight(path)
    to, (t0, t1), odo = f["takeoff"], f["window"], f["odom"]
    ids = list(to.slave_ids)
    form = make_formation(FormationKind.parse(to.formation), len(ids), to.distance)
    m = odo["/uav0/odom"]
    tm = m.stamp_ns * 1e-9
    grid = np.arange(t0, t1, GRID_S)
    mx, my = np.interp(grid, tm, m.x), np.interp(grid, tm, m.y)
    mh = np.interp(grid, tm, np.unwrap(m.heading))
    profile = load_profile(firmware)
    rows = []
    for k, uid in enumerate(ids):
        s, a = odo[f"/uav{uid}/odom"], f["setpoints"].get(uid)
        if a is None or len(a) == 0:
            continue
        ts = s.stamp_ns * 1e-9
        path_xy = model_path(a, ts, np.stack([s.x, s.y, s.z, s.vx, s.vy, s.vz, s.heading], axis=1), profile, grid)
        ox, oy = form.offsets[k]   # body frame: x right, y forward; heading compass
        slot = np.stack([mx + ox * np.cos(mh) + oy * np.sin(mh), my - ox * np.sin(mh) + oy * np.cos(mh)], axis=1)
        real = np.stack([np.interp(grid, ts, s.x), np.interp(grid, ts, s.y)], axis=1)
        apart = np.hypot(*(path_xy - real).T)
        rows.append({"uav": uid, "eps_sitl_m": float(np.hypot(*(real - slot).T).mean()),
                     "eps_model_m": float(np.nanmean(np.hypot(*(path_xy - slot).T))),
                     "path_mean_m": float(np.nanmean(apart)), "path_max_m": float(np.nanmax(apart)),
                     "speed_p99_sitl_mps": float(np.percentile(np.hypot(np.interp(grid, ts, s.vx),
                                                                        np.interp(grid, ts, s.vy)), 99)),
                     "speed_p99_model_mps": float(np.nanpercentile(np.hypot(*np.gradient(path_xy, GRID_S, axis=0).T),
                                                                   99))})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("bag")
    ap.add_argument("--firmware", default="arducopter-4.7", choices=("arducopter-4.7", "arducopter-3.5"))
    a = ap.parse_args(argv)
    try:
        rows = replay_slaves(a.bag, a.firmware)
    except (OSError, ValueError, KeyError) as exc:
        print(f"cannot replay {a.bag}: {exc}", file=sys.stderr)
        return 2
    for r in rows:
        print(f"uav{r['uav']}: ε SITL {r['eps_sitl_m']:.2f} m, model {r['eps_model_m']:.2f} m; paths apart "
              f"{r['path_mean_m']:.2f} m mean, {r['path_max_m']:.2f} max; speed p99 {r['speed_p99_sitl_mps']:.2f} / "
              f"{r['speed_p99_model_mps']:.2f} m/s")
    if rows:
        mean = {k: float(np.mean([r[k] for r in rows])) for k in ("eps_sitl_m", "eps_model_m", "path_mean_m")}
        print(f"mean: ε SITL {mean['eps_sitl_m']:.2f} m, model {mean['eps_model_m']:.2f} m, "
              f"paths apart {mean['path_mean_m']:.2f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
