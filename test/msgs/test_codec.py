"""Codec: round trips, strict decoding, and hypothesis fuzzing."""
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from followme_msgs_py import (
    Coordinates,
    DecodeError,
    EncodeError,
    Hello,
    Land,
    Ready,
    TakeOff,
    decode,
    decode_frame,
    encode,
)
from followme_msgs_py.codec import ENVELOPE_SIZE, MAX_FRAME

f32 = st.floats(-1e5, 1e5, allow_nan=False, width=32)
vec3 = st.tuples(f32, f32, f32)
speed = st.floats(-100, 100, allow_nan=False, width=32)
heading = st.floats(0, 6.283185005187988, width=32)
u16 = st.integers(0, 0xFFFF)
common = dict(sender=u16, seq=st.integers(0, 0xFFFFFFFF), stamp=st.floats(0, 1e9, allow_nan=False))

hello = st.builds(Hello, **common, position=vec3)
ready = st.builds(Ready, **common, master=u16)
land = st.builds(Land, **common)
coords = st.builds(Coordinates, **common, position=vec3, heading=heading,
                   velocity=st.tuples(speed, speed, speed), yaw_rate=st.floats(-10, 10, width=32))


@st.composite
def takeoffs(draw):
    ids = draw(st.lists(u16, max_size=40, unique=True))
    formation = draw(st.sampled_from([0, 1, 2, 255]))
    offs = tuple(draw(st.tuples(f32, f32)) for _ in ids) if formation == 255 else ()
    return TakeOff(sender=draw(u16), seq=draw(common["seq"]), stamp=draw(common["stamp"]),
                   origin_lat_deg=draw(st.floats(-90, 90)), origin_lon_deg=draw(st.floats(-180, 180)),
                   origin_alt_m=draw(st.floats(-100, 5000, width=32)), position=draw(vec3), heading=draw(heading),
                   formation=formation, distance=draw(st.floats(0.5, 1e4, width=32)),
                   altitude=draw(st.floats(-100, 5000, width=32)), slave_ids=tuple(ids), custom_offsets=offs)


any_msg = st.one_of(hello, ready, land, coords, takeoffs())


@settings(max_examples=300, deadline=None)
@given(msg=any_msg, tag=st.one_of(st.just(b""), st.binary(min_size=1, max_size=64)))
def test_every_message_round_trips(msg, tag):
    frame = encode(msg, tag)
    back, back_tag = decode_frame(frame)
    assert back == msg and back_tag == tag
    assert type(back) is type(msg)


@settings(max_examples=2000, deadline=None)
@given(data=st.binary(max_size=200))
def test_random_bytes_raise_only_decode_error(data):
    try:
        decode(data)
    except DecodeError:
        pass


@settings(max_examples=500, deadline=None)
@given(msg=any_msg, pos=st.integers(0, 400), byte=st.integers(0, 255))
def test_mutated_frames_raise_only_decode_error(msg, pos, byte):
    frame = bytearray(encode(msg))
    frame[pos % len(frame)] = byte
    try:
        decode(bytes(frame))
    except DecodeError:
        pass


def test_coordinates_is_compact():
    assert len(encode(Coordinates(sender=0, seq=1, stamp=1.0))) <= 64
    assert ENVELOPE_SIZE == 22


GOOD = encode(Coordinates(sender=3, seq=9, stamp=2.5, position=(1, 2, 3), heading=1.0))


@pytest.mark.parametrize("frame,reason", [
    (GOOD[:10], "truncated"),
    (GOOD[:-1], "truncated"),
    (GOOD + b"\x00", "oversized"),
    (b"XX" + GOOD[2:], "magic"),
    (GOOD[:2] + b"\x02" + GOOD[3:], "version"),
    (GOOD[:3] + b"\x09" + GOOD[4:], "unknown message type"),
    (GOOD[:4] + b"\x80" + GOOD[5:], "flags"),
    (b"\x00" * (MAX_FRAME + 1), "larger"),
])
def test_strict_decoding_reasons(frame, reason):
    with pytest.raises(DecodeError, match=reason):
        decode(frame)


@pytest.mark.parametrize("field,value,reason", [
    (0, float("nan"), "finite"),          # position x
    (3, 7.0, "heading"),                  # heading outside [0, 2π)
    (4, 500.0, "velocity"),               # faster than any multicopter
    (7, float("inf"), "yaw_rate"),
])
def test_nan_and_out_of_range_fields(field, value, reason):
    vals = list(struct.unpack_from("<8f", GOOD, ENVELOPE_SIZE))
    vals[field] = value
    frame = GOOD[:ENVELOPE_SIZE] + struct.pack("<8f", *vals)
    with pytest.raises(DecodeError, match=reason):
        decode(frame)


def test_takeoff_rules():
    t = TakeOff(sender=0, seq=1, stamp=0.0, slave_ids=(1, 2), formation=1, distance=10.0)
    frame = bytearray(encode(t))
    # duplicate slave ids on the wire
    frame[-2:] = frame[-4:-2]
    with pytest.raises(DecodeError, match="unique"):
        decode(bytes(frame))
    with pytest.raises(EncodeError):
        encode(TakeOff(sender=0, seq=1, stamp=0.0, formation=7))
    with pytest.raises(EncodeError):
        encode(TakeOff(sender=0, seq=1, stamp=0.0, slave_ids=(1,), formation=255))  # no offsets
    with pytest.raises(EncodeError):
        encode(Hello(sender=70000, seq=1, stamp=0.0))
    with pytest.raises(EncodeError):
        encode("not a message")


def test_carrier_round_trip_and_bad_carrier():
    from std_msgs.msg import UInt8MultiArray

    from followme_msgs_py.carrier import CARRIER_TYPE, from_ros, to_ros

    msg = Ready(sender=4, seq=2, stamp=3.0, master=0)
    ros = to_ros(msg)
    assert isinstance(ros, UInt8MultiArray) and CARRIER_TYPE == "std_msgs/msg/UInt8MultiArray"
    assert from_ros(ros) == msg
    bad = UInt8MultiArray()
    bad.data = b"\x01\x02"
    with pytest.raises(DecodeError):
        from_ros(bad)


def test_qos_profiles_are_as_documented():
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    from followme_msgs_py import qos

    assert qos.COORDINATES_QOS.reliability == ReliabilityPolicy.BEST_EFFORT and qos.COORDINATES_QOS.depth == 1
    assert qos.SETUP_QOS.reliability == ReliabilityPolicy.BEST_EFFORT
    assert qos.ORIGIN_QOS.durability == DurabilityPolicy.TRANSIENT_LOCAL


def test_coordinates_with_acceleration_round_trip_and_stay_optional():
    from followme_core.messages import Coordinates

    plain = Coordinates(sender=0, seq=1, stamp=2.0, position=(1.0, 2.0, 3.0), heading=1.0, velocity=(1.0, 0.0, 0.0))
    with_acc = Coordinates(sender=0, seq=2, stamp=2.0, position=(1.0, 2.0, 3.0), heading=1.0,
                           velocity=(1.0, 0.0, 0.0), acceleration=(0.5, -0.25, 0.0))
    assert len(encode(plain)) == 54 and decode(encode(plain)).acceleration is None
    assert len(encode(with_acc)) == 66
    assert decode(encode(with_acc)).acceleration == (0.5, -0.25, 0.0)
    bad = Coordinates(sender=0, seq=3, stamp=2.0, acceleration=(float("nan"), 0.0, 0.0))
    with pytest.raises(EncodeError):
        encode(bad)
