"""Many steps in one call: stick changes and state snapshots handled inside the compiled loop.

The batch engine used to return to Python at every stick sample (5 Hz), every record sample
(10 Hz) and every collision check (10 Hz), about 100 µs each.
:func:`~followme_sim.vehicle.kernels.drive_kernel` takes those schedules instead:

* a :class:`StickSchedule` for one vehicle (the master's RC, pilot-relative times), applied at
  the first step boundary at or after each sample time, as ``StickPilot.apply`` did between
  world steps (the sample held is the last one with ``t <= now - start``);
* up to two snapshot streams (:data:`COLLISION`, :data:`RECORD`), each with a next time and a
  period: at the first step boundary with ``now + 1e-9 >= next`` the state is copied out and
  ``next = now + period``, as the recorder and the collision monitor schedule themselves.

The physics is :func:`~followme_sim.vehicle.kernels.step_kernel`, one step at a time, so the
result equals stepping the same number of steps in any split.  Frames: ENU m, compass rad.
The compiled loop itself lives in ``kernels.py`` beside the step it calls: numba's on-disk
cache is keyed by each function's own source file, so a loop cached in another file would
keep running an old step after ``kernels.py`` changed.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

COLLISION, RECORD = 0, 1
STREAMS = 2


@dataclass
class StickSchedule:
    """RC samples for vehicle ``row``: ``t`` (m,) s from ``start`` (sim s), ``pwm`` (m, 4) µs in
    RCMAP order (roll, pitch, throttle, yaw).  ``cursor`` counts the samples already applied."""

    row: int
    t: NDArray[np.float64]
    pwm: NDArray[np.float64]
    start: float
    cursor: NDArray[np.int64] = field(default_factory=lambda: np.zeros(1, np.int64))

    def __post_init__(self) -> None:
        self.t = np.ascontiguousarray(self.t, dtype=np.float64)
        self.pwm = np.ascontiguousarray(self.pwm, dtype=np.float64).reshape(-1, 4)


@dataclass
class SnapshotClock:
    """When the snapshot streams next fire (sim s; inf = off) and their periods (s)."""

    next: NDArray[np.float64] = field(default_factory=lambda: np.full(STREAMS, np.inf))
    period: NDArray[np.float64] = field(default_factory=lambda: np.full(STREAMS, np.inf))

    def min_period(self) -> float:
        on = self.period[np.isfinite(self.next)]
        return float(on.min()) if on.size else np.inf


@dataclass
class Snapshots:
    """States copied out during one :meth:`SwarmModel.advance`: ``t`` (S,) s, ``kind`` (S,) bit
    mask of streams, ``pos``/``vel`` (S, n, 3) true ENU m and m/s, ``yaw`` (S, n) compass rad
    (unwrapped as the model holds it), ``yaw_rate`` (S, n) rad/s clockwise, ``landed`` (S, n)."""

    t: NDArray[np.float64]
    kind: NDArray[np.int64]
    pos: NDArray[np.float64]
    vel: NDArray[np.float64]
    yaw: NDArray[np.float64]
    yaw_rate: NDArray[np.float64]
    landed: NDArray[np.bool_]

    @classmethod
    def empty(cls, capacity: int, n: int) -> Snapshots:
        return cls(np.empty(capacity), np.zeros(capacity, np.int64), np.empty((capacity, n, 3)),
                   np.empty((capacity, n, 3)), np.empty((capacity, n)), np.empty((capacity, n)),
                   np.empty((capacity, n), np.bool_))

    def head(self, count: int) -> Snapshots:
        return Snapshots(self.t[:count], self.kind[:count], self.pos[:count], self.vel[:count],
                         self.yaw[:count], self.yaw_rate[:count], self.landed[:count])

    def of(self, stream: int) -> Snapshots:
        """The snapshots taken for ``stream``."""
        sel = (self.kind >> stream) & 1 == 1
        if sel.all():  # the usual case (streams on one period): views, no copies
            return self
        return Snapshots(self.t[sel], self.kind[sel], self.pos[sel], self.vel[sel], self.yaw[sel],
                         self.yaw_rate[sel], self.landed[sel])

    def __len__(self) -> int:
        return int(self.t.shape[0])


def snapshot_capacity(k: int, dt: float, clock: SnapshotClock) -> int:
    """Rows enough for ``k`` steps of ``dt`` (each stream fires at most once per step)."""
    p = clock.min_period()
    if not np.isfinite(p):
        return 1 if np.isfinite(clock.next).any() else 0
    per_stream = int(np.ceil(k * dt / max(p, dt))) + 2
    return max(1, min(k, STREAMS * per_stream))
