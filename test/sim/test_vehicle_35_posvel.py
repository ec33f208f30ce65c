"""ArduCopter 3.5's GUIDED position + velocity controller in the vehicle model.

3.5 takes a SET_POSITION_TARGET with a velocity (type_mask 3520) in its own sub-mode
(guided_posvel_control_run): the velocity moves the position target on and is the position
controller's feed-forward.  A position-only target (3576) flies an AC_WPNav leg instead.
ENU metres, m/s, compass radians."""
from __future__ import annotations

import numpy as np
import pytest

from followme_sim.vehicle import SwarmModel, load_profile
from followme_sim.vehicle.model import SUB_POS, SUB_POSVEL
from followme_sim.vehicle.modes import Mode

BACKENDS = ["numpy", "numba"]
SPEED = 8.0       # m/s, east
PERIOD_S = 0.1    # one target per 0.1 s


def model35(backend: str) -> SwarmModel:
    m = SwarmModel(1, profile=load_profile("arducopter-3.5"), backend=backend,
                   initial_positions=np.array([[0.0, 0.0, 20.0]]), initial_yaw=np.array([np.pi / 2]))
    m.set_mode(0, Mode.GUIDED)
    return m


def lag_behind_moving_target(backend: str, with_velocity: bool) -> float:
    """Mean distance (m) from the vehicle to a target moving east at SPEED over the last 20 s
    of 50, the target sent every PERIOD_S with or without its velocity."""
    m = model35(backend)
    steps = int(round(PERIOD_S / m.dt))
    lag = []
    for k in range(int(50.0 / m.dt)):
        if k % steps == 0:
            vel = np.array([[SPEED, 0.0, 0.0]]) if with_velocity else None
            m.set_position_target(0, np.array([[SPEED * m.time, 0.0, 20.0]]), vel)
        m.step()
        if m.time > 30.0:
            lag.append(np.hypot(m.pos[0, 0] - SPEED * m.time, m.pos[0, 1]))
    return float(np.mean(lag))


@pytest.mark.parametrize("backend", BACKENDS)
def test_velocity_targets_are_tracked_closely_where_legs_lag(backend):
    with_vel = lag_behind_moving_target(backend, True)
    legs = lag_behind_moving_target(backend, False)
    assert with_vel < 1.0, with_vel
    assert legs > 3.0 * with_vel + 1.0, (legs, with_vel)


@pytest.mark.parametrize("backend", BACKENDS)
def test_the_target_kind_selects_the_sub_mode(backend):
    m = model35(backend)
    m.set_position_target(0, np.array([[10.0, 0.0, 20.0]]), np.array([[1.0, 0.0, 0.0]]))
    assert m.sub[0] == SUB_POSVEL
    m.step(5)
    m.set_position_target(0, np.array([[10.0, 0.0, 20.0]]))
    assert m.sub[0] == SUB_POS
    # 4.x has one GUIDED position controller for both kinds
    m47 = SwarmModel(1, backend=backend, initial_positions=np.array([[0.0, 0.0, 20.0]]))
    m47.set_position_target(0, np.array([[10.0, 0.0, 20.0]]), np.array([[1.0, 0.0, 0.0]]))
    assert m47.sub[0] == SUB_POS


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_silent_link_stops_the_target_after_the_timeout(backend):
    """One target at 5 m/s, then nothing: the target moves on for GUID_TIMEOUT (3 s, 15 m) and
    then holds, so the vehicle comes to rest there."""
    m = model35(backend)
    m.set_position_target(0, np.array([[0.0, 0.0, 20.0]]), np.array([[5.0, 0.0, 0.0]]))
    m.step(int(40.0 / m.dt))
    assert m.guid_timeout == pytest.approx(3.0)
    assert m.pos[0, 0] == pytest.approx(15.0, abs=0.5)
    assert np.hypot(*m.vel[0, :2]) < 0.05
