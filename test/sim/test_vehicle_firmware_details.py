"""Details of ArduCopter 4.x that the vehicle model follows: GUIDED's step order and cross-track
acceleration split, the setpoint latency, and the heading a tilt change carries with it."""
from __future__ import annotations

import gzip
import pathlib

import numpy as np
import pytest

from followme_sim.vehicle import SwarmModel, load_profile
from followme_sim.vehicle.model import _limit_correction
from followme_sim.vehicle.modes import Mode
from followme_sim.vehicle.shaping import tilt_heading_change

DATA = pathlib.Path(__file__).resolve().parents[1] / "data" / "arducopter-sitl"
BACKENDS = ["numpy", "numba"]


def cruise_behind_moving_target(backend: str, latency_s: float, speed: float = 5.0) -> float:
    """A vehicle tracks a target moving east at ``speed`` m/s, sent as position + velocity once a
    second (exactly extrapolated); returns its mean along-track offset from the target's true
    position over the last 20 s (m, positive ahead)."""
    m = SwarmModel(1, backend=backend, initial_positions=np.array([[0.0, 0.0, 20.0]]),
                   initial_yaw=np.array([np.pi / 2]))
    m.setpoint_latency_s = latency_s
    m.set_mode(0, Mode.GUIDED)
    ahead = []
    for k in range(60 * 50):
        t = m.time
        if k % 50 == 0:
            m.set_position_target(0, np.array([[speed * t, 0.0, 20.0]]), np.array([[speed, 0.0, 0.0]]))
        m.step()
        if m.time > 40.0:
            ahead.append(m.pos[0, 0] - speed * m.time)
    return float(np.mean(ahead))


@pytest.mark.parametrize("backend", BACKENDS)
def test_guided_tracks_a_moving_target_without_a_step_order_lead(backend):
    # ArduCopter runs the position controller on the desired state of now, shaped against the target
    # of now; a 50 Hz model that propagated first would run 2·v·dt = 0.2 m ahead at 5 m/s
    assert abs(cruise_behind_moving_target(backend, 0.0)) < 0.02


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_setpoint_arriving_late_is_tracked_that_much_behind(backend):
    lag = -cruise_behind_moving_target(backend, 0.05)
    assert lag == pytest.approx(5.0 * 0.05, abs=0.02)


def test_the_profile_states_its_setpoint_latency():
    assert SwarmModel(1).setpoint_latency_s == pytest.approx(load_profile().airframe["setpoint_latency_s"])
    assert 0.0 < SwarmModel(1).setpoint_latency_s < 0.1


def test_cross_track_correction_keeps_its_share_when_the_along_part_dominates():
    vc = np.array([[5.0, 0.0], [5.0, 0.0], [0.0, 0.0]])
    ac = np.array([[3.0, 2.0], [1.0, 3.0], [3.0, 2.0]])
    out = _limit_correction(ac, vc, 2.5)
    share = 2.5 / np.sqrt(2.0)
    # along dominates: the cross part is kept up to a/√2, the along part gets what is left
    assert out[0] == pytest.approx([np.sqrt(2.5 ** 2 - share ** 2), share])
    # cross dominates, or no velocity input: the vector is limited in magnitude
    assert out[1] == pytest.approx(ac[1] * 2.5 / np.hypot(*ac[1]))
    assert out[2] == pytest.approx(ac[2] * 2.5 / np.hypot(*ac[2]))
    assert np.all(np.hypot(out[:, 0], out[:, 1]) <= 2.5 + 1e-12)


def test_a_roll_then_a_pitch_turns_the_heading_clockwise():
    # rolled right (φ > 0), pitching the nose up (θ rising) with no body yaw rate: ψ̇ = θ̇·tanφ/cosθ
    d = tilt_heading_change(np.array([0.0]), np.array([0.2]), np.array([0.1]), np.array([0.2]))
    assert d[0] == pytest.approx(0.1 * np.tan(0.2) / np.cos(0.05))
    assert tilt_heading_change(np.array([0.0]), np.array([0.0]), np.array([0.3]), np.array([0.0]))[0] == 0.0


def test_tilt_heading_matches_the_firmwares_own_attitude_target():
    """ArduCopter 4.7 SITL, LOITER master of a swarm flight: its DataFlash attitude target's
    heading, about its 10 s mean, is what the re-tilting carries along."""
    with gzip.open(DATA / "att_loiter_master_4.7.csv.gz", "rt") as f:
        t, roll, pitch, yaw = np.loadtxt(f, delimiter=",", skiprows=1, unpack=True)
    th, ph = np.radians(pitch), np.radians(roll)
    carried = np.concatenate([[0.0], np.cumsum(tilt_heading_change(th[:-1], ph[:-1], th[1:], ph[1:]))])
    target = np.unwrap(np.radians(yaw))
    target = target - target[0]
    k = 100  # 10 s at 10 Hz

    def dev(x):
        return (x - np.convolve(x, np.ones(k) / k, mode="same"))[k:-k]

    assert np.degrees(dev(target).std()) > 0.05  # there is something to explain
    assert np.corrcoef(dev(target), dev(carried))[0, 1] > 0.95
    assert carried[-1] == pytest.approx(target[-1], rel=0.1)  # and the drift over 150 s


@pytest.mark.parametrize("backend", BACKENDS)
def test_loiter_keeps_the_carried_heading_and_guided_takes_it_back(backend):
    m = SwarmModel(2, backend=backend, initial_positions=np.array([[0.0, 0.0, 20.0], [50.0, 0.0, 20.0]]))
    m.set_mode(0, Mode.LOITER)
    m.set_position_target(1, np.array([[50.0, 0.0, 20.0]]), yaw=np.array([0.0]))
    trim = np.array([1500.0, 1500.0, 1500.0, 1500.0])
    for stick in ([1800, 1500], [1800, 1200], [1500, 1200], [1500, 1500]):  # roll right, then forward...
        m.set_rc(0, np.array([[stick[0], stick[1], 1500.0, 1500.0]]))
        m.step(150)
    m.set_rc(0, trim[None])
    m.step(400)
    assert abs(m.yaw_rate[0]) < 1e-6  # the pilot never yawed
    h0 = (m.yaw[0] + np.pi) % (2 * np.pi) - np.pi
    assert abs(np.degrees(h0)) > 0.05  # yet the LOITER heading moved, and stays moved
    # a GUIDED vehicle tilted the same way returns to its yaw target
    for v in ([5.0, 0.0], [5.0, 5.0], [0.0, 5.0], [0.0, 0.0]):
        m.set_position_target(1, m.pos[1:2] + [[v[0] * 3, v[1] * 3, 0.0]], np.array([[v[0], v[1], 0.0]]),
                              yaw=np.array([0.0]))
        m.step(150)
    m.step(400)
    assert abs(np.degrees((m.yaw[1] + np.pi) % (2 * np.pi) - np.pi)) < 0.01



def top_speed(backend: str, course_off_heading_rad: float) -> float:
    """The steady speed (m/s) a 4.7 vehicle reaches chasing a target 2 km away, far beyond its
    WPNAV_SPEED (set to 20 m/s so the lean limit binds), while holding a heading
    ``course_off_heading_rad`` away from its course (compass rad)."""
    m = SwarmModel(1, backend=backend, initial_positions=np.array([[0.0, 0.0, 20.0]]))
    m.set_params({"WPNAV_SPEED": 2000.0})
    m.set_mode(0, Mode.GUIDED)
    m.set_position_target(0, np.array([[2000.0, 0.0, 20.0]]), yaw=np.array([np.pi / 2 - course_off_heading_rad]))
    m.step(60 * 50)
    return float(np.hypot(*m.vel[0, :2]))


@pytest.mark.parametrize("backend", BACKENDS)
def test_quadratic_drag_acts_per_body_axis(backend):
    # SITL's airframe (SIM_Frame) squares each body axis' air speed: at the 30° lean limit a
    # vehicle flying along its nose settles near 10.2 m/s, one flying diagonally across its
    # axes near 11.5 m/s (c1 v + c2 v²/√2 = g tan 30°)
    along, diagonal = top_speed(backend, 0.0), top_speed(backend, np.pi / 4)
    assert along == pytest.approx(10.26, abs=0.15)
    assert diagonal == pytest.approx(11.53, abs=0.15)


@pytest.mark.parametrize("backend", BACKENDS)
def test_guided_pulls_its_desired_position_back_to_the_leash(backend):
    # AC_P_2D limits the position error to the leash its correction limits give (WPNAV_SPEED
    # 10 m/s, WPNAV_ACCEL 2.5 m/s²: 21.25 m) and moves the target to match
    m = SwarmModel(1, backend=backend, initial_positions=np.array([[0.0, 0.0, 20.0]]))
    m.set_mode(0, Mode.GUIDED)
    m.step(50)
    m.pos[0, 0] = -60.0  # the vehicle is thrown 60 m off its desired position
    m.step(1)
    assert m.leash == pytest.approx(21.25)
    assert float(np.hypot(*(m.pd[0] - m.pos[0, :2]))) == pytest.approx(21.25, abs=0.05)
