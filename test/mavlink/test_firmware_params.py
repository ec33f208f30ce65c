"""The governor's ArduCopter 4.x parameters under the names and floors of an older autopilot."""
from __future__ import annotations

import pytest

from followme_core.firmware_params import firmware_params, floored
from followme_core.governor import PilotLimits
from followme_nodes.launch_mavlink import mission_autopilot_params
from followme_sim.mission import Mission


def test_the_governors_pilot_limits_on_arducopter_3_5():
    limits = PilotLimits(speed_mps=4.0, yaw_rate=0.0377, accel_mps2=0.8, yaw_accel=0.0377).ardupilot_params()
    out, dropped, raised = firmware_params(limits, "arducopter-3.5")
    assert out["WPNAV_LOIT_SPEED"] == pytest.approx(400.0)
    # 3.5's full yaw stick is 4500 cd times ACRO_YAW_P: the governor's 2.16 deg/s is 0.048
    assert out["ACRO_YAW_P"] == pytest.approx(limits["PILOT_Y_RATE"] / 45.0)
    assert out["WPNAV_LOIT_MAXA"] == limits["LOIT_ACC_MAX"]
    assert out["WPNAV_LOIT_MINA"] == limits["LOIT_BRK_ACCEL"]
    # the governor's 216 cdeg/s² would leave 3.5's pitch axis 21.6 deg/s²: raised to 3.5's default
    assert limits["ATC_ACCEL_Y_MAX"] < 27000.0
    assert out["ATC_ACCEL_Y_MAX"] == 27000.0
    assert raised == {"ATC_ACCEL_Y_MAX": (limits["ATC_ACCEL_Y_MAX"], 27000.0)}
    assert dropped == ["LOIT_ANG_MAX"]
    assert not {"LOIT_SPEED", "PILOT_Y_RATE", "LOIT_ACC_MAX", "LOIT_BRK_ACCEL"} & set(out)


def test_4x_names_pass_through():
    values = {"LOIT_SPEED": 400.0, "PILOT_Y_RATE": 2.0}
    assert firmware_params(values, "arducopter-4.7") == (values, [], {})
    assert firmware_params(values, "") == (values, [], {})
    # 4.x shapes the thrust vector, not Euler angles: a small yaw acceleration stays as asked
    assert firmware_params({"ATC_ACCEL_Y_MAX": 21.6}, "arducopter-4.7").values == {"ATC_ACCEL_Y_MAX": 21.6}


def test_floors_keep_larger_values_and_4x_names():
    assert floored({"ATC_ACCEL_Y_MAX": 50000.0, "LOIT_SPEED": 400.0}, "arducopter-3.5") == (
        {"ATC_ACCEL_Y_MAX": 50000.0, "LOIT_SPEED": 400.0}, {})
    assert floored({"ATC_ACCEL_Y_MAX": 21.6}, "arducopter-3.5") == (
        {"ATC_ACCEL_Y_MAX": 27000.0}, {"ATC_ACCEL_Y_MAX": (21.6, 27000.0)})


def test_the_missions_master_parameters_on_3_5():
    assert "WPNAV_LOIT_SPEED" in mission_autopilot_params(Mission(firmware="arducopter-3.5"), master=True)
    assert "LOIT_SPEED" in mission_autopilot_params(Mission(firmware="arducopter-4.7"), master=True)


def test_a_3_5_bridge_sets_the_governors_limits_under_3_5_names():
    from mavlink_fakes import STABILIZE, FakeAutopilot, logs, sent

    f = FakeAutopilot(firmware_profile="arducopter-3.5")
    f.heartbeat(0.0, STABILIZE, False)
    acts = f.core.set_params(0.1, {"LOIT_SPEED": 400.0, "PILOT_Y_RATE": 2.16, "LOIT_ANG_MAX": 2.8})
    sets = {m.param_id: m.param_value for m in sent(acts, "PARAM_SET")}
    assert sets == pytest.approx({"WPNAV_LOIT_SPEED": 400.0, "ACRO_YAW_P": 0.048})
    assert any("arducopter-3.5 has no LOIT_ANG_MAX: not set" in s for s in logs(acts, "info"))


def test_a_3_5_bridge_raises_the_yaw_acceleration_to_the_floor():
    from mavlink_fakes import STABILIZE, FakeAutopilot, logs, sent

    f = FakeAutopilot(firmware_profile="arducopter-3.5")
    f.heartbeat(0.0, STABILIZE, False)
    acts = f.core.set_params(0.1, {"ATC_ACCEL_Y_MAX": 21.6})
    assert {m.param_id: m.param_value for m in sent(acts, "PARAM_SET")} == {"ATC_ACCEL_Y_MAX": 27000.0}
    assert any("ATC_ACCEL_Y_MAX 21.6 raised to 27000" in s for s in logs(acts, "info"))


def test_the_simulated_3_5_master_gets_the_floor_too():
    from followme_sim.world import World

    w = World(Mission(firmware="arducopter-3.5", uavs=3, governor=True))
    w.limit_pilot(0, {"ATC_ACCEL_Y_MAX": 21.6, "LOIT_SPEED": 400.0})
    assert w.model.profile.p("ATC_ACCEL_Y_MAX") == 27000.0
    assert w.model.profile.p("LOIT_SPEED") == 400.0
    w47 = World(Mission(firmware="arducopter-4.7", uavs=3, governor=True))
    w47.limit_pilot(0, {"ATC_ACCEL_Y_MAX": 21.6})
    assert w47.model.profile.p("ATC_ACCEL_Y_MAX") == 21.6
