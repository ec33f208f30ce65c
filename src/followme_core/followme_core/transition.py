"""A slave's move from one formation slot to another, as a function of time.

Offsets are the master's body frame (x right, y forward; m) plus a third component, the altitude
above the formation's flight altitude (m).  The move has three legs that every slave of one
formation change flies at the same times (so the separation check of
:func:`followme_core.reassign.plan_change`, on common progress, holds): ``climb_s`` from the old
offset's altitude to the crossing layer, over the old slot; ``cross_s`` across to the new slot,
at the layer; ``climb_s`` down to the flight altitude over the new slot.  Each leg follows a
smoothstep in time (zero velocity at both ends: the vehicles are not asked to jump in speed), a
common re-timing of the straight legs, so the pairwise closest approach is the planner's.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

SMOOTHSTEP_PEAK = 1.5
"""Peak speed of a smoothstep leg over its mean speed (d/ds of 3s² − 2s³ at s = ½)."""


def smoothstep(s: float) -> float:
    """3s² − 2s³ on s clipped to [0, 1]."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


@dataclass(frozen=True)
class SlotTransition:
    """From ``old`` (x, y, dz; m) to ``new`` (x, y; m, at dz 0), crossing at ``layer_m`` (m above the
    flight altitude), starting at ``start_s`` (s, the slave's clock)."""

    start_s: float
    old: tuple[float, float, float]
    new: tuple[float, float]
    layer_m: float = 0.0
    climb_s: float = 0.0
    cross_s: float = 0.0

    @property
    def end_s(self) -> float:
        return self.start_s + 2.0 * self.climb_s + self.cross_s

    def done(self, t: float) -> bool:
        return t >= self.end_s

    def offset_at(self, t: float) -> NDArray[np.float64]:
        """The offset (x, y, dz) to fly at time ``t`` (s)."""
        ox, oy, oz = self.old
        nx, ny = self.new
        e = t - self.start_s
        c, x = self.climb_s, self.cross_s
        if e <= c:
            s = smoothstep(e / c) if c > 0 else 1.0
            return np.array([ox, oy, oz + (self.layer_m - oz) * s])
        if e <= c + x:
            s = smoothstep((e - c) / x) if x > 0 else 1.0
            return np.array([ox + (nx - ox) * s, oy + (ny - oy) * s, self.layer_m])
        s = smoothstep((e - c - x) / c) if c > 0 else 1.0
        return np.array([nx, ny, self.layer_m * (1.0 - s)])


def leg_durations(travel_m: ArrayLike, layers_m: ArrayLike, speed_mps: float, climb_mps: float
                  ) -> tuple[float, float]:
    """(climb_s, cross_s) for one formation change: the longest climb at ``climb_mps`` and the
    longest horizontal travel at ``speed_mps`` peak (m/s), on smoothstep legs."""
    travel = np.asarray(travel_m, float).reshape(-1)
    layers = np.abs(np.asarray(layers_m, float).reshape(-1))
    cross = float(travel.max()) * SMOOTHSTEP_PEAK / speed_mps if travel.size else 0.0
    climb = float(layers.max()) * SMOOTHSTEP_PEAK / climb_mps if layers.size else 0.0
    return climb, cross
