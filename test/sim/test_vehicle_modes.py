"""Unit tests of the SwarmModel modes (ENU m, compass rad)."""
import numpy as np
import pytest

from followme_sim.vehicle import Mode, SwarmModel, load_profile
from followme_sim.vehicle.rc import climb_rate_demand, sticks

G = 9.80665


def airborne(n=1, **kw):
    p = np.zeros((n, 3))
    p[:, 2] = 15.0
    return SwarmModel(n, initial_positions=p, **kw)


def run(m, seconds, fn=None):
    vmax = amax = 0.0
    v_prev = m.vel.copy()
    for _ in range(int(round(seconds / m.dt))):
        if fn:
            fn(m)
        m.step()
        vmax = max(vmax, np.hypot(m.vel[:, 0], m.vel[:, 1]).max())
        a = (m.vel - v_prev) / m.dt
        amax = max(amax, np.hypot(a[:, 0], a[:, 1]).max())
        v_prev = m.vel.copy()
    return vmax, amax


def test_api_defaults_and_profiles():
    m = SwarmModel(3)
    assert m.pos.shape == (3, 3) and m.vel.shape == (3, 3) and m.yaw.shape == (3,)
    assert not m.armed.any() and m.landed.all()
    assert load_profile().name == "arducopter-4.7"
    assert load_profile("arducopter-3.5").p("WPNAV_ACCEL") == 100.0
    assert load_profile(params_override={"WPNAV_SPEED": 500}).p("WPNAV_SPEED") == 500.0
    with pytest.raises(KeyError):
        load_profile("px4")


def test_guided_speed_and_accel_limits_and_settling():
    m = airborne(2)
    m.set_position_target([0, 1], np.array([[0, 200, 15], [200, 0, 15.0]]))
    vmax, amax = run(m, 40.0)
    # WPNAV_SPEED 10 m/s (+2% firmware-like overshoot); lean limit 30 deg => g*tan30 = 5.7 m/s^2
    assert 9.5 < vmax < 10.4
    assert amax < G * np.tan(np.radians(30)) + 0.1
    run(m, 20.0)
    assert np.allclose(m.pos[:, :2], [[0, 200], [200, 0]], atol=0.1)
    assert np.abs(m.vel).max() < 0.05


def test_lean_limit_caps_top_speed():
    m = airborne(1, params_override={"WPNAV_SPEED": 2000})
    m.set_position_target(0, np.array([[0, 1000, 15.0]]))
    vmax, _ = run(m, 40.0)
    assert 9.8 < vmax < 10.6   # 30 deg lean vs drag: ~10.2 m/s as in SITL


def test_takeoff_land_disarm():
    m = SwarmModel(2)
    m.arm([0, 1])
    m.set_mode([0, 1], Mode.GUIDED)
    m.takeoff([0, 1], 10.0)
    assert not m.landed.any()
    run(m, 3.0)
    vz = m.vel[:, 2].max()
    assert 2.0 < vz <= 2.75   # WPNAV_SPEED_UP 2.5 m/s (+10%: the vertical loop catches up the lag)
    run(m, 12.0)
    assert np.allclose(m.pos[:, 2], 10.0, atol=0.1)
    m.land(1)
    run(m, 3.0)
    assert -0.55 < m.vel[1, 2] < -0.45   # LAND_SPEED 0.5 m/s below LAND_ALT_LOW 10 m
    run(m, 25.0)
    assert m.landed[1] and not m.armed[1] and m.pos[1, 2] == 0.0
    assert m.armed[0] and abs(m.pos[0, 2] - 10.0) < 0.1


def test_land_high_speed_above_alt_low():
    m = SwarmModel(1, initial_positions=np.array([[0, 0, 30.0]]))
    m.land(0)
    run(m, 5.0)
    assert -1.55 < m.vel[0, 2] < -1.4   # LAND_SPEED_HIGH 0 => WPNAV_SPEED_DN 1.5 m/s


def test_brake_hold():
    m = airborne(1)
    m.set_position_target(0, np.array([[0, 300, 15.0]]))
    run(m, 15.0)
    assert m.vel[0, 1] > 9.0
    m.hold(0)
    assert m.mode[0] == Mode.BRAKE
    run(m, 6.0)
    p = m.pos.copy()
    run(m, 5.0)
    assert np.abs(m.vel).max() < 0.05 and np.abs(m.pos - p).max() < 0.1


def test_yaw_compass_convention():
    m = airborne(1)
    m.set_position_target(0, np.array([[100.0, 0, 15]]))  # east
    run(m, 8.0)
    assert abs(m.yaw[0] - np.pi / 2) < 0.05   # WP_YAW_BEHAVIOR 2: face travel; east = +90 deg compass
    m.set_position_target(0, m.pos.copy(), yaw=np.array([np.radians(270.0)]))
    run(m, 10.0)
    assert abs(m.yaw[0] - 1.5 * np.pi) < 0.02


def test_rc_deadzones_and_mapping():
    prof = load_profile()
    pwm = np.array([[1515, 1485, 1500, 1519], [1521, 1479, 1500, 1521], [2000, 1000, 2000, 1000]], float)
    r, p, thr, y = sticks(pwm, prof)
    assert r[0] == 0 and p[0] == 0 and y[0] == 0       # inside RC*_DZ 20 us
    assert r[1] > 0 and p[1] < 0 and y[1] > 0
    assert r[2] == 1 and p[2] == -1 and y[2] == -1
    c = climb_rate_demand(np.array([0.5, 0.59, 1.0, 0.0]), prof)
    assert c[0] == 0 and c[1] == 0                      # THR_DZ 100/1000 mid band
    assert c[2] == pytest.approx(2.5) and c[3] == pytest.approx(-2.5)


def test_loiter_sticks():
    m = airborne(1, initial_yaw=np.array([np.pi / 2]))   # facing east
    m.set_mode(0, Mode.LOITER)
    full_fwd = np.array([[1500, 1000, 1500, 1500.0]])   # pitch stick low = forward
    m.set_rc(0, full_fwd)
    vmax, amax = run(m, 15.0)
    assert m.vel[0, 0] > 9.5 and abs(m.vel[0, 1]) < 0.3   # forward = east at yaw 90
    assert vmax < 10.6                                     # LOIT_SPEED 12.5 but lean-limited
    m.set_rc(0, np.array([[1500, 1500, 1500, 1500.0]]))
    run(m, 12.0)
    assert np.abs(m.vel[0, :2]).max() < 0.1               # brakes and holds
    m.set_rc(0, np.array([[1510, 1490, 1550, 1510.0]]))   # all inside dead zones
    p = m.pos.copy()
    y = m.yaw.copy()
    run(m, 3.0)
    assert np.abs(m.pos - p).max() < 0.05 and abs(m.yaw[0] - y[0]) < 1e-3
    m.set_rc(0, np.array([[1500, 1500, 2000, 2000.0]]))   # climb + yaw right
    run(m, 3.0)
    assert m.vel[0, 2] > 2.0 and 0 < ((m.yaw[0] - y[0]) % (2 * np.pi)) < np.pi * 2
    assert m.yaw_rate[0] == pytest.approx(np.radians(202.5), rel=0.05)


def test_loiter_speed_param():
    m = airborne(1, params_override={"LOIT_SPEED": 500})
    m.set_mode(0, Mode.LOITER)
    m.set_rc(0, np.array([[2000, 1500, 1500, 1500.0]]))  # full right roll, yaw 0 => east
    run(m, 15.0)
    assert 4.7 < m.vel[0, 0] < 5.2


def test_gps_noise_seeded_and_wind():
    a = airborne(4, gps_noise_std_m=1.0, seed=3)
    b = airborne(4, gps_noise_std_m=1.0, seed=3)
    run(a, 5.0)
    run(b, 5.0)
    assert np.array_equal(a.measured_pos(), b.measured_pos())
    assert 0.1 < np.abs(a.measured_pos() - a.pos).mean() < 3.0
    w = airborne(1, wind_enu_mps=np.array([5.0, 0, 0]))
    run(w, 20.0)
    assert np.abs(w.pos[0, :2]).max() < 0.3          # velocity integrator holds against wind


def test_vectorised_many():
    n = 300
    m = airborne(n)
    idx = np.arange(n)
    tg = np.c_[np.zeros(n), np.linspace(0, 50, n), np.full(n, 15.0)]
    for _ in range(100):
        m.set_position_target(idx, tg)
        m.step()
    ref = airborne(1)
    for _ in range(100):
        ref.set_position_target(0, tg[-1:])
        ref.step()
    assert np.allclose(m.pos[-1], ref.pos[0])
