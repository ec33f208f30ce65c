"""The turn and speed governor: limits that the formation's outer slot can fly."""
import math

import numpy as np
import pytest

from followme_core.formations import make_formation
from followme_core.governor import GovernorConfig, SlaveLimits, pilot_limits

OFFSETS = make_formation("matrix", 8, 75.0).offsets  # the 3×3 matrix: corners at 106 m


def test_outer_slot_speed_and_acceleration_stay_within_the_margin():
    cfg = GovernorConfig(slave=SlaveLimits(10.0, 2.5), margin=0.8, max_speed_mps=5.0)
    lim = pilot_limits(OFFSETS, cfg)
    radius = float(np.hypot(*OFFSETS.T).max())
    assert radius == pytest.approx(75.0 * math.sqrt(2))
    # the corner slot's speed in a full-rate turn at full master speed
    assert lim.speed_mps + lim.yaw_rate * radius <= 0.8 * 10.0 + 1e-9
    assert lim.yaw_rate * (lim.speed_mps + lim.yaw_rate * radius) <= 0.8 * 2.5 + 1e-9
    assert lim.yaw_accel * radius <= 0.8 * 2.5 + 1e-9
    assert lim.accel_mps2 <= 0.8 * 2.5 + 1e-9
    # and the 90° turns at 5°/s of the turning pilot are not allowed for this formation
    assert math.degrees(lim.yaw_rate) < 5.0


def test_a_bigger_formation_or_slower_slaves_turn_slower():
    base = pilot_limits(OFFSETS)
    wide = pilot_limits(2 * OFFSETS)
    slow = pilot_limits(OFFSETS, GovernorConfig(slave=SlaveLimits(6.0, 2.5)))
    assert wide.yaw_rate < base.yaw_rate
    assert slow.yaw_rate < base.yaw_rate and slow.speed_mps < base.speed_mps


def test_centripetal_bound_binds_for_weak_acceleration():
    weak = GovernorConfig(slave=SlaveLimits(10.0, 0.2))
    lim = pilot_limits(OFFSETS, weak)
    radius = float(np.hypot(*OFFSETS.T).max())
    assert lim.yaw_rate * (lim.speed_mps + lim.yaw_rate * radius) == pytest.approx(0.8 * 0.2)


def test_ardupilot_parameters_are_in_firmware_units():
    lim = pilot_limits(OFFSETS)
    p = lim.ardupilot_params()
    assert p["LOIT_SPEED"] == pytest.approx(100 * lim.speed_mps, abs=0.1)
    assert p["PILOT_Y_RATE"] == pytest.approx(math.degrees(lim.yaw_rate), abs=1e-3)
    assert p["ATC_ACCEL_Y_MAX"] == pytest.approx(100 * math.degrees(lim.yaw_accel), abs=0.1)
    # LOITER's drag at full speed (from the lean) plus its brake stay within the acceleration
    drag = math.tan(math.radians(p["LOIT_ANG_MAX"])) * 9.80665  # degrees, as ArduCopter 4.x
    assert drag + p["LOIT_BRK_ACCEL"] / 100 == pytest.approx(lim.accel_mps2, rel=1e-3)
    assert p["LOIT_ACC_MAX"] / 100 <= lim.accel_mps2


@pytest.mark.parametrize("kw", [dict(margin=0.0), dict(margin=1.5), dict(speed_share=1.0),
                                dict(slave=SlaveLimits(0.0, 2.5))])
def test_impossible_governor_settings_are_refused(kw):
    with pytest.raises(ValueError):
        GovernorConfig(**kw)
