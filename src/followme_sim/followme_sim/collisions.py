"""Collision detection between every pair of UAVs, fast for large N.

A uniform grid (spatial hash) with cells as wide as the horizontal threshold means only UAVs in
the same or neighbouring cells can collide, so a step costs O(N) instead of O(N²).  A pair is in
collision when its horizontal distance is < ``horizontal_m`` and its vertical distance is
< ``vertical_m`` (the paper used 10 m and 20 m).  Each event is recorded at its onset.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from followme_core.metrics import CollisionEvent

try:  # the compiled grid search; the numpy one below is the fallback and the reference
    import numba as _nb
except ImportError:  # pragma: no cover - numba is a pinned dependency
    _nb = None

if _nb is not None:
    @_nb.njit(cache=True)
    def _sweep(p, order, h, v, out_a, out_b):  # pragma: no cover - compiled
        """Sweep and prune along x; fills out_a/out_b up to their length, returns the pair count."""
        n = p.shape[0]
        m = 0
        for ii in range(n):
            i = order[ii]
            xi = p[i, 0]
            yi = p[i, 1]
            zi = p[i, 2]
            for jj in range(ii + 1, n):
                k = order[jj]
                ex = p[k, 0] - xi
                if ex >= h:
                    break
                ey = p[k, 1] - yi
                ez = p[k, 2] - zi
                if ex * ex + ey * ey < h * h and -v < ez < v:
                    if m < out_a.shape[0]:
                        out_a[m] = min(i, k)
                        out_b[m] = max(i, k)
                    m += 1
        return m

    @_nb.njit(cache=True)
    def _close_pairs_many(P, air, order, h, v, out_s, out_a, out_b):  # pragma: no cover - compiled
        """Airborne pairs (a < b) closer than (h, v) in each snapshot s of P (S, n, 3), from a sweep
        along x; fills out_s/out_a/out_b up to their length and returns the pair count.
        ``order`` (n,) is the previous x order, re-sorted in place by insertion (positions move
        little between checks)."""
        S, n = P.shape[0], P.shape[1]
        m = 0
        for s in range(S):
            for a in range(1, n):
                k = order[a]
                x = P[s, k, 0]
                b = a - 1
                while b >= 0 and P[s, order[b], 0] > x:
                    order[b + 1] = order[b]
                    b -= 1
                order[b + 1] = k
            for ii in range(n):
                i = order[ii]
                if not air[s, i]:
                    continue
                xi, yi, zi = P[s, i, 0], P[s, i, 1], P[s, i, 2]
                for jj in range(ii + 1, n):
                    k = order[jj]
                    ex = P[s, k, 0] - xi
                    if ex >= h:
                        break
                    if not air[s, k]:
                        continue
                    ey = P[s, k, 1] - yi
                    ez = P[s, k, 2] - zi
                    if ex * ex + ey * ey < h * h and -v < ez < v:
                        if m < out_s.shape[0]:
                            out_s[m] = s
                            out_a[m] = min(i, k)
                            out_b[m] = max(i, k)
                        m += 1
        return m

    def _sweep_pairs_kernel(p, h, v):
        order = np.argsort(p[:, 0], kind="stable")
        out_a = np.empty(4 * len(p), np.int64)
        out_b = np.empty(4 * len(p), np.int64)
        m = _sweep(p, order, h, v, out_a, out_b)
        if m > len(out_a):  # rare: more close pairs than room, run again with enough
            out_a, out_b = np.empty(m, np.int64), np.empty(m, np.int64)
            _sweep(p, order, h, v, out_a, out_b)
        return out_a[:m], out_b[:m]


@lru_cache(maxsize=8)
def _all_pairs(n: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    return np.triu_indices(n, 1)


def close_pairs(positions: NDArray[np.float64], horizontal_m: float, vertical_m: float
                ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """Pairs (a < b) closer than both thresholds, with their horizontal and vertical distances."""
    p = np.asarray(positions, dtype=float)
    n = len(p)
    if n < 2:
        e = np.empty(0, np.int64)
        return e, e, np.empty(0), np.empty(0)
    if n <= 64:
        a, b = _all_pairs(n)
    elif _nb is not None:
        a, b = _sweep_pairs_kernel(p, float(horizontal_m), float(vertical_m))
        order = np.lexsort((b, a))
        a, b = a[order], b[order]
    else:
        cell = np.floor(p[:, :2] / horizontal_m).astype(np.int64)
        # keys of the 3x3 neighbourhood; pair (a, b) is generated from a's cell to b's cell
        order = np.lexsort((cell[:, 1], cell[:, 0]))
        keys = cell[order, 0] * 1_000_003 + cell[order, 1]
        cand_a, cand_b = [], []
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                target = (cell[:, 0] + dx) * 1_000_003 + (cell[:, 1] + dy)
                lo = np.searchsorted(keys, target, "left")
                hi = np.searchsorted(keys, target, "right")
                counts = hi - lo
                if counts.sum() == 0:
                    continue
                src = np.repeat(np.arange(n), counts)
                offs = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
                dst = order[np.repeat(lo, counts) + offs]
                cand_a.append(src)
                cand_b.append(dst)
        a = np.concatenate(cand_a)
        b = np.concatenate(cand_b)
        keep = a < b
        a, b = a[keep], b[keep]
    dh = np.hypot(p[a, 0] - p[b, 0], p[a, 1] - p[b, 1])
    dv = np.abs(p[a, 2] - p[b, 2])
    hit = (dh < horizontal_m) & (dv < vertical_m)
    return a[hit], b[hit], dh[hit], dv[hit]


@dataclass
class CollisionMonitor:
    """Tracks collision onsets over time.  ``airborne`` masks (if given) ignore UAVs on the ground."""

    horizontal_m: float = 10.0
    vertical_m: float = 20.0
    events: list[CollisionEvent] = field(default_factory=list)
    _active: set[tuple[int, int]] = field(default_factory=set)
    _order: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, np.int64))  # x order, kept between checks

    def __post_init__(self) -> None:
        if not (self.horizontal_m > 0 and self.vertical_m > 0):
            raise ValueError("collision thresholds must be positive metres")

    def check(self, t: float, positions: NDArray[np.float64], airborne: NDArray[np.bool_] | None = None
              ) -> list[CollisionEvent]:
        """Check one instant; return the events that start now."""
        p = np.asarray(positions, dtype=float)
        idx = np.arange(len(p)) if airborne is None else np.flatnonzero(airborne)
        a, b, dh, dv = close_pairs(p[idx], self.horizontal_m, self.vertical_m)
        if a.size == 0 and not self._active:
            return []
        a, b = idx[a], idx[b]
        now = set(zip(a.tolist(), b.tolist()))
        new = []
        for i, (pa, pb) in enumerate(zip(a.tolist(), b.tolist())):
            if (pa, pb) not in self._active:
                new.append(CollisionEvent(float(t), pa, pb, float(dh[i]), float(dv[i])))
        self._active = now
        self.events.extend(new)
        return new

    def check_many(self, t: NDArray[np.float64], positions: NDArray[np.float64],
                   airborne: NDArray[np.bool_] | None = None) -> list[CollisionEvent]:
        """:meth:`check` at each of ``t`` (S,) with ``positions`` (S, n, 3) and ``airborne`` (S, n),
        in order; returns the events that started.  Small swarms are screened in one
        vectorised pass, so the common case (nobody close) costs no Python loop."""
        p = np.asarray(positions, dtype=float)
        if p.shape[0] == 0:
            return []
        n = p.shape[1]
        if n < 2:
            return []
        if n > 64 and _nb is not None:
            return self._check_many_swept(np.asarray(t, float), p, airborne)
        if n <= 64 and not self._active:
            a, b = _all_pairs(n)
            dh2 = (p[:, a, 0] - p[:, b, 0]) ** 2 + (p[:, a, 1] - p[:, b, 1]) ** 2
            near = (dh2 < self.horizontal_m ** 2) & (np.abs(p[:, a, 2] - p[:, b, 2]) < self.vertical_m)
            if airborne is not None:
                air = np.asarray(airborne, bool)
                near &= air[:, a] & air[:, b]
            if not near.any():
                return []
        new: list[CollisionEvent] = []
        for s in range(p.shape[0]):
            new.extend(self.check(float(t[s]), p[s], None if airborne is None else airborne[s]))
        return new

    def _check_many_swept(self, t: NDArray[np.float64], p: NDArray[np.float64],
                          airborne: NDArray[np.bool_] | None) -> list[CollisionEvent]:
        """check_many for big swarms: one compiled sweep over every snapshot finds the close
        pairs, then the onsets are booked as :meth:`check` books them (same filter, same order)."""
        S, n = p.shape[0], p.shape[1]
        if len(self._order) != n:
            self._order = np.argsort(p[0, :, 0], kind="stable").astype(np.int64)
        air = np.ones((S, n), bool) if airborne is None else np.ascontiguousarray(airborne, dtype=bool)
        p = np.ascontiguousarray(p)
        h, v = float(self.horizontal_m), float(self.vertical_m)
        order0 = self._order.copy()
        cap = 4 * n
        while True:
            out_s, out_a, out_b = np.empty(cap, np.int64), np.empty(cap, np.int64), np.empty(cap, np.int64)
            m = _close_pairs_many(p, air, self._order, h, v, out_s, out_a, out_b)
            if m <= cap:
                break
            cap, self._order = m, order0.copy()  # rare: more close pairs than room, sweep again
        ss, aa, bb = out_s[:m], out_a[:m], out_b[:m]
        dh = np.hypot(p[ss, aa, 0] - p[ss, bb, 0], p[ss, aa, 1] - p[ss, bb, 1])
        dv = np.abs(p[ss, aa, 2] - p[ss, bb, 2])
        keep = (dh < h) & (dv < v)
        ss, aa, bb, dh, dv = ss[keep], aa[keep], bb[keep], dh[keep], dv[keep]
        srt = np.lexsort((bb, aa, ss))
        ss, aa, bb, dh, dv = ss[srt], aa[srt], bb[srt], dh[srt], dv[srt]
        cuts = np.searchsorted(ss, np.arange(S + 1))
        new: list[CollisionEvent] = []
        for s in range(S):
            lo, hi = int(cuts[s]), int(cuts[s + 1])
            if lo == hi:
                self._active = set()
                continue
            pairs = list(zip(aa[lo:hi].tolist(), bb[lo:hi].tolist()))
            for j, pair in enumerate(pairs):
                if pair not in self._active:
                    new.append(CollisionEvent(float(t[s]), pair[0], pair[1], float(dh[lo + j]), float(dv[lo + j])))
            self._active = set(pairs)
        self.events.extend(new)
        return new

