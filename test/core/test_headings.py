"""The one module of frame conversions: compass ↔ ENU yaw ↔ quaternion, NED ↔ ENU, MAVLink attitude."""
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from followme_core.headings import (
    compass_rate_to_enu,
    compass_to_enu_yaw,
    compass_to_quaternion,
    enu_rate_to_compass,
    enu_to_ned,
    enu_yaw_to_compass,
    ned_euler_to_enu_quaternion,
    ned_to_enu,
    quaternion_to_compass,
    quaternion_to_enu_yaw,
    yaw_quaternion,
)

angles = st.floats(-20.0, 20.0, allow_nan=False)


@given(angles)
def test_compass_quaternion_round_trip(h):
    q = compass_to_quaternion(h)
    assert q.shape == (4,) and abs(np.linalg.norm(q) - 1.0) < 1e-12 and q[0] == q[1] == 0.0
    assert math.isclose(math.remainder(quaternion_to_compass(*q) - h, 2 * math.pi), 0.0, abs_tol=1e-9)
    assert math.isclose(math.remainder(quaternion_to_enu_yaw(*q) - compass_to_enu_yaw(h), 2 * math.pi), 0.0,
                        abs_tol=1e-9)


def test_named_directions_and_vectorised_shapes():
    assert quaternion_to_enu_yaw(*yaw_quaternion(0.3)) == pytest.approx(0.3)
    assert enu_yaw_to_compass(0.0) == pytest.approx(math.pi / 2)        # ENU east = compass 90°
    assert compass_to_enu_yaw(0.0) == pytest.approx(math.pi / 2)        # compass north = ENU 90°
    h = np.array([0.0, math.pi / 2, math.pi])
    q = compass_to_quaternion(h)
    assert q.shape == (3, 4)
    assert np.allclose(quaternion_to_compass(q[:, 0], q[:, 1], q[:, 2], q[:, 3]), h)
    assert compass_rate_to_enu(0.2) == -0.2 and enu_rate_to_compass(-0.2) == 0.2


@given(st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3))
def test_ned_enu_swap_is_its_own_inverse(v):
    enu = ned_to_enu(v)
    assert np.allclose(enu, [v[1], v[0], -v[2]])
    assert np.allclose(enu_to_ned(enu), v)
    assert ned_to_enu(np.array([v, v])).shape == (2, 3)


def test_mavlink_attitude_to_enu_quaternion():
    # level, nose north (MAVLink yaw 0): ENU yaw π/2, no roll or pitch
    q = ned_euler_to_enu_quaternion(0.0, 0.0, 0.0)
    assert quaternion_to_compass(*q) == pytest.approx(0.0, abs=1e-12)
    assert np.allclose(q, compass_to_quaternion(0.0))
    # nose up (FRD pitch +) is FLU pitch −: the body x axis gets a positive z component
    x, y, z, w = ned_euler_to_enu_quaternion(0.0, 0.3, math.pi / 2)
    fwd_z = 2 * (x * z - w * y)
    assert fwd_z == pytest.approx(math.sin(0.3))
    # right wing down (FRD roll +) is FLU roll +: the body y (left) axis points up
    x, y, z, w = ned_euler_to_enu_quaternion(0.2, 0.0, 0.0)
    left_z = 2 * (y * z + w * x)
    assert left_z == pytest.approx(math.sin(0.2))
