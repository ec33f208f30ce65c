"""Times the protocol nodes give their state machines: an odometry's own sample time, and the
ROS time read between the steps of a stepped /clock."""
from types import SimpleNamespace

import numpy as np
import pytest

from followme_msgs_py.vehicle_io import Odom, VehicleStatus, vehicle_state


def odom(stamp: float) -> Odom:
    return Odom(stamp=stamp, position=np.zeros(3), velocity=np.zeros(3), heading=0.0, yaw_rate=0.0)


def test_vehicle_state_is_dated_at_the_odometry_sample_time():
    air = VehicleStatus(mode="LOITER", armed=True, landed=False)
    assert vehicle_state(10.30, odom(10.21), air).now == pytest.approx(10.21)   # read 90 ms after the sample
    assert vehicle_state(10.30, odom(10.38), air).now == pytest.approx(10.38)   # a step ahead of a staircase
    # a stamp from another clock, or none: the receive time
    assert vehicle_state(10.30, odom(0.0), air).now == pytest.approx(10.30)
    assert vehicle_state(10.30, odom(1.7e9), air).now == pytest.approx(10.30)
    st = vehicle_state(10.30, odom(10.21), air)
    assert st.armed and not st.landed


class SteppedClock:
    """An rclpy-like clock on a /clock that steps 0.1 s at a time."""

    def __init__(self) -> None:
        self.ns = 0

    def now(self):
        return SimpleNamespace(nanoseconds=self.ns)


def test_node_time_reads_between_the_steps_of_a_stepped_clock(monkeypatch):
    from followme_nodes import clock_ticks

    steady = {"ns": 5_000_000_000}
    monkeypatch.setattr(clock_ticks.time, "monotonic_ns", lambda: steady["ns"])
    clock = SteppedClock()
    t = clock_ticks.NodeTime(clock)
    clock.ns = 1_000_000_000
    assert t.now_s() == pytest.approx(1.0)          # not stepped yet: the clock itself
    clock.ns = 1_100_000_000
    assert t.now_s() == pytest.approx(1.1)          # the step, seen at once
    steady["ns"] += 60_000_000
    assert t.now_s() == pytest.approx(1.16)         # 60 ms later, the clock still at 1.1 s
    steady["ns"] += 500_000_000
    assert t.now_s() == pytest.approx(1.2)          # never past the next step
    clock.ns = 1_200_000_000
    assert t.now_s() == pytest.approx(1.2)
