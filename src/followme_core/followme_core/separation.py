"""The slave-to-slave separation guard: a follower's target kept clear of the other followers.

Each follower hears the others' :class:`~followme_core.messages.Status` (ENU position m, velocity
m/s, stamp s) and predicts where each is now.  A target closer than the separation to one of them
(3-D: a neighbour a layer above or below is no conflict) is pushed out, horizontally, to the
separation; the velocity feed-forward loses its part towards that neighbour, so the follower does
not fly on into it.  The law's own guard (:class:`~followme_core.control.FormationLaw`) keeps clear
of the master; this one of everyone else.
"""
from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

YIELD_FACTOR = 1.5
"""A vehicle this × the separation from a neighbour stops closing on it (its braking distance at
formation speeds is a good part of the separation: it must start yielding before it is inside)."""
MAX_STATUS_AGE_S = 3.0
"""A neighbour whose last Status is older than this (s) is not known to be anywhere any more."""


def predicted_neighbours(neighbours: dict[int, tuple[NDArray, NDArray, float]], now: float,
                         max_age_s: float = MAX_STATUS_AGE_S) -> NDArray[np.float64]:
    """Where the neighbours heard recently are at ``now``: (k, 3) ENU m (constant velocity from
    each one's Status, at most ``max_age_s`` old)."""
    rows = [pos + vel * (now - stamp) for pos, vel, stamp in neighbours.values() if 0.0 <= now - stamp <= max_age_s]
    return np.array(rows, float).reshape(-1, 3)


def keep_clear(target: NDArray[np.float64], velocity: NDArray[np.float64] | None, others: NDArray[np.float64],
               min_separation_m: float, own: NDArray[np.float64] | None = None, iterations: int = 3
               ) -> tuple[NDArray[np.float64], NDArray | None, bool]:
    """``target`` (3,) ENU m pushed at least ``min_separation_m`` from every row of ``others`` (k, 3)
    that is within that distance vertically; ``velocity`` (3,) m/s with its components towards
    the pushing neighbours removed.  With ``own`` (the vehicle's position, ENU m): a vehicle
    within :data:`YIELD_FACTOR` × the separation of a neighbour is given a target no nearer to it,
    along the line between them, than it is (a lagging vehicle does not fly through its neighbour on the
    way to a target beyond it).  Returns (target, velocity, whether anything was pushed)."""
    if others.size == 0:
        return target, velocity, False
    out = np.array(target, float)
    vel = None if velocity is None else np.array(velocity, float)
    pushed = False
    near = others[np.abs(others[:, 2] - out[2]) < min_separation_m]
    if own is not None:
        for other in others[np.abs(others[:, 2] - out[2]) < YIELD_FACTOR * min_separation_m]:
            d = np.asarray(own[:2], float) - other[:2]
            dist = float(np.hypot(d[0], d[1]))
            if not 1e-6 < dist < YIELD_FACTOR * min_separation_m:
                continue
            unit = d / dist
            along = float((out[:2] - other[:2]) @ unit)
            if along < dist:
                out[:2] += unit * (dist - along)
                pushed = True
            if vel is not None:
                towards = float(vel[:2] @ -unit)
                if towards > 0.0:
                    vel[:2] += unit * towards
    for _ in range(iterations):  # pushing off one neighbour may push into another: a few rounds
        moved = False
        for other in near:
            d = out[:2] - other[:2]
            dist = float(np.hypot(d[0], d[1]))
            if dist >= min_separation_m:
                continue
            unit = d / dist if dist > 1e-6 else np.array([1.0, 0.0])
            out[:2] = other[:2] + unit * min_separation_m
            if vel is not None:
                towards = float(vel[:2] @ -unit)
                if towards > 0.0:
                    vel[:2] += unit * towards
            moved = pushed = True
        if not moved:
            break
    return out, vel, pushed
