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


class TickedClock:
    """The ROS time between the ticks of a stepped ``/clock``, in ns.

    :meth:`observe` is called often (each link poll) with the ROS time and a steady time; a new
    ROS value is a tick, anchored at the steady time it was first seen. :meth:`now_ns` is the last
    tick plus the steady time since, capped at the last tick's size, so it never runs past the
    next tick (a sim slower than the wall) and equals the ROS time itself on a continuous
    clock (every observation is a new value). It errs early by at most the observation period.
    """

    def __init__(self) -> None:
        self._tick_ns: int | None = None
        self._seen_ns = 0
        self._step_ns = 0

    def observe(self, ros_ns: int, steady_ns: int) -> None:
        """Note the ROS time ``ros_ns`` read at ``steady_ns`` (both ns)."""
        if ros_ns == self._tick_ns:
            return
        if self._tick_ns and ros_ns > self._tick_ns:  # a step from 0 is the clock starting, not a tick
            self._step_ns = ros_ns - self._tick_ns
        self._tick_ns, self._seen_ns = ros_ns, steady_ns

    def now_ns(self, ros_ns: int, steady_ns: int) -> int:
        """The ROS time (ns) at ``steady_ns``, given the ROS clock reads ``ros_ns`` now; 0 (no time
        yet) until the clock has stepped once, since a sample stamped on the bare staircase would
        anchor :class:`SampleStamps` up to a tick early for good."""
        self.observe(ros_ns, steady_ns)
        if not self._step_ns:
            return 0
        return ros_ns + min(max(steady_ns - self._seen_ns, 0), self._step_ns)


__all__ = ["SampleStamps", "TickedClock"]
