"""The master's motion filter: acceleration, and a yaw rate that a heading step cannot spike."""
import math

import numpy as np
import pytest

from followme_core.leader import LeaderFilter


def fly(f: LeaderFilter, t0: float, t1: float, dt: float, heading, rate, vel=lambda t: (0.0, 0.0, 0.0)):
    for t in np.arange(t0, t1, dt):
        f.update(float(t), vel(t), float(heading(t)) % (2 * math.pi), float(rate(t)))


def test_yaw_step_does_not_spike_the_rate():
    f = LeaderFilter()
    w = math.radians(5.0)
    fly(f, 0.0, 5.0, 0.02, lambda t: 1.0 + w * t, lambda t: w)
    assert abs(f.yaw_rate - w) < 1e-3
    # the heading jumps by 90° in one sample (a yaw reset) and the reported rate is the raw
    # difference of that sample, as a naive bridge computes it
    f.update(5.0, (0, 0, 0), (1.0 + w * 5.0 + math.pi / 2) % (2 * math.pi), (math.pi / 2) / 0.02)
    fly(f, 5.02, 6.0, 0.02, lambda t: 1.0 + w * t + math.pi / 2, lambda t: w)
    assert f.steps_rejected >= 1
    assert abs(f.yaw_rate - w) < math.radians(1.0)


def test_rate_disagreeing_with_the_heading_gives_way():
    f = LeaderFilter()
    # the heading is still, but the reported rate says 2 rad/s (below the plausibility bound)
    fly(f, 0.0, 3.0, 0.05, lambda t: 0.5, lambda t: 2.0)
    assert abs(f.yaw_rate) < 0.05


def test_acceleration_follows_a_velocity_ramp_and_is_bounded():
    f = LeaderFilter()
    fly(f, 0.0, 3.0, 0.1, lambda t: 0.0, lambda t: 0.0, vel=lambda t: (1.5 * t, 0.0, 0.0))
    assert abs(f.acceleration[0] - 1.5) < 0.05
    f.update(3.1, (100.0, 0.0, 0.0), 0.0, 0.0)  # a 100 m/s jump: a glitch, not a flight
    assert np.linalg.norm(f.acceleration[:2]) <= f.max_accel + 1e-9


def test_a_reported_rate_bias_is_learnt_against_the_heading_and_taken_off():
    # the heading turns at w, the autopilot reports w + b (an EKF trailing a drifting gyro, as
    # ArduCopter SITL does: about +0.045°/s); a heading step on the way is no bias
    f = LeaderFilter()
    w, b = math.radians(0.5), math.radians(0.045)
    fly(f, 0.0, 60.0, 0.1, lambda t: 1.0 + w * t, lambda t: w + b)
    f.update(60.0, (0, 0, 0), (1.0 + w * 60.0 + 0.5) % (2 * math.pi), w + b)  # a yaw reset
    fly(f, 60.1, 120.0, 0.1, lambda t: 1.5 + w * t, lambda t: w + b)
    assert f.rate_bias == pytest.approx(b, rel=0.05)
    assert f.unbiased(w + b) == pytest.approx(w, abs=0.05 * b)
    assert f.yaw_rate == pytest.approx(w, abs=0.05 * b)


def test_the_bias_is_not_learnt_from_a_rate_that_disagrees_with_the_heading():
    f = LeaderFilter()
    fly(f, 0.0, 30.0, 0.1, lambda t: 0.5, lambda t: 2.0)  # a broken rate, not a biased one
    assert f.rate_bias == 0.0
