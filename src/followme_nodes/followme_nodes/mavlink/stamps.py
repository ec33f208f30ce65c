"""Time stamps of autopilot samples on the ROS clock.

A sample's own time is the autopilot's ``time_boot_ms``; :class:`SampleStamps` carries it onto
the ROS clock (wall or ``/clock`` time) with an offset taken at the least-delayed sample seen,
so that two samples read in one poll (or within one tick of a coarse ``/clock``) keep their real
spacing instead of sharing the poll's time.  A sample whose boot time does not advance is a
repeat and gets no stamp, and so does a sample read while the ROS clock is still at 0 (no
``/clock`` yet).  The offset is taken again when the stamps fall more than ``max_lag_s`` behind
the ROS clock (the two clocks run at different rates, or the autopilot rebooted).  Stamps are
integer nanoseconds and strictly increasing through every re-anchoring.
"""
from __future__ import annotations

MIN_STEP_NS = 1000


class SampleStamps:
    """Autopilot boot time → ROS time in ns, strictly increasing (see the module doc)."""

    def __init__(self, max_lag_s: float = 0.3) -> None:
        self.max_lag_ns = int(max_lag_s * 1e9)
        self.offset_ns: int | None = None
        self.last_boot_ns: int | None = None
        self.last_ns: int | None = None
        self.repeats = 0
        self.reanchored = 0

    def stamp_ns(self, boot_s: float, ros_now_ns: int) -> int | None:
        """The ROS stamp (ns) of a sample taken at ``boot_s`` (s) and read at ``ros_now_ns``;
        None for a repeat or before the ROS clock has started."""
        boot = int(round(boot_s * 1e9))
        if ros_now_ns <= 0:
            return None
        if self.last_boot_ns is not None and boot == self.last_boot_ns:
            self.repeats += 1
            return None
        rebooted = self.last_boot_ns is not None and boot < self.last_boot_ns
        self.last_boot_ns = boot
        candidate = int(ros_now_ns) - boot
        if self.offset_ns is None or rebooted or candidate < self.offset_ns:
            self.offset_ns = candidate
        elif candidate - self.offset_ns > self.max_lag_ns:
            self.offset_ns = candidate
            self.reanchored += 1
        t = boot + self.offset_ns
        if self.last_ns is not None and t <= self.last_ns:
            t = self.last_ns + MIN_STEP_NS
        self.last_ns = t
        return t


__all__ = ["SampleStamps"]
