"""The MAVLink launcher's pilot follows the governor: a turning pilot flying a real autopilot
replans its yaw sticks when the master's PILOT_Y_RATE changes (``cmd/params``), as in the sim."""
from __future__ import annotations

import json

import pytest

from followme_core.geodesy import MissionFrame
from followme_nodes.launch_mavlink import MasterRemote
from followme_sim.mission import Mission
from followme_sim.world import make_pilot


def remote_of(pilot_kind: str) -> MasterRemote:
    m = Mission(pilot=pilot_kind)
    pilot = make_pilot(m, MissionFrame(*m.origin))
    return MasterRemote(bridge=None, pilot=pilot, duration_s=pilot.duration_s, now=lambda: 0.0,
                        log=lambda level, text: None)


def test_turning_pilot_takes_the_governors_yaw_rate():
    r = remote_of("turns")
    start, end, stick = r.pilot.turn_windows()[0]
    assert end - start == pytest.approx(90.0 / 5.0) and stick == pytest.approx(5.0 / 202.5)
    r.limits_changed(json.dumps({"LOIT_SPEED": 400.0, "PILOT_Y_RATE": 2.16}))
    start, end, stick = r.pilot.turn_windows()[0]
    assert end - start == pytest.approx(90.0 / 2.16) and stick == pytest.approx(1.0)
    # the yaw stick the autopilot is sent during the first turn: full deflection (RC4 1500 + 20 + 480 µs)
    assert r.pilot.sticks_at(0.5 * (start + end))[3] == pytest.approx(2000.0)


@pytest.mark.parametrize("text", ["not json", "[1, 2]", json.dumps({"LOIT_SPEED": 400.0})])
def test_other_parameters_or_bad_json_leave_the_turns_alone(text):
    r = remote_of("turns")
    before = r.pilot.turn_windows()
    r.limits_changed(text)
    assert r.pilot.turn_windows() == before


def test_a_plain_stick_pilot_ignores_the_yaw_rate():
    r = remote_of("sticks")
    t_before = r.pilot.rc_t.copy()
    r.limits_changed(json.dumps({"PILOT_Y_RATE": 2.16}))
    assert (r.pilot.rc_t == t_before).all()
