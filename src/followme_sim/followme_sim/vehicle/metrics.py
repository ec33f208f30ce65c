"""Metrics shared by the vehicle calibration tests, docs and bench (ENU m, s)."""
from __future__ import annotations

import numpy as np


def step_metrics(t, pos, vel, target_y, y0=0.0):
    """Metrics of a north step: start (s, first 5 cm), t90 (s), peak speed (m/s),
    peak acceleration (m/s^2, 0.1 s average), overshoot (m).  ``pos``/``vel`` ENU (N,3)."""
    keep = np.r_[True, np.diff(t) > 1e-6]
    t, pos, vel = t[keep], pos[keep], vel[keep]
    y = pos[:, 1] - y0
    L = target_y - y0
    v = vel[:, 1]
    a = np.gradient(v, t)
    after = t >= 0
    start = t[after & (y > 0.05)][0]
    t90 = t[after & (y >= 0.9 * L)][0]
    return {"start_s": float(start), "t90_s": float(t90), "peak_speed": float(v[after].max()),
            "peak_acc": float(np.convolve(a, np.ones(5) / 5, "same")[after].max()),
            "overshoot_m": float(max(y.max() - L, 0.0))}


def follow_metrics(t, pos, ref):
    """B/C metrics vs the continuous leader path ``ref`` (N,3) ENU: leg-1 lag at 25-29 s,
    mean leg-1 speed (0-30 s), mean horizontal error 0-80 s, max error 25-45 s (corner)."""
    err = np.hypot(*(ref[:, :2] - pos[:, :2]).T)
    leg = (t >= 25) & (t < 29.5)
    lag = float(np.mean(ref[leg, 1] - pos[leg, 1]))
    i0, i1 = np.searchsorted(t, 0.0), np.searchsorted(t, 30.0)
    speed = float((pos[i1, 1] - pos[i0, 1]) / (t[i1] - t[i0]))
    w = (t >= 0) & (t <= 80)
    corner = (t >= 28) & (t <= 45)
    return {"lag_leg1_m": lag, "speed_leg1": speed, "mean_err_0_80_m": float(err[w].mean()),
            "max_err_corner_m": float(err[corner].max()),
            "straight_err_m": float(err[(t >= 15) & (t < 29.5)].mean())}


def path_error(t, a, b, t_max=120.0):
    """Mean and max horizontal distance between two paths (N,3) for 0 <= t <= t_max."""
    w = (t >= 0) & (t <= t_max)
    d = np.hypot(*(a[w, :2] - b[w, :2]).T)
    return float(d.mean()), float(d.max())
