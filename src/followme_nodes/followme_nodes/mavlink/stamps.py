"""Time stamps of autopilot samples on the ROS clock.

A sample's own time is the autopilot's ``time_boot_ms``; :class:`SampleStamps` carries it onto
the ROS clock (wall or ``/clock`` time) with an offset, so that two samples read in one poll keep
their real spacing instead of sharing the poll's time.  The offset is a low quantile of
(ROS time read − boot time) over the last ``window_s`` of samples: the least-delayed reads, but
not one read that a stalled executor made look early, and a window that follows an autopilot
clock running a little slower or faster than the ROS clock (over a 700 s flight SITL drifted by
tenths of a second, which a flight-long minimum only caught up with at each re-anchoring).  A
sample whose boot time does not advance is a repeat and gets no stamp, and so does a sample read
while the ROS clock is still at 0 (no ``/clock`` yet).  The window starts again when a read is
more than ``max_lag_s`` later than the offset says (the autopilot rebooted, or the clocks
jumped).  Stamps are integer nanoseconds and strictly increasing through every re-anchoring.

A ``/clock`` that ticks (0.1 s of sim time a message, say) makes the ROS time a staircase. Read
on it, a vehicle whose samples always arrive at the same phase of the tick (an autopilot and a
sim clock both running at the wall's pace) would get an offset up to one tick early or late,
its own for the whole flight: at 4 m/s, 0.1 s puts its recorded track 0.4 m off its true place,
and a master's Coordinates 0.4 m ahead. :class:`TickedClock` reads the ROS time between ticks
instead: the last tick plus the steady time since it was first seen, never past the next one.
"""
from __future__ import annotations

from collections import deque

from ..clock_ticks import TickedClock

MIN_STEP_NS = 1000


class SampleStamps:
    """Autopilot boot time → ROS time in ns, strictly increasing (see the module doc)."""

    def __init__(self, max_lag_s: float = 0.3, window_s: float = 5.0, quantile: float = 0.1) -> None:
        self.max_lag_ns = int(max_lag_s * 1e9)
        self.window_ns = int(window_s * 1e9)
        self.quantile = float(quantile)
        self.offset_ns: int | None = None
        self.last_boot_ns: int | None = None
        self.last_ns: int | None = None
        self.repeats = 0
        self.reanchored = 0
        self._window: deque[tuple[int, int]] = deque()  # (boot ns, candidate offset ns)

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
        w = self._window
        if self.offset_ns is None or rebooted:
            w.clear()
        elif candidate - self.offset_ns > self.max_lag_ns:
            w.clear()
            self.reanchored += 1
        w.append((boot, candidate))
        while w[0][0] < boot - self.window_ns:
            w.popleft()
        ordered = sorted(c for _, c in w)
        self.offset_ns = ordered[int(self.quantile * (len(ordered) - 1))]
        t = boot + self.offset_ns
        if self.last_ns is not None and t <= self.last_ns:
            t = self.last_ns + MIN_STEP_NS
        self.last_ns = t
        return t


__all__ = ["SampleStamps", "TickedClock"]
