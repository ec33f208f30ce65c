"""The ROS time between the ticks of a stepped ``/clock``.

A simulation that publishes ``/clock`` in steps (0.1 s of sim time a message, say) makes every
node's ROS time a staircase: a message handled just before the next step is dated up to one step
early.  A follower that extrapolates its leader to that time then sends a target one step stale
(at 5 m/s, 0.5 m behind).  :class:`TickedClock` reads the time between steps from a steady clock;
:class:`NodeTime` is that reading for a node's own clock, as the protocol nodes use it.
"""
from __future__ import annotations

import time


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


class NodeTime:
    """A node clock's time in seconds, read between the steps of a stepped ``/clock``
    (:class:`TickedClock`); the clock's own value until it has stepped once, and on a continuous
    (wall or finely stepped) clock the same as the clock."""

    def __init__(self, clock) -> None:
        """``clock``: an rclpy Clock (``node.get_clock()``)."""
        self._clock = clock
        self._ticks = TickedClock()

    def now_s(self) -> float:
        """The time now, s."""
        ros = self._clock.now().nanoseconds
        return (self._ticks.now_ns(ros, time.monotonic_ns()) or ros) * 1e-9
