"""Versioned, strict, little-endian binary codec for the FollowMe messages.

Frame = envelope (22 bytes) + payload [+ authentication tag].

Envelope, version 1 (all little-endian)::

    off size field
    0   2    magic        b"FM"
    2   1    version      1
    3   1    type         MsgType (1 Hello, 2 TakeOff, 3 Ready, 4 Coordinates, 5 Land,
                          6 Status, 7 Reform)
    4   1    flags        bit 0: an authentication tag follows the payload; other bits 0
    5   1    reserved     0
    6   2    sender       uint16 UAV id
    8   4    seq          uint32 per-sender sequence number (wraps)
    12  8    stamp        float64 seconds, sender's clock, >= 0
    20  2    payload_len  uint16 bytes of payload that follow

Payloads (float32 unless said; positions ENU m, headings compass rad in [0, 2π))::

    Hello        position x,y,z                                       12 bytes
    TakeOff      origin lat, lon (float64 deg), origin alt (f32 m),
                 position x,y,z, heading, formation (uint8),
                 distance (m), altitude (m), n (uint16),
                 n × slave id (uint16),
                 if formation == 255 (custom): n × offset x,y (f32)     47 + 2n [+ 8n] bytes
    Ready        master id (uint16)                                     2 bytes
    Coordinates  position x,y,z, heading, velocity x,y,z, yaw_rate     32 bytes (frame 54)
                 [+ acceleration x,y,z (m/s²), when the master sends it]  44 bytes (frame 66)
    Land         (empty)                                                0 bytes
    Status       position x,y,z, velocity x,y,z, state (uint8),
                 master id (uint16)                                     27 bytes
    Reform       revision (uint16), formation (uint8), distance (m),
                 climb_s, cross_s, elapsed_s (s), n (uint16),
                 n × slave id (uint16), n × layer (m),
                 if formation == 255 (custom): n × offset x,y (f32)     21 + 6n [+ 8n] bytes

A slave id of 0xFFFF (FREE_SLOT) in a TakeOff or Reform list marks a slot nobody holds.

Tag (only when flags bit 0): uint8 length L (1..64), then L bytes.  The codec checks its
framing; :mod:`followme_msgs_py.auth` gives it its meaning: a 20-byte tag of the sender's epoch
(boot id, uint32) and an HMAC-SHA256 over the whole frame, truncated to 16 bytes.

Decoding is strict: every failure raises :class:`DecodeError` with a reason, and nothing else.
"""
from __future__ import annotations

import math
import numbers
import struct
from typing import Any

from followme_core.messages import (
    FREE_SLOT,
    MESSAGE_CLASSES,
    Coordinates,
    Hello,
    Land,
    Message,
    MsgType,
    Ready,
    Reform,
    Status,
    TakeOff,
)

MAGIC = b"FM"
VERSION = 1
FLAG_TAG = 0x01
_ENVELOPE = struct.Struct("<2sBBBBHIdH")
ENVELOPE_SIZE = _ENVELOPE.size  # 22
MAX_SLAVES = 2000
MAX_TAG = 64
MAX_FRAME = ENVELOPE_SIZE + 47 + 14 * MAX_SLAVES + 1 + MAX_TAG  # the largest: a custom Reform

_V3 = struct.Struct("<3f")
_TAKEOFF_HEAD = struct.Struct("<ddf3ffBffH")
_READY = struct.Struct("<H")
_COORDS = struct.Struct("<3ff3ff")
_COORDS_ACC = struct.Struct("<3ff3ff3f")
_STATUS = struct.Struct("<3f3fBH")
_REFORM_HEAD = struct.Struct("<HBffffH")
FORMATION_VALUES = frozenset({0, 1, 2, 255})

# Plausibility bounds: anything outside is a corrupt or hostile frame, not a flight.
MAX_ABS_POSITION_M = 1.0e6
MAX_ABS_SPEED_MPS = 150.0
MAX_ABS_YAW_RATE = 20.0
MAX_ABS_ACCEL_MPS2 = 100.0
MAX_DISTANCE_M = 1.0e5
MAX_TRANSITION_S = 3600.0
MAX_LAYER_M = 1000.0
ALTITUDE_RANGE_M = (-1000.0, 20000.0)
_HEADING_MAX = 2.0 * math.pi + 1e-5  # float32 rounding of a value just below 2π


class DecodeError(ValueError):
    """A frame that is not a valid FollowMe message; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class EncodeError(ValueError):
    """A message whose fields cannot be put on the wire."""


def _finite(name: str, values: Any, bound: float | None = None) -> str | None:
    for v in values if isinstance(values, (tuple, list)) else (values,):
        t = type(v)
        if t is not float and t is not int and (not isinstance(v, numbers.Real) or t is bool):
            return f"{name} must be finite numbers, got {values!r}"
        if not math.isfinite(v):
            return f"{name} must be finite numbers, got {values!r}"
        if bound is not None and abs(v) > bound:
            return f"{name} {values!r} exceeds ±{bound:g}"
    return None


def validate(msg: Message) -> str | None:
    """Return None if ``msg`` can be on the wire, else the reason it cannot."""
    if not isinstance(msg.sender, numbers.Integral) or not 0 <= msg.sender <= 0xFFFF:
        return f"sender {msg.sender!r} is not a uint16"
    if not isinstance(msg.seq, numbers.Integral) or not 0 <= msg.seq <= 0xFFFFFFFF:
        return f"seq {msg.seq!r} is not a uint32"
    if (err := _finite("stamp", msg.stamp)) or msg.stamp < 0:
        return err or f"stamp {msg.stamp} is negative"
    if isinstance(msg, (Hello, TakeOff, Coordinates, Status)):
        if len(msg.position) != 3:
            return "position must have 3 components"
        if err := _finite("position", tuple(msg.position), MAX_ABS_POSITION_M):
            return err
    if isinstance(msg, (TakeOff, Coordinates)):
        if (err := _finite("heading", msg.heading)) or not 0.0 <= msg.heading < _HEADING_MAX:
            return err or f"heading {msg.heading} is outside [0, 2π)"
    if isinstance(msg, (Coordinates, Status)):
        if len(msg.velocity) != 3:
            return "velocity must have 3 components"
        if err := _finite("velocity", tuple(msg.velocity), MAX_ABS_SPEED_MPS):
            return err
    if isinstance(msg, Coordinates):
        if msg.acceleration is not None:
            if len(msg.acceleration) != 3:
                return "acceleration must have 3 components"
            if err := _finite("acceleration", tuple(msg.acceleration), MAX_ABS_ACCEL_MPS2):
                return err
        if err := _finite("yaw_rate", msg.yaw_rate, MAX_ABS_YAW_RATE):
            return err
    if isinstance(msg, TakeOff):
        if (err := _finite("origin_lat_deg", msg.origin_lat_deg)) or abs(msg.origin_lat_deg) > 90:
            return err or f"origin latitude {msg.origin_lat_deg} is outside [-90, 90]"
        if (err := _finite("origin_lon_deg", msg.origin_lon_deg)) or abs(msg.origin_lon_deg) > 180:
            return err or f"origin longitude {msg.origin_lon_deg} is outside [-180, 180]"
        for name in ("origin_alt_m", "altitude"):
            v = getattr(msg, name)
            if (err := _finite(name, v)) or not ALTITUDE_RANGE_M[0] <= v <= ALTITUDE_RANGE_M[1]:
                return err or f"{name} {v} is outside {ALTITUDE_RANGE_M}"
        if err := _formation_fields(msg):
            return err
    if isinstance(msg, Reform):
        if not isinstance(msg.revision, numbers.Integral) or not 0 <= msg.revision <= 0xFFFF:
            return f"revision {msg.revision!r} is not a uint16"
        if err := _formation_fields(msg):
            return err
        if len(msg.layers_m) != len(msg.slave_ids):
            return "a Reform needs one layer per slot"
        if err := _finite("layer", tuple(msg.layers_m), MAX_LAYER_M):
            return err
        for name in ("climb_s", "cross_s", "elapsed_s"):
            v = getattr(msg, name)
            if (err := _finite(name, v)) or not 0.0 <= v <= MAX_TRANSITION_S:
                return err or f"{name} {v} is outside [0, {MAX_TRANSITION_S:g}]"
    if isinstance(msg, (Ready, Status)) and (not isinstance(msg.master, numbers.Integral)
                                             or not 0 <= msg.master <= 0xFFFF):
        return f"master {msg.master!r} is not a uint16"
    if isinstance(msg, Status) and (not isinstance(msg.state, numbers.Integral) or not 0 <= msg.state <= 0xFF):
        return f"state {msg.state!r} is not a uint8"
    return None


def _formation_fields(msg: TakeOff | Reform) -> str | None:
    """The formation a TakeOff or Reform describes: distance, kind, slot list, custom offsets."""
    if (err := _finite("distance", msg.distance)) or not 0.0 < msg.distance <= MAX_DISTANCE_M:
        return err or f"distance {msg.distance} is outside (0, {MAX_DISTANCE_M:g}]"
    if msg.formation not in FORMATION_VALUES:
        return f"formation {msg.formation!r} is not one of {sorted(FORMATION_VALUES)}"
    ids = msg.slave_ids
    if len(ids) > MAX_SLAVES:
        return f"{len(ids)} slaves is more than {MAX_SLAVES}"
    # plain ints (every decoded frame) take the cheap exact-type test; a 999-id TakeOff is
    # validated by every follower that decodes it
    if any(not (type(i) is int or isinstance(i, numbers.Integral)) or not 0 <= i <= 0xFFFF for i in ids):
        return "slave ids must be uint16"
    held = [i for i in ids if i != FREE_SLOT]
    if len(set(held)) != len(held):
        return "slave ids must be unique"
    if msg.formation == 255:
        if len(msg.custom_offsets) != len(ids):
            return "a custom formation needs one offset per slave"
        for off in msg.custom_offsets:
            if len(off) != 2 or (err := _finite("custom offset", tuple(off), MAX_DISTANCE_M)):
                return err or "custom offsets must be (x, y) pairs"
    elif msg.custom_offsets:
        return "custom offsets are only allowed with formation 255 (custom)"
    return None


def _payload(msg: Message) -> bytes:
    if isinstance(msg, Hello):
        return _V3.pack(*msg.position)
    if isinstance(msg, Coordinates):
        if msg.acceleration is not None:
            return _COORDS_ACC.pack(*msg.position, msg.heading, *msg.velocity, msg.yaw_rate, *msg.acceleration)
        return _COORDS.pack(*msg.position, msg.heading, *msg.velocity, msg.yaw_rate)
    if isinstance(msg, Ready):
        return _READY.pack(msg.master)
    if isinstance(msg, Land):
        return b""
    if isinstance(msg, Status):
        return _STATUS.pack(*msg.position, *msg.velocity, msg.state, msg.master)
    if isinstance(msg, Reform):
        n = len(msg.slave_ids)
        out = _REFORM_HEAD.pack(msg.revision, msg.formation, msg.distance, msg.climb_s, msg.cross_s,
                                msg.elapsed_s, n)
        out += struct.pack(f"<{n}H{n}f", *msg.slave_ids, *msg.layers_m)
        if msg.formation == 255:
            out += struct.pack(f"<{2 * n}f", *(c for off in msg.custom_offsets for c in off))
        return out
    if isinstance(msg, TakeOff):
        n = len(msg.slave_ids)
        out = _TAKEOFF_HEAD.pack(msg.origin_lat_deg, msg.origin_lon_deg, msg.origin_alt_m, *msg.position,
                                 msg.heading, msg.formation, msg.distance, msg.altitude, n)
        out += struct.pack(f"<{n}H", *msg.slave_ids)
        if msg.formation == 255:
            out += struct.pack(f"<{2 * n}f", *(c for off in msg.custom_offsets for c in off))
        return out
    raise EncodeError(f"{type(msg).__name__} is not a FollowMe message")


def encode(msg: Message, tag: bytes = b"") -> bytes:
    """Serialise ``msg`` (optionally with an authentication ``tag`` of 1..64 bytes)."""
    if not isinstance(msg, Message) or type(msg) not in MESSAGE_CLASSES.values():
        raise EncodeError(f"{type(msg).__name__} is not a FollowMe message")
    if reason := validate(msg):
        raise EncodeError(reason)
    if len(tag) > MAX_TAG:
        raise EncodeError(f"tag of {len(tag)} bytes is longer than {MAX_TAG}")
    payload = _payload(msg)
    head = _ENVELOPE.pack(MAGIC, VERSION, int(msg.TYPE), FLAG_TAG if tag else 0, 0,
                          msg.sender, msg.seq, float(msg.stamp), len(payload))
    return head + payload + (bytes([len(tag)]) + bytes(tag) if tag else b"")


def _f32(x: float) -> float:
    """Round-trip a float through float32 the way the wire does (for callers comparing)."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def decode_frame(data: bytes | bytearray | memoryview) -> tuple[Message, bytes]:
    """Parse a frame into (message, tag); raise :class:`DecodeError` for anything invalid."""
    try:
        buf = bytes(data)
    except Exception:
        raise DecodeError("frame is not a byte string") from None
    if len(buf) > MAX_FRAME:
        raise DecodeError(f"frame of {len(buf)} bytes is larger than {MAX_FRAME}")
    if len(buf) < ENVELOPE_SIZE:
        raise DecodeError(f"truncated: {len(buf)} bytes is shorter than the {ENVELOPE_SIZE}-byte envelope")
    magic, version, mtype, flags, reserved, sender, seq, stamp, plen = _ENVELOPE.unpack_from(buf)
    if magic != MAGIC:
        raise DecodeError(f"wrong magic {magic!r}")
    if version != VERSION:
        raise DecodeError(f"unsupported version {version} (this codec speaks {VERSION})")
    if flags & ~FLAG_TAG or reserved:
        raise DecodeError(f"unknown flags 0x{flags:02x}/reserved 0x{reserved:02x}")
    try:
        kind = MsgType(mtype)
    except ValueError:
        raise DecodeError(f"unknown message type {mtype}") from None
    end = ENVELOPE_SIZE + plen
    if len(buf) < end:
        raise DecodeError(f"truncated: payload needs {plen} bytes, {len(buf) - ENVELOPE_SIZE} present")
    payload = buf[ENVELOPE_SIZE:end]
    tag = b""
    if flags & FLAG_TAG:
        if len(buf) < end + 1:
            raise DecodeError("truncated: tag length missing")
        tlen = buf[end]
        if not 1 <= tlen <= MAX_TAG:
            raise DecodeError(f"tag length {tlen} is outside 1..{MAX_TAG}")
        tag = buf[end + 1:end + 1 + tlen]
        if len(tag) != tlen:
            raise DecodeError("truncated: tag shorter than its length")
        end += 1 + tlen
    if len(buf) != end:
        raise DecodeError(f"oversized: {len(buf) - end} trailing bytes after the message")
    common = dict(sender=sender, seq=seq, stamp=stamp)
    msg = _decode_payload(kind, payload, common)
    if reason := validate(msg):
        raise DecodeError(reason)
    return msg, tag


def _expect(payload: bytes, size: int, kind: MsgType) -> None:
    if len(payload) != size:
        raise DecodeError(f"{kind.name} payload is {len(payload)} bytes, expected {size}")


def _decode_payload(kind: MsgType, payload: bytes, common: dict) -> Message:
    if kind is MsgType.HELLO:
        _expect(payload, _V3.size, kind)
        return Hello(**common, position=_V3.unpack(payload))
    if kind is MsgType.COORDINATES:
        if len(payload) == _COORDS_ACC.size:
            px, py, pz, h, vx, vy, vz, wr, ax, ay, az = _COORDS_ACC.unpack(payload)
            return Coordinates(**common, position=(px, py, pz), heading=h, velocity=(vx, vy, vz), yaw_rate=wr,
                               acceleration=(ax, ay, az))
        _expect(payload, _COORDS.size, kind)
        px, py, pz, h, vx, vy, vz, wr = _COORDS.unpack(payload)
        return Coordinates(**common, position=(px, py, pz), heading=h, velocity=(vx, vy, vz), yaw_rate=wr)
    if kind is MsgType.READY:
        _expect(payload, _READY.size, kind)
        return Ready(**common, master=_READY.unpack(payload)[0])
    if kind is MsgType.LAND:
        _expect(payload, 0, kind)
        return Land(**common)
    if kind is MsgType.STATUS:
        _expect(payload, _STATUS.size, kind)
        px, py, pz, vx, vy, vz, state, master = _STATUS.unpack(payload)
        return Status(**common, position=(px, py, pz), velocity=(vx, vy, vz), state=state, master=master)
    if kind is MsgType.REFORM:
        return _decode_reform(payload, common)
    # TakeOff
    if len(payload) < _TAKEOFF_HEAD.size:
        raise DecodeError(f"TAKEOFF payload is {len(payload)} bytes, shorter than {_TAKEOFF_HEAD.size}")
    lat, lon, oalt, px, py, pz, h, formation, dist, alt, n = _TAKEOFF_HEAD.unpack_from(payload)
    if n > MAX_SLAVES:
        raise DecodeError(f"TAKEOFF lists {n} slaves, more than {MAX_SLAVES}")
    size = _TAKEOFF_HEAD.size + 2 * n + (8 * n if formation == 255 else 0)
    _expect(payload, size, kind)
    ids = struct.unpack_from(f"<{n}H", payload, _TAKEOFF_HEAD.size)
    offsets: tuple = ()
    if formation == 255:
        flat = struct.unpack_from(f"<{2 * n}f", payload, _TAKEOFF_HEAD.size + 2 * n)
        offsets = tuple(zip(flat[0::2], flat[1::2]))
    return TakeOff(**common, origin_lat_deg=lat, origin_lon_deg=lon, origin_alt_m=oalt, position=(px, py, pz),
                   heading=h, formation=formation, distance=dist, altitude=alt, slave_ids=tuple(ids),
                   custom_offsets=offsets)


def _decode_reform(payload: bytes, common: dict) -> Reform:
    if len(payload) < _REFORM_HEAD.size:
        raise DecodeError(f"REFORM payload is {len(payload)} bytes, shorter than {_REFORM_HEAD.size}")
    revision, formation, dist, climb, cross, elapsed, n = _REFORM_HEAD.unpack_from(payload)
    if n > MAX_SLAVES:
        raise DecodeError(f"REFORM lists {n} slaves, more than {MAX_SLAVES}")
    _expect(payload, _REFORM_HEAD.size + 6 * n + (8 * n if formation == 255 else 0), MsgType.REFORM)
    flat = struct.unpack_from(f"<{n}H{n}f", payload, _REFORM_HEAD.size)
    offsets: tuple = ()
    if formation == 255:
        xy = struct.unpack_from(f"<{2 * n}f", payload, _REFORM_HEAD.size + 6 * n)
        offsets = tuple(zip(xy[0::2], xy[1::2]))
    return Reform(**common, revision=revision, formation=formation, distance=dist, slave_ids=tuple(flat[:n]),
                  layers_m=tuple(flat[n:]), climb_s=climb, cross_s=cross, elapsed_s=elapsed, custom_offsets=offsets)


def frame_type(data: bytes | bytearray | memoryview) -> MsgType | None:
    """The message type a frame's envelope names, without decoding it (None: no FollowMe envelope).
    For a medium that routes by type; the receiver still decodes and checks everything."""
    if len(data) < ENVELOPE_SIZE or bytes(data[:2]) != MAGIC:
        return None
    try:
        return MsgType(data[3])
    except ValueError:
        return None


def decode(data: bytes | bytearray | memoryview) -> Message:
    """Parse a frame into a message; raise :class:`DecodeError` for anything invalid."""
    return decode_frame(data)[0]
