"""Time stamps of autopilot samples on the ROS clock.

A sample's own time is the autopilot's ``time_boot_ms``; :class:`SampleStamps` carries it onto
the ROS clock (wall or ``/clock`` seconds) with an offset taken at the least-delayed sample seen,
so that two samples read in one poll (or within one tick of a coarse ``/clock``) keep their real
spacing instead of sharing the poll's time.  A sample whose boot time does not advance is a
repeat and gets no stamp.  The offset is taken again when the stamps fall more than ``max_lag_s``
behind the ROS clock (the two clocks run at different rates, or the autopilot rebooted); the
stamps stay strictly increasing through every re-anchoring.
"""
from __future__ import annotations

MIN_STEP_S = 1e-6


class SampleStamps:
    """Autopilot boot time (s) → ROS time (s), strictly increasing (see the module doc)."""

    def __init__(self, max_lag_s: float = 0.3) -> None:
        self.max_lag_s = float(max_lag_s)
        self.offset: float | None = None
        self.last_boot: float | None = None
        self.last_stamp: float | None = None
        self.repeats = 0
        self.reanchored = 0

    def stamp(self, boot_s: float, ros_now: float) -> float | None:
        """The ROS stamp of a sample taken at ``boot_s`` and read at ``ros_now``; None for a repeat."""
        if self.last_boot is not None and boot_s == self.last_boot:
            self.repeats += 1
            return None
        rebooted = self.last_boot is not None and boot_s < self.last_boot
        self.last_boot = boot_s
        candidate = ros_now - boot_s
        if self.offset is None or rebooted or candidate < self.offset:
            self.offset = candidate
        elif candidate - self.offset > self.max_lag_s:
            self.offset = candidate
            self.reanchored += 1
        t = boot_s + self.offset
        if self.last_stamp is not None and t <= self.last_stamp:
            t = self.last_stamp + MIN_STEP_S
        self.last_stamp = t
        return t


__all__ = ["SampleStamps"]
