"""Hand-written CDR encoders must match rclpy's serializer byte for byte."""
from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from rclpy.serialization import deserialize_message, serialize_message

from followme_core.headings import compass_to_quaternion
from followme_msgs_py.bag import cdr

frames = st.text(alphabet="abcdefghijklmnopqrstuvwxyz_/0123456789", max_size=21)
finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
stamps = st.integers(min_value=0, max_value=2**31 * 1_000_000_000 - 1)


def _al(x, a):
    return (x + a - 1) // a * a


def same_except_padding(mine: bytes, ref: bytes, pads: list[tuple[int, int]]) -> bool:
    """Byte-for-byte equality outside the alignment padding (Fast-CDR leaves padding uninitialised,
    e.g. `0002` / `ffffff` garbage for an empty frame_id; ours is zero)."""
    if len(mine) != len(ref):
        return False
    a, b = bytearray(mine), bytearray(ref)
    for lo, hi in pads:
        assert all(x == 0 for x in a[lo:hi]), "our padding must be zero"
        a[lo:hi] = b[lo:hi]
    return bytes(a) == bytes(b)


def odom_pads(frame: str, child: str) -> list[tuple[int, int]]:
    l1 = len(frame.encode()) + 1
    e1 = 12 + l1
    a = _al(e1, 4)
    e2 = a + 4 + len(child.encode()) + 1
    return [(4 + e1, 4 + a), (4 + e2, 4 + _al(e2, 8))]


def navsat_pads(frame: str) -> list[tuple[int, int]]:
    h = 12 + len(frame.encode()) + 1
    s = _al(h + 1, 2)
    return [(4 + h + 1, 4 + s), (4 + s + 2, 4 + _al(s + 2, 8))]


def _stamp(msg, ns):
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(ns, 1_000_000_000)


@settings(max_examples=60, deadline=None)
@given(stamps, frames, frames, st.lists(finite, min_size=13, max_size=13), st.lists(finite, min_size=72, max_size=72))
def test_odometry_matches_rclpy(ns, frame, child, v, cov):
    from nav_msgs.msg import Odometry

    m = Odometry()
    _stamp(m, ns)
    m.header.frame_id, m.child_frame_id = frame, child
    p, o, tw = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist
    p.x, p.y, p.z, o.x, o.y, o.z, o.w = v[:7]
    tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z = v[7:]
    m.pose.covariance = np.array(cov[:36])
    m.twist.covariance = np.array(cov[36:])
    mine = cdr.encode_odometry(ns, frame, child, v[:3], v[3:7], v[7:10], v[10:13], cov[:36], cov[36:])
    ref = serialize_message(m)
    assert same_except_padding(mine, ref, odom_pads(frame, child))
    assert deserialize_message(mine, Odometry) == m


@settings(max_examples=40, deadline=None)
@given(stamps, frames, finite, finite, finite, st.integers(-1, 2), st.integers(0, 15),
       st.lists(finite, min_size=9, max_size=9), st.integers(0, 3))
def test_navsatfix_matches_rclpy(ns, frame, lat, lon, alt, status, service, cov, ctype):
    from sensor_msgs.msg import NavSatFix

    m = NavSatFix()
    _stamp(m, ns)
    m.header.frame_id = frame
    m.status.status, m.status.service = status, service
    m.latitude, m.longitude, m.altitude = lat, lon, alt
    m.position_covariance = np.array(cov)
    m.position_covariance_type = ctype
    mine = cdr.encode_navsatfix(ns, frame, lat, lon, alt, status, service, cov, ctype)
    assert same_except_padding(mine, serialize_message(m), navsat_pads(frame))
    assert deserialize_message(mine, NavSatFix) == m


@settings(max_examples=30, deadline=None)
@given(st.binary(max_size=300))
def test_uint8_multiarray_matches_rclpy(data):
    from std_msgs.msg import UInt8MultiArray

    m = UInt8MultiArray()
    m.data = data
    assert cdr.encode_uint8_multiarray(data) == serialize_message(m)


@settings(max_examples=30, deadline=None)
@given(stamps, finite)
def test_clock_and_float64_match_rclpy(ns, x):
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64

    c = Clock()
    c.clock.sec, c.clock.nanosec = divmod(ns, 1_000_000_000)
    assert cdr.encode_clock(ns) == serialize_message(c)
    assert cdr.encode_float64(x) == serialize_message(Float64(data=x))


@settings(max_examples=20, deadline=None)
@given(frames, frames, st.integers(1, 6))
def test_batch_equals_single(frame, child, n):
    rng = np.random.default_rng(n)
    t = rng.integers(0, 2**40, size=n)
    pos, vel, ang = rng.normal(size=(n, 3)), rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
    q = compass_to_quaternion(rng.uniform(0, 6.3, size=n))
    rows = cdr.encode_odometry_batch(t, frame, child, pos, q, vel, ang)
    for i in range(n):
        assert rows[i].tobytes() == cdr.encode_odometry(int(t[i]), frame, child, pos[i], q[i], vel[i], ang[i])


def test_padding_helper_detects_real_differences():
    from nav_msgs.msg import Odometry

    m = Odometry()
    m.header.frame_id = "map"
    ref = serialize_message(m)
    mine = cdr.encode_odometry(0, "map", "", (0.0, 0.0, 1e-300))
    assert not same_except_padding(mine, ref, odom_pads("map", ""))


def test_heading_quaternion_convention():
    # compass 0 (north) = ENU yaw +90 deg about z
    q = compass_to_quaternion(np.array([0.0, np.pi / 2]))
    np.testing.assert_allclose(q[0], [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    np.testing.assert_allclose(q[1], [0, 0, 0, 1], atol=1e-15)


def test_string_cdr_round_trips_and_anything_else_is_none():
    from followme_msgs_py.bag.cdr import decode_string, encode_string

    assert decode_string(encode_string('{"a": "é"}')) == '{"a": "é"}'
    assert decode_string(memoryview(encode_string(""))) == ""
    assert decode_string(b"\x00\x01\x00") is None                              # shorter than the header
    assert decode_string(b"\x00\x00\x00\x00\x00\x00\x00\x02a\x00") is None      # big-endian CDR
