"""Metrics of one recorded flight: σ and ε (via followme_core.metrics), nearest neighbour,
collisions, Coordinates loss, follower lag, flight time and distance flown.

Everything here works on :class:`~.loader.FlightTracks`; the result is the JSON document of
``followme analyze --json`` (see docs/analysis.md and :mod:`.schema`) plus the time series the
plots need.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from followme_core.headings import body_to_map
from followme_core.metrics import FormationErrors, Stats, collision_events, flight_errors, nearest_neighbour, resample
from followme_msgs_py.drops import drop_summary, read_counters

from .loader import AnalysisError, FlightTracks, load_flight
from .schema import SCHEMA_VERSION

AIRBORNE_M = 2.0          # above the track's ground level (1st percentile of its altitude) = airborne
MAX_LAG_S = 15.0


@dataclass
class Analysis:
    """``summary``: the JSON document; the rest: series for plots (window grid ``t``)."""

    summary: dict[str, Any]
    tracks: FlightTracks
    errors: FormationErrors
    nn_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    nn: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


def _f(x: float | None) -> float | None:
    """JSON-safe float: NaN/inf → None."""
    if x is None:
        return None
    x = float(x)
    return x if math.isfinite(x) else None


def _stats(s: Stats) -> dict[str, float | None]:
    return {"mean": _f(s.mean), "max": _f(s.max), "std": _f(s.std)}


def _uniform(tracks: FlightTracks, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The whole flight on a uniform dt grid: t (U,), pos (U, N, 3), master heading (U,)."""
    t = tracks.t
    g = t[0] + dt * np.arange(int(np.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    if len(g) == len(t) and np.allclose(g, t, atol=1e-9, rtol=0):
        return t, tracks.pos, tracks.heading[:, 0]
    return g, resample(g, t, tracks.pos), resample(g, t, tracks.heading[:, 0], angular=True)


def follower_lag(g: np.ndarray, pos: np.ndarray, heading: np.ndarray, offsets: np.ndarray,
                 window: tuple[float, float], dt: float, max_lag_s: float = MAX_LAG_S
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per slave: the shift τ ∈ [0, max_lag_s] minimising the mean horizontal distance between the
    slave at t and its slot at t − τ over the window, the error there and the error at τ = 0.

    Coarse search (0.5 s) then every grid step within ±0.5 s of the coarse best, then a parabola
    through the three best points for a sub-step estimate.  Uniform grid ``g`` (step ``dt``).
    """
    n = offsets.shape[0]
    slot = pos[:, :1, :2] + body_to_map(offsets[None, :, :], heading[:, None])  # (U, n, 2)
    sl = pos[:, 1:, :2]
    iw = np.flatnonzero((g >= window[0] - 1e-9) & (g <= window[1] + 1e-9))
    if n == 0 or iw.size < 2:
        nan = np.full(n, np.nan)
        return nan, nan, nan
    max_s = int(round(max_lag_s / dt))

    ar = np.arange(n)

    def err(shifts: np.ndarray, rows: np.ndarray = iw) -> np.ndarray:
        """mean error for shift s_k per slave over ``rows``; shifts (n,) int steps → (n,)."""
        src = rows[:, None] - shifts[None, :]
        valid = src >= 0
        src = np.clip(src, 0, None)
        a, b = sl[rows], slot[src, ar[None, :], :]
        d = np.hypot(a[..., 0] - b[..., 0], a[..., 1] - b[..., 1])
        cnt = valid.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(cnt > 0, (d * valid).sum(axis=0) / cnt, np.inf)

    # coarse: every 0.5 s of shift, on every 5th sample; then every step within ±0.5 s, all samples
    coarse_step = max(1, int(round(0.5 / dt)))
    coarse = np.arange(0, max_s + 1, coarse_step)
    sub = iw[::5] if iw.size >= 50 else iw
    ec = np.stack([err(np.full(n, s), sub) for s in coarse])  # (C, n)
    best = coarse[np.argmin(ec, axis=0)]
    fine_d = np.arange(-coarse_step, coarse_step + 1)
    cand = np.clip(best[None, :] + fine_d[:, None], 0, max_s)  # (F, n)
    ef = np.stack([err(c) for c in cand])
    j = np.argmin(ef, axis=0)
    s_best = cand[j, ar]
    e_best = ef[j, ar]
    lag = s_best.astype(float) * dt
    # parabolic refinement where both neighbours exist
    em = err(np.clip(s_best - 1, 0, max_s))
    ep = err(np.clip(s_best + 1, 0, max_s))
    den = em - 2 * e_best + ep
    inner = (s_best > 0) & (s_best < max_s) & (den > 0) & np.isfinite(den)
    with np.errstate(invalid="ignore", divide="ignore"):
        frac = np.where(inner, np.clip(0.5 * (em - ep) / np.where(inner, den, 1.0), -0.5, 0.5), 0.0)
    lag = lag + dt * frac
    e0 = err(np.zeros(n, int))
    return lag, e_best, e0


def _nn_series(pos: np.ndarray) -> np.ndarray:
    """Nearest-neighbour distance (T, N), in time blocks to bound memory."""
    t_len, n = pos.shape[:2]
    if n < 2:
        return np.full((t_len, n), np.nan)
    out = np.empty((t_len, n))
    step = max(1, 4_000_000 // (n * n * 3))
    for a in range(0, t_len, step):
        out[a:a + step] = nearest_neighbour(pos[a:a + step])
    return out


def _loss(tracks: FlightTracks, uid: int) -> dict[str, Any] | None:
    tx = tracks.coords_tx
    rx = tracks.coords_rx.get(uid)
    if tx is None or rx is None or len(tx.seq) == 0:
        return None
    sent = np.unique(tx.seq)
    got = np.unique(rx.seq)
    received = int(np.count_nonzero(np.isin(sent, got)))
    return {"sent": int(sent.size), "received": received, "lost": int(sent.size - received),
            "loss_ratio": _f((sent.size - received) / sent.size), "duplicates": int(len(rx.seq) - got.size)}


def analyze_tracks(tracks: FlightTracks, dt: float = 0.1, max_lag_s: float = MAX_LAG_S) -> Analysis:
    """Every metric of a flight.  ``dt``: the σ/ε resampling step (s), as flight_errors takes it."""
    t_wall = time.perf_counter()
    if not dt > 0:
        raise AnalysisError(f"--dt must be positive, got {dt}")
    if tracks.window is None:
        raise AnalysisError(f"{tracks.path}: no Follow-me window (no follow_me state of the master and "
                            "no Coordinates on its protocol_tx)")
    t = tracks.t
    lo, hi = tracks.window
    hi = min(hi, float(t[-1]))
    lo_c = max(lo, float(t[0]))
    if not hi > lo_c:
        raise AnalysisError(f"{tracks.path}: the Follow-me window [{lo:.1f}, {hi:.1f}] s has no odometry")
    pos, head = tracks.pos, tracks.heading
    fe = flight_errors(t, pos[:, 0, :2], head[:, 0], pos[:, 1:, :2], tracks.offsets, lo, hi, dt)

    # nearest neighbour over the window grid (3-D, every UAV)
    wpos = resample(fe.t, t, pos)
    nn = _nn_series(wpos)

    # collisions over the whole recording, between airborne UAVs only (as the engines count them)
    z = pos[:, :, 2]
    air = z > (np.percentile(z, 1.0, axis=0) + AIRBORNE_M)[None, :]
    cpos = np.where(air[:, :, None], pos, np.nan)
    mission = tracks.record.get("mission", {})
    h_thr = float(mission.get("collision_horizontal_m", 10.0) or 10.0)
    v_thr = float(mission.get("collision_vertical_m", 20.0) or 20.0)
    events = collision_events(t, cpos, h_thr, v_thr)

    # follower lag
    g, upos, uhead = _uniform(tracks, dt)
    lag, lag_err, err0 = follower_lag(g, upos, uhead, tracks.offsets, (lo_c, hi), dt, max_lag_s)

    # flight time and distance
    dtt = np.diff(t)
    both = air[:-1] & air[1:]
    flight_time = (dtt[:, None] * both).sum(axis=0)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=-1)
    dist = step.sum(axis=0)
    dist_air = (step * both).sum(axis=0)

    per_uav = []
    for k, uid in enumerate(tracks.ids):
        st = tracks.states.get(uid, [])
        entry: dict[str, Any] = {
            "id": uid, "role": "master" if k == 0 else "slave", "slot": None if k == 0 else k - 1,
            "offset_m": None if k == 0 else [float(v) for v in tracks.offsets[k - 1]],
            "sigma": None, "epsilon": None, "lag_s": None, "lag_error_m": None, "error_at_zero_lag_m": None,
            "message_loss": None,
            "nearest_neighbour_m": {"min": _f(np.nanmin(nn[:, k])) if nn.size else None,
                                    "mean": _f(np.nanmean(nn[:, k])) if nn.size else None},
            "flight_time_s": _f(flight_time[k]), "distance_flown_m": _f(dist[k]),
            "distance_flown_airborne_m": _f(dist_air[k]),
            "final_state": st[-1][1] if st else None,
        }
        if k > 0:
            entry["sigma"] = _stats(fe.per_uav_sigma[k - 1])
            entry["epsilon"] = _stats(fe.per_uav_epsilon[k - 1])
            entry["lag_s"] = _f(lag[k - 1])
            entry["lag_error_m"] = _f(lag_err[k - 1])
            entry["error_at_zero_lag_m"] = _f(err0[k - 1])
            entry["message_loss"] = _loss(tracks, uid)
        per_uav.append(entry)

    losses = [e["message_loss"]["loss_ratio"] for e in per_uav[1:] if e["message_loss"]]
    nn_min_idx = np.unravel_index(np.nanargmin(nn), nn.shape) if nn.size and np.isfinite(nn).any() else None
    lags = lag[np.isfinite(lag)]
    summary: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "bag": tracks.path,
        "engine": tracks.engine,
        "uavs": len(tracks.ids),
        "master_id": tracks.master_id,
        "slave_ids": tracks.slave_ids,
        "formation": tracks.formation,
        "distance_m": _f(tracks.distance_m),
        "period_s": _f(tracks.period_s),
        "duration_s": _f(hi - lo_c),
        "bag_duration_s": _f(tracks.bag_duration_s),
        "window": {"start_s": _f(lo_c), "end_s": _f(hi), "source": tracks.window_source},
        "time_base": tracks.time_base,
        "dt_s": float(dt),
        "samples": int(len(fe.t)),
        "offsets_source": tracks.offsets_source,
        "sigma": _stats(fe.sigma_overall),
        "epsilon": _stats(fe.epsilon_overall),
        "sigma_samples": _stats(fe.series_sigma),
        "epsilon_samples": _stats(fe.series_epsilon),
        "nearest_neighbour_m": {
            "min": _f(nn[nn_min_idx]) if nn_min_idx else None,
            "mean": _f(np.nanmean(nn)) if nn.size else None,
            "t_min_s": _f(fe.t[nn_min_idx[0]]) if nn_min_idx else None,
            "uav_at_min": tracks.ids[int(nn_min_idx[1])] if nn_min_idx else None,
        },
        "collisions": {
            "count": len(events), "horizontal_m": h_thr, "vertical_m": v_thr,
            "events": [{"t_s": _f(e.t), "a": tracks.ids[e.a], "b": tracks.ids[e.b],
                        "horizontal_m": _f(e.horizontal_m), "vertical_m": _f(e.vertical_m)} for e in events],
        },
        "message_loss": {
            "coordinates_sent": int(np.unique(tracks.coords_tx.seq).size) if tracks.coords_tx is not None else None,
            "mean_loss_ratio": _f(np.mean(losses)) if losses else None,
            "max_loss_ratio": _f(np.max(losses)) if losses else None,
        },
        "lag_s": {"mean": _f(lags.mean()) if lags.size else None, "max": _f(lags.max()) if lags.size else None,
                  "min": _f(lags.min()) if lags.size else None},
        "flight_time_s": {"master": _f(flight_time[0]),
                          "max": _f(flight_time.max()), "mean": _f(flight_time.mean())},
        "distance_flown_m": {"master": _f(dist[0]), "total": _f(dist.sum()), "mean": _f(dist.mean())},
        "per_uav": per_uav,
        "analysis_time_s": None,
    }
    summary["analysis_time_s"] = round(time.perf_counter() - t_wall, 4)
    return Analysis(summary=summary, tracks=tracks, errors=fe, nn_t=fe.t, nn=nn)


def analyze_bag(path: str, dt: float = 0.1, max_lag_s: float = MAX_LAG_S) -> Analysis:
    """Load and analyse a bag; ``summary['analysis_time_s']`` covers loading too."""
    t0 = time.perf_counter()
    a = analyze_tracks(load_flight(path), dt=dt, max_lag_s=max_lag_s)
    a.summary["drops"] = drop_summary(read_counters(path))
    a.summary["analysis_time_s"] = round(time.perf_counter() - t0, 4)
    return a
