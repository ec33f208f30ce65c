"""Follower control laws."""
import math

import numpy as np
import pytest

from followme_core.control import LeaderState, PaperLaw, PredictiveLaw, make_control_law
from followme_core.headings import body_to_map


def test_paper_law_is_equation_1_position_only():
    leader = LeaderState(position=np.array([100.0, 200.0, 30.0]), heading=math.radians(30), stamp=5.0)
    off = np.array([75.0, -75.0])
    sp = PaperLaw().setpoint(leader, off, now=9.0)  # time plays no part
    h = math.radians(30)
    dx = off[0] * math.cos(h) + off[1] * math.sin(h)
    dy = off[1] * math.cos(h) - off[0] * math.sin(h)
    assert sp.position == pytest.approx([100 + dx, 200 + dy, 30.0])
    assert sp.velocity is None and sp.yaw is None


def test_predictive_law_extrapolates_and_feeds_forward():
    leader = LeaderState(position=np.array([0.0, 0.0, 20.0]), heading=0.0, velocity=np.array([0.0, 5.0, 0.0]),
                         yaw_rate=0.1, stamp=10.0)
    off = np.array([10.0, 0.0])
    law = PredictiveLaw()
    sp = law.setpoint(leader, off, now=11.0)
    expect_xy = np.array([0.0, 5.0]) + body_to_map(off, 0.1)
    assert sp.position[:2] == pytest.approx(expect_xy)
    # analytic feed-forward equals the numerical derivative of the predicted slot
    no_ff = PredictiveLaw(feed_forward=False)
    eps = 1e-4
    a = no_ff.setpoint(leader, off, 11.0).position
    b = no_ff.setpoint(leader, off, 11.0 + eps).position
    assert sp.velocity == pytest.approx((b - a) / eps, abs=1e-3)


def test_predictive_law_caps_extrapolation_of_stale_messages():
    leader = LeaderState(position=np.zeros(3), heading=0.0, velocity=np.array([10.0, 0.0, 0.0]), stamp=0.0)
    sp = PredictiveLaw(max_extrapolation_s=2.0).setpoint(leader, np.zeros(2), now=100.0)
    assert sp.position[0] == pytest.approx(20.0)


def test_unknown_law():
    with pytest.raises(ValueError, match="unknown control law"):
        make_control_law("pid")
    assert make_control_law("paper").name == "paper"


# --- the formation law ---------------------------------------------------------------------------
from followme_core.control import FormationLaw  # noqa: E402


def _leader(**kw):
    base = dict(position=np.array([0.0, 0.0, 20.0]), heading=0.0, velocity=np.zeros(3), stamp=0.0)
    base.update(kw)
    return LeaderState(**base)


def test_formation_law_extrapolates_acceleration_for_a_bounded_horizon():
    law = FormationLaw(accel_horizon_s=1.0)
    lead = _leader(velocity=np.array([2.0, 0.0, 0.0]), acceleration=np.array([1.0, 0.0, 0.0]))
    sp = law.setpoint(lead, np.array([0.0, 10.0]), now=0.5)
    # x = v t + a t²/2 at 0.5 s; velocity v + a t
    assert sp.position[0] == pytest.approx(2.0 * 0.5 + 0.5 * 0.25)
    assert sp.velocity[0] == pytest.approx(2.5)
    no_coast = FormationLaw(accel_horizon_s=1.0, coast_after_periods=None)
    later = no_coast.setpoint(lead, np.array([0.0, 10.0]), now=2.0)
    assert later.velocity[0] == pytest.approx(3.0)  # the acceleration stops after 1 s
    assert later.position[0] == pytest.approx(2.0 * 2.0 + 1.0 * (1.0 * 2.0 - 0.5))


def test_formation_law_coasts_on_news_older_than_one_and_a_half_periods():
    law = FormationLaw(accel_horizon_s=0.0, coast_tau_s=2.0, coast_after_min_s=0.0)
    for k in range(5):  # Coordinates every 0.5 s: the law learns the period from their stamps
        lead = _leader(velocity=np.array([4.0, 0.0, 0.0]), stamp=0.5 * k)
        law.setpoint(lead, np.array([0.0, 10.0]), now=0.5 * k)
    on_time = law.setpoint(lead, np.array([0.0, 10.0]), now=2.0 + 0.7)   # 1.4 periods: flies on
    assert on_time.velocity[0] == pytest.approx(4.0)
    late = law.setpoint(lead, np.array([0.0, 10.0]), now=2.0 + 2.25)     # 4.5 periods: 1.5 s coasting
    decay = math.exp(-(2.25 - 0.75) / 2.0)
    assert late.velocity[0] == pytest.approx(4.0 * decay)
    assert late.position[0] == pytest.approx(4.0 * 0.75 + 4.0 * 2.0 * (1.0 - decay))


def test_formation_law_never_asks_more_speed_than_the_vehicle_has():
    law = FormationLaw(speed_limit_mps=9.5)
    offsets = np.array([[75.0, 75.0], [-75.0, -75.0], [0.0, 75.0]])
    lead = _leader(velocity=np.array([0.0, 5.0, 0.0]), yaw_rate=math.radians(5.0))
    batch = law.setpoints(lead, offsets, now=0.0)
    assert np.all(np.hypot(batch.velocity[:, 0], batch.velocity[:, 1]) <= 9.5 + 1e-9)
    pred = PredictiveLaw().setpoints(lead, offsets, now=0.0)
    assert np.hypot(*pred.velocity[1, :2]) > 12.0  # what the previous law asked of the rear corner


def test_a_heading_step_moves_the_slot_round_the_master_not_across():
    law = FormationLaw(resend_period_s=0.1)
    off = np.array([0.0, 75.0])  # ahead of the master
    law.setpoint(_leader(heading=0.0), off, now=0.0)
    # the master's heading flips by 180°: the slot jumps behind the master
    closest = np.inf
    t = 0.0
    for _ in range(200):
        t += 0.1
        sp = law.setpoint(_leader(heading=math.pi, stamp=t), off, now=t)
        closest = min(closest, float(np.hypot(*sp.position[:2])))
    assert closest > 70.0  # every target on the circle of the slot's radius
    assert sp.position[:2] == pytest.approx([0.0, -75.0], abs=1e-6)  # and it gets there


def test_separation_guard_moves_a_target_the_master_is_closing_on():
    law = FormationLaw(guard_fraction=0.5, guard_horizon_s=5.0, speed_limit_mps=9.5)
    # the master flies north at 12 m/s, faster than the slave may: the slot 20 m ahead is closed on
    lead = _leader(velocity=np.array([0.0, 12.0, 0.0]))
    sp = law.setpoint(lead, np.array([0.0, 20.0]), now=0.0)
    rel, dv = sp.position[:2], sp.velocity[:2] - np.array([0.0, 12.0])
    s = np.clip(-(rel @ dv) / (dv @ dv), 0.0, 5.0)
    assert np.hypot(*(rel + dv * s)) >= 0.5 * 20.0 - 1e-9   # its closest approach keeps d/2
    assert sp.position[0] > 0.0                               # moved aside (to the right of travel)
    unguarded = FormationLaw(guard_fraction=0.0).setpoint(lead, np.array([0.0, 20.0]), now=0.0)
    assert abs(unguarded.position[0]) < 1e-9                  # without the guard: on the master's path


def test_separation_guard_leaves_a_slot_that_keeps_its_place():
    # a 25 m matrix's front slot, the master cruising at 4 m/s: the slot moves with it
    lead = _leader(velocity=np.array([0.0, 4.0, 0.0]))
    guarded = FormationLaw().setpoint(lead, np.array([0.0, 25.0]), now=0.0)
    assert guarded.position[:2] == pytest.approx([0.0, 25.0])


def test_formation_law_batch_rows_equal_single_calls():
    offsets = np.array([[75.0, 0.0], [0.0, -75.0], [-75.0, 75.0]])
    lead = _leader(velocity=np.array([1.0, 2.0, 0.0]), yaw_rate=0.02, acceleration=np.array([0.3, 0.0, 0.0]))
    batch = FormationLaw().setpoints(lead, offsets, now=0.7)
    for i, off in enumerate(offsets):
        one = FormationLaw().setpoint(lead, off, now=0.7)
        assert batch.row(i).position == pytest.approx(one.position)
        assert batch.row(i).velocity == pytest.approx(one.velocity)
