"""The paper's error metrics σ and ε (section 5.2, equations 2 to 4), nearest-neighbour distance
and collision events.

Tracks are time-synchronised first (:func:`resample`): every UAV is linearly interpolated onto
one common time grid covering only the span where all of them have data (as the paper does).
Positions are ENU metres (only x, y enter σ and ε, as in equation 4); headings compass radians.

With slave k's body-frame offset o_k and the master heading h_i at step i, equation 1 gives the
map-frame displacement Δ_k,i = R(h_i)·o_k.

* σ (formation error): the theoretical formation is centred on the slaves' mean position
  m_i (equation 2).  When the offsets do not sum to zero the slaves' centroid is not the master,
  so the centre is corrected by the mean displacement: T_k,i = m_i − mean_k(Δ_k,i) + Δ_k,i
  (equation 3 with that correction), and σ_k,i = |T_k,i − R_k,i| (equation 4).
* ε (global error): the same with the master's actual position in place of m_i:
  T_k,i = R_M,i + Δ_k,i.

Summary statistics, as in the paper's tables: per UAV, the mean / max / std over time; overall,
the mean / max / std *across UAVs of the per-UAV time means*.  ``series_*`` also gives the
mean/max/std over every (UAV, time) sample.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .headings import body_to_map


@dataclass(frozen=True)
class Stats:
    """mean, max and std (metres)."""

    mean: float
    max: float
    std: float

    @classmethod
    def of(cls, values: ArrayLike) -> Stats:
        v = np.asarray(values, dtype=float)
        v = v[np.isfinite(v)]
        if v.size == 0:
            return cls(float("nan"), float("nan"), float("nan"))
        return cls(float(v.mean()), float(v.max()), float(v.std()))

    def as_dict(self) -> dict[str, float]:
        return {"mean": self.mean, "max": self.max, "std": self.std}


@dataclass(frozen=True)
class FormationErrors:
    """σ and ε over time: ``sigma``/``epsilon`` are (T, n) metres on time grid ``t`` (T,)."""

    t: NDArray[np.float64]
    sigma: NDArray[np.float64]
    epsilon: NDArray[np.float64]
    per_uav_sigma: list[Stats] = field(default_factory=list)
    per_uav_epsilon: list[Stats] = field(default_factory=list)

    @property
    def sigma_overall(self) -> Stats:
        """Across-UAV stats of each slave's time-mean σ (the paper's table layout)."""
        return Stats.of([s.mean for s in self.per_uav_sigma])

    @property
    def epsilon_overall(self) -> Stats:
        """Across-UAV stats of each slave's time-mean ε (the paper's table layout)."""
        return Stats.of([s.mean for s in self.per_uav_epsilon])

    @property
    def series_sigma(self) -> Stats:
        return Stats.of(self.sigma)

    @property
    def series_epsilon(self) -> Stats:
        return Stats.of(self.epsilon)


def resample(t_grid: ArrayLike, t: ArrayLike, values: ArrayLike, angular: bool = False) -> NDArray[np.float64]:
    """Linearly interpolate ``values`` (len(t), ...) sampled at times ``t`` onto ``t_grid``.

    ``angular`` unwraps radians before interpolating so headings near 0/2π interpolate the
    short way round; the result is then wrapped into [0, 2π).
    """
    tg = np.asarray(t_grid, dtype=float)
    ts = np.asarray(t, dtype=float)
    v = np.asarray(values, dtype=float)
    if angular:
        v = np.unwrap(v, axis=0)
    flat = v.reshape(len(ts), -1)
    out = np.empty((len(tg), flat.shape[1]))
    for j in range(flat.shape[1]):
        out[:, j] = np.interp(tg, ts, flat[:, j])
    out = out.reshape((len(tg),) + v.shape[1:])
    return np.mod(out, 2 * np.pi) if angular else out


def common_grid(times: list[ArrayLike], dt: float) -> NDArray[np.float64]:
    """A grid of step ``dt`` (s) over the span where every track has data."""
    start = max(float(np.min(t)) for t in times)
    stop = min(float(np.max(t)) for t in times)
    if not stop > start:
        return np.array([start]) if stop == start else np.empty(0)
    return start + dt * np.arange(int(np.floor((stop - start) / dt + 1e-9)) + 1)


def formation_errors(master_xy: ArrayLike, master_heading: ArrayLike, slaves_xy: ArrayLike,
                     offsets: ArrayLike, t: ArrayLike | None = None) -> FormationErrors:
    """σ and ε for synchronised tracks.

    ``master_xy`` (T, 2+) ENU m, ``master_heading`` (T,) compass rad, ``slaves_xy`` (T, n, 2+) ENU m,
    ``offsets`` (n, 2) body frame (x right, y forward; m) in slot order matching ``slaves_xy``.
    """
    m = np.asarray(master_xy, dtype=float)[:, :2]
    s = np.asarray(slaves_xy, dtype=float)[:, :, :2]
    h = np.asarray(master_heading, dtype=float)
    off = np.asarray(offsets, dtype=float).reshape(-1, 2)
    if s.shape[1] != off.shape[0]:
        raise ValueError(f"{s.shape[1]} slave tracks but {off.shape[0]} offsets")
    if not (len(m) == len(s) == len(h)):
        raise ValueError("master, heading and slave tracks must share one time grid")
    delta = body_to_map(off[None, :, :], h[:, None])  # (T, n, 2)
    centre = s.mean(axis=1) - delta.mean(axis=1)       # m_i − mean(Δ)
    sigma = np.linalg.norm(centre[:, None, :] + delta - s, axis=-1)
    epsilon = np.linalg.norm(m[:, None, :] + delta - s, axis=-1)
    tt = np.arange(len(m), dtype=float) if t is None else np.asarray(t, dtype=float)
    return FormationErrors(t=tt, sigma=sigma, epsilon=epsilon,
                           per_uav_sigma=[Stats.of(sigma[:, k]) for k in range(sigma.shape[1])],
                           per_uav_epsilon=[Stats.of(epsilon[:, k]) for k in range(epsilon.shape[1])])


def pairwise_distances(positions: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Horizontal and vertical distance matrices (..., N, N) for positions (..., N, 3) ENU m."""
    p = np.asarray(positions, dtype=float)
    d = p[..., :, None, :] - p[..., None, :, :]
    return np.hypot(d[..., 0], d[..., 1]), np.abs(d[..., 2])


def nearest_neighbour(positions: ArrayLike) -> NDArray[np.float64]:
    """3-D distance (m) from each UAV to its nearest other UAV; positions (..., N, 3) → (..., N)."""
    p = np.asarray(positions, dtype=float)
    d = np.linalg.norm(p[..., :, None, :] - p[..., None, :, :], axis=-1)
    n = p.shape[-2]
    d[..., np.arange(n), np.arange(n)] = np.inf
    return d.min(axis=-1)


@dataclass(frozen=True, slots=True)  # slots: a flight can book 10^5 onsets
class CollisionEvent:
    """Two UAVs (indices ``a`` < ``b``) came within the thresholds at time ``t`` (s):
    ``horizontal_m`` and ``vertical_m`` are their separations at that instant."""

    t: float
    a: int
    b: int
    horizontal_m: float
    vertical_m: float


def collision_events(t: ArrayLike, positions: ArrayLike, horizontal_m: float = 10.0,
                     vertical_m: float = 20.0) -> list[CollisionEvent]:
    """Onsets of close approaches: a pair enters (horizontal < h and vertical < v), as ArduSim's
    collision check with the paper's 10 m / 20 m thresholds.  positions (T, N, 3) ENU m."""
    p = np.asarray(positions, dtype=float)
    tt = np.asarray(t, dtype=float)
    n = p.shape[1]
    iu, ju = np.triu_indices(n, 1)
    events: list[CollisionEvent] = []
    prev = np.zeros(len(iu), dtype=bool)
    chunk = max(1, 2_000_000 // max(len(iu), 1))
    for start in range(0, len(p), chunk):
        block = p[start:start + chunk]
        dh = np.hypot(block[:, iu, 0] - block[:, ju, 0], block[:, iu, 1] - block[:, ju, 1])
        dv = np.abs(block[:, iu, 2] - block[:, ju, 2])
        close = (dh < horizontal_m) & (dv < vertical_m)
        onset = close & ~np.vstack([prev[None, :], close[:-1]])
        for ti, pi in zip(*np.nonzero(onset)):
            events.append(CollisionEvent(float(tt[start + ti]), int(iu[pi]), int(ju[pi]),
                                         float(dh[ti, pi]), float(dv[ti, pi])))
        prev = close[-1]
    return events


def flight_errors(t: ArrayLike, master_xy: ArrayLike, master_heading: ArrayLike, slaves_xy: ArrayLike,
                  offsets: ArrayLike, t_start: float, t_end: float, dt: float = 0.1) -> FormationErrors:
    """σ and ε of a recorded flight between ``t_start`` and ``t_end`` (s), the Follow-me window.

    All tracks share the sample times ``t`` (T,); they are resampled onto a ``dt`` grid within the
    window (linear for positions, short-way for the heading) before equations 2 to 4 apply.
    """
    ts = np.asarray(t, dtype=float)
    lo, hi = max(t_start, float(ts[0])), min(t_end, float(ts[-1]))
    if not hi > lo:
        raise ValueError(f"empty Follow-me window [{t_start:.1f}, {t_end:.1f}] s")
    # the tolerance keeps the grid's length from hanging on rounding: a window from absolute times
    # and the same window from bag-relative nanoseconds must give the same samples
    grid = lo + dt * np.arange(int(np.floor((hi - lo) / dt + 1e-6)) + 1)
    m = resample(grid, ts, np.asarray(master_xy, float)[:, :2])
    h = resample(grid, ts, master_heading, angular=True)
    s = resample(grid, ts, np.asarray(slaves_xy, float)[:, :, :2])
    return formation_errors(m, h, s, offsets, grid)
