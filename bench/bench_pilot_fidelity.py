"""How closely the simulated master, flown by the real pilot's sticks, reproduces the real flight.

Flies vehicle 0 in LOITER from the shipped trace's RC rows (open loop, as ArduSim does) and
compares it with the trace's own GPS telemetry: horizontal path error at the GPS sample times,
altitude error, speed profile and distance flown.  Writes bench/results/pilot_fidelity.json.

    .venv/bin/python -m bench.bench_pilot_fidelity
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

from bench._common import Figure, commit, machine, write_results
from followme_sim.mission import Mission
from followme_sim.pilot import load_trace
from followme_sim.world import World


def fidelity(loit_speed_cms: float, dt_s: float = 0.02, until_s: float | None = None) -> dict:
    """Fly the trace's sticks and compare with its GPS track (ENU m, s)."""
    world = World(Mission(uavs=2, pilot="sticks", loit_speed_cms=loit_speed_cms, dt_s=dt_s))
    trace = load_trace(None)
    real = world.frame.wgs84_to_enu(trace.gps_lat, trace.gps_lon, trace.gps_alt_abs)
    end = trace.rc_t[-1] if until_s is None else until_s
    world.start_pilot()
    t, pos, speed = [], [], []
    while world.time < end:
        world.step()
        t.append(world.time)
        pos.append(world.model.pos[0].copy())
        speed.append(float(np.hypot(*world.model.vel[0, :2])))
    t, pos, speed = np.asarray(t), np.asarray(pos), np.asarray(speed)
    air = (trace.gps_t > trace.takeoff_time) & (trace.gps_t < min(trace.landing_time, end))
    sim = np.column_stack([np.interp(trace.gps_t, t, pos[:, j]) for j in range(3)])
    err = np.hypot(*(sim[:, :2] - real[:, :2]).T)[air]
    alt = np.abs(sim[:, 2] - trace.gps_rel_alt)[air]
    sim_speed = np.interp(trace.gps_t, t, speed)[air]
    inside = trace.gps_t <= end
    return {
        "loit_speed_cms": loit_speed_cms, "dt_s": dt_s, "flight_s": round(float(end), 1),
        "path_error_m": {"mean": round(float(err.mean()), 2), "max": round(float(err.max()), 2)},
        "altitude_error_m": {"mean": round(float(alt.mean()), 2), "max": round(float(alt.max()), 2)},
        "speed_mps": {"sim_mean": round(float(sim_speed.mean()), 2),
                      "real_mean": round(float(trace.gps_speed[air].mean()), 2),
                      "sim_max": round(float(speed.max()), 2),
                      "real_max": round(float(trace.gps_speed[inside].max()), 2),
                      "correlation": round(float(np.corrcoef(sim_speed, trace.gps_speed[air])[0, 1]), 3)},
        "distance_m": {"sim": round(float(np.sum(np.hypot(*np.diff(pos[:, :2], axis=0).T))), 0),
                       "real": round(float(np.sum(np.hypot(*np.diff(real[inside, :2], axis=0).T))), 0)},
    }


def main() -> None:
    """Figures: the path error over the first 120 s and the whole trace at LOIT_SPEED 500 cm/s
    (the default), deterministic, so one run each and no goal; 1250 cm/s is kept as a detail."""
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    runs = [fidelity(500.0, until_s=120.0), fidelity(500.0), fidelity(1250.0)]
    load = [round(load0, 2), round(os.getloadavg()[0], 2)]
    figures = [Figure(name=f"master path error, mean over {r['flight_s']:g} s", unit="m",
                      median=r["path_error_m"]["mean"], runs=[r["path_error_m"]["mean"]], loads=[load],
                      command="python -m bench.bench_pilot_fidelity").as_dict() for r in runs[:2]]
    doc = {"benchmark": "pilot fidelity", "commit": commit(), "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
           "machine_before": machine(), "wall_s": round(time.perf_counter() - t0, 1), "figures": figures,
           "runs": runs}
    print(json.dumps(doc, indent=2))
    print(f"wrote {write_results('pilot_fidelity', doc)}")


if __name__ == "__main__":
    main()
