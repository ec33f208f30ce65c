"""The master's estimate of its own motion, for the Coordinates it sends: acceleration and a
heading rate that a heading step cannot spike.

Samples are the vehicle states the master reads (any rate, irregular): time s, ENU velocity m/s,
compass heading rad, compass yaw rate rad/s (clockwise positive).  Both outputs are first-order
low-pass filtered with time constant ``tau_s`` (exact for any sample interval).

Why robust: on real firmware a heading difference across a yaw reset or a late sample produced one
yaw-rate spike that sent the corner slaves at 12 m/s.  Here a sample whose heading moved further
than the airframe can yaw (``max_yaw_rate`` × Δt + ``step_tolerance_rad``) is a step: the heading
is re-seeded and the rate keeps its previous value; a reported rate that disagrees with how the
heading moved (by more than ``rate_tolerance`` rad/s) gives way to the heading's own rate.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .headings import wrap_pi


@dataclass
class LeaderFilter:
    """Filtered acceleration (ENU m/s²) and yaw rate (compass rad/s) of the master's vehicle.

    ``max_yaw_rate`` rad/s: the largest plausible yaw rate (ArduCopter's PILOT_Y_RATE default is
    202.5°/s); ``max_accel`` m/s²: the largest plausible horizontal acceleration; ``min_dt_s``:
    velocity differences over less than this are accumulated, not differentiated."""

    tau_s: float = 0.3
    max_yaw_rate: float = math.radians(202.5)
    max_accel: float = 8.0
    step_tolerance_rad: float = math.radians(10.0)
    rate_tolerance: float = 0.5
    min_dt_s: float = 0.04
    bias_tau_s: float = 20.0
    acceleration: NDArray[np.float64] = field(default_factory=lambda: np.zeros(3))
    yaw_rate: float = 0.0
    rate_bias: float = 0.0
    steps_rejected: int = 0
    _t: float | None = None
    _v: NDArray[np.float64] | None = None
    _heading: float | None = None
    _t_heading: float | None = None

    def update(self, t: float, velocity: ArrayLike, heading: float, yaw_rate: float) -> None:
        """Add one vehicle-state sample (t s, ENU m/s, compass rad, compass rad/s)."""
        v = np.asarray(velocity, float)
        if self._t is None:
            self._t, self._v, self._heading, self._t_heading = t, v.copy(), heading, t
            return  # the first rate is only trusted once the heading confirms it
        dt = t - self._t
        if dt >= self.min_dt_s:
            alpha = 1.0 - math.exp(-dt / self.tau_s)
            a = (v - self._v) / dt
            norm = float(np.linalg.norm(a[:2]))
            if norm > self.max_accel:
                a[:2] *= self.max_accel / norm
            self.acceleration = self.acceleration + alpha * (a - self.acceleration)
            self._t, self._v = t, v.copy()
        self._update_rate(t, heading, yaw_rate)

    def _plausible(self, rate: float, fallback: float) -> float:
        return float(rate) if math.isfinite(rate) and abs(rate) <= self.max_yaw_rate else fallback

    def unbiased(self, yaw_rate: float) -> float:
        """A reported yaw rate (compass rad/s) less the learnt ``rate_bias``."""
        return float(yaw_rate) - self.rate_bias

    def _update_rate(self, t: float, heading: float, yaw_rate: float) -> None:
        dt = t - self._t_heading
        if dt <= 0.0:
            return
        moved = float(wrap_pi(heading - self._heading))
        self._heading, self._t_heading = heading, t
        if abs(moved) > self.max_yaw_rate * dt + self.step_tolerance_rad:
            self.steps_rejected += 1  # a step: the heading is re-seeded, the rate is kept
            return
        from_heading = moved / dt
        rate = self._plausible(yaw_rate, from_heading)
        if abs(rate - from_heading) > self.rate_tolerance:
            rate = from_heading  # the reported rate disagrees with how the heading moved
        else:
            beta = 1.0 - math.exp(-dt / self.bias_tau_s)
            self.rate_bias += beta * ((rate - from_heading) - self.rate_bias)
        rate -= self.rate_bias
        alpha = 1.0 - math.exp(-dt / self.tau_s)
        self.yaw_rate += alpha * (rate - self.yaw_rate)
