"""Replay a recorded ArduCopter SITL command sequence into :class:`SwarmModel`.

Recordings (``test/data/arducopter-sitl*/*.csv[.gz]``) are north/east/up; this
module converts them to ENU (x east, y north, z up) and yaw to compass radians.
"""
from __future__ import annotations

import csv
import gzip
import io

import numpy as np

from .model import SwarmModel
from .modes import Mode
from .params import FirmwareProfile, load_profile


def load_recording(path: str) -> dict[str, np.ndarray]:
    """Read a recording CSV (optionally gzipped) into column arrays (NaN for blanks)."""
    opener = gzip.open if str(path).endswith(".gz") else open
    with opener(path, "rt") as f:
        rows = list(csv.reader(io.StringIO(f.read())))
    head, body = rows[0], rows[1:]
    out: dict[str, np.ndarray] = {}
    for j, k in enumerate(head):
        col = [r[j] if j < len(r) else "" for r in body]
        try:
            out[k] = np.array([float(x) if x != "" else np.nan for x in col])
        except ValueError:
            out[k] = np.array(col)
    return out


def enu(rec: dict[str, np.ndarray], prefix: str) -> np.ndarray:
    """``(N, 3)`` ENU from ``{prefix}_n_m, _e_m, _u_m`` (or ``_mps``) columns."""
    suf = "mps" if prefix.startswith("vel") or prefix.startswith("tgt_v") else "m"
    if prefix in ("vel", "tgt_v"):
        keys = [f"{prefix}e_{suf}", f"{prefix}n_{suf}", f"{prefix}u_{suf}"] if prefix == "tgt_v" else \
            [f"vel_e_{suf}", f"vel_n_{suf}", f"vel_u_{suf}"]
    else:
        keys = [f"{prefix}_e_{suf}", f"{prefix}_n_{suf}", f"{prefix}_u_{suf}"]
    return np.stack([rec[k] for k in keys], axis=1)


def replay(path: str, profile: FirmwareProfile | None = None, dt: float = 0.02,
           params_override: dict | None = None, rec: dict[str, np.ndarray] | None = None
           ) -> dict[str, np.ndarray]:
    """Drive a one-vehicle model with a recording's commands.

    GUIDED recordings (A, B, C): each time ``n_cmd`` increases the row's
    target (and ``tgt_v*`` feed-forward when present) is sent.  LOITER (D): the
    ``rc_*_sent`` PWM are applied every row.  The model starts at the first
    row's position, velocity and heading, hovering.

    Returns ``t`` (s), ``rec_pos``/``model_pos`` ``(N, 3)`` ENU m and
    ``rec_vel``/``model_vel`` ``(N, 3)`` ENU m/s sampled at the recording rows.
    """
    rec = load_recording(path) if rec is None else rec
    prof = profile if profile is not None else load_profile()
    t = rec["t_s"]
    rp = enu(rec, "pos")
    rv = enu(rec, "vel")
    yaw0 = np.radians(rec["yaw_deg"][0])
    m = SwarmModel(1, profile=prof, dt=dt, initial_positions=rp[:1].copy(),
                   initial_yaw=np.array([yaw0]), params_override=params_override)
    m.vel[0] = rv[0]
    m.vd[0] = rv[0, :2]
    loiter = "rc_roll_sent" in rec
    if loiter:
        m.set_mode(0, Mode.LOITER)
        rc = np.stack([rec["rc_roll_sent"], rec["rc_pitch_sent"], rec["rc_thr_sent"], rec["rc_yaw_sent"]], 1)
    else:
        tg = enu(rec, "tgt")
        tv = enu(rec, "tgt_v")
        ncmd = rec["n_cmd"]
        if np.isfinite(tg[0]).all():
            m.set_position_target(0, tg[:1])
    n = len(t)
    mp = np.empty((n, 3))
    mv = np.empty((n, 3))
    myaw = np.empty(n)
    mt = np.empty(n)
    t0 = t[0]
    m.time = float(t0)
    for r in range(n):
        while m.time < t[r] - 1e-9:
            m.step()
        if loiter:
            m.set_rc(0, rc[r:r + 1])
        elif r > 0 and ncmd[r] > ncmd[r - 1]:
            v = tv[r:r + 1] if np.isfinite(tv[r]).all() else None
            m.set_position_target(0, tg[r:r + 1], v)
        mp[r] = m.pos[0]
        mv[r] = m.vel[0]
        myaw[r] = m.yaw[0]
        mt[r] = m.time
    return {"t": t, "rec_pos": rp, "rec_vel": rv, "model_pos": mp, "model_vel": mv,
            "model_yaw": myaw, "model_t": mt, "rec_yaw": np.radians(rec["yaw_deg"]), "rec": rec}


__all__ = ["load_recording", "replay", "enu"]
