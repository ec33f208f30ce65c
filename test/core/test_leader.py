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


def fly_track(f: LeaderFilter, t1: float, dt: float, pos, vel_reported):
    for t in np.arange(0.0, t1, dt):
        f.update(float(t), vel_reported(t), 0.0, 0.0, pos(t))


def test_velocity_is_corrected_to_how_the_position_moves():
    """The position moves 2 % faster than the reported velocity and 1.5° clockwise of it (as a
    3.5.7 SITL master's did): the corrected velocity is the position's."""
    v = np.array([-1.7, -4.6, 0.0])
    c, s = math.cos(math.radians(-1.5)), math.sin(math.radians(-1.5))
    true = 1.02 * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], 0.0])
    f = LeaderFilter()
    fly_track(f, 60.0, 0.2, lambda t: true * t, lambda t: v)
    assert np.hypot(*(f.unbiased_velocity(v)[:2] - true[:2])) < 0.01
    assert np.hypot(*(v[:2] - true[:2])) > 0.15   # the uncorrected one is off by this


def test_consistent_reports_learn_no_bias():
    """Position the exact integral of an accelerating, turning velocity: no bias is learnt."""
    f = LeaderFilter()
    fly_track(f, 60.0, 0.25,
              lambda t: np.array([5.0 * math.sin(0.2 * t) / 0.2, 2.0 * t + 0.05 * t * t, 0.0]),
              lambda t: np.array([5.0 * math.cos(0.2 * t), 2.0 + 0.1 * t, 0.0]))
    assert np.hypot(*f.velocity_bias[:2]) < 0.02


def test_a_position_reset_does_not_teach_a_bias():
    f = LeaderFilter()
    v = np.array([3.0, 0.0, 0.0])
    fly_track(f, 20.0, 0.2, lambda t: v * t + (np.array([8.0, -5.0, 0.0]) if t >= 10.0 else 0.0), lambda t: v)
    assert f.position_steps_rejected == 1
    assert np.hypot(*f.velocity_bias[:2]) < 1e-9
    # without positions nothing is learnt
    g = LeaderFilter()
    fly(g, 0.0, 10.0, 0.2, lambda t: 0.0, lambda t: 0.0, vel=lambda t: (3.0, 0.0, 0.0))
    assert not g.velocity_bias.any()
