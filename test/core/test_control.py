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
