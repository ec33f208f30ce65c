"""Hand-written little-endian CDR (XCDR1, encapsulation ``00 01 00 00``) for the hot message types.

Byte-for-byte identical to ``rclpy.serialization.serialize_message`` (tested). Alignment is relative
to the byte after the 4-byte encapsulation header, as in Fast-CDR.

Types: nav_msgs/msg/Odometry, sensor_msgs/msg/NavSatFix, std_msgs/msg/UInt8MultiArray (empty
layout), rosgraph_msgs/msg/Clock, std_msgs/msg/Float64. Plus a vectorised Odometry batch encoder.

Units: times in integer nanoseconds, positions m, velocities m/s, angles rad, lat/lon deg.
"""
from __future__ import annotations

import struct
from collections.abc import Sequence

import numpy as np

from .errors import BagError

ENCAPSULATION = b"\x00\x01\x00\x00"
_ZERO36 = (0.0,) * 36
_ZERO9 = (0.0,) * 9


def _stamp(stamp_ns: int) -> tuple[int, int]:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    if not -(2**31) <= sec < 2**31:
        raise BagError(f"stamp {stamp_ns} ns does not fit builtin_interfaces/Time")
    return sec, nsec


def _header(stamp_ns: int, frame_id: str) -> bytearray:
    """Header bytes (after encapsulation), unpadded."""
    sec, nsec = _stamp(stamp_ns)
    fid = frame_id.encode() + b"\x00"
    return bytearray(struct.pack("<iiI", sec, nsec, len(fid)) + fid)


def _pad(buf: bytearray, align: int) -> None:
    buf.extend(b"\x00" * (-len(buf) % align))


def _string(buf: bytearray, s: str) -> None:
    _pad(buf, 4)
    b = s.encode() + b"\x00"
    buf.extend(struct.pack("<I", len(b)))
    buf.extend(b)


_ODOM_TAIL = struct.Struct("<85d")


def encode_odometry(
    stamp_ns: int,
    frame_id: str,
    child_frame_id: str,
    position: Sequence[float],
    orientation_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    linear: Sequence[float] = (0.0, 0.0, 0.0),
    angular: Sequence[float] = (0.0, 0.0, 0.0),
    pose_covariance: Sequence[float] = _ZERO36,
    twist_covariance: Sequence[float] = _ZERO36,
) -> bytes:
    """CDR of nav_msgs/msg/Odometry. position m, orientation quaternion (x,y,z,w), linear m/s, angular rad/s."""
    buf = _header(stamp_ns, frame_id)
    _string(buf, child_frame_id)
    _pad(buf, 8)
    buf.extend(_ODOM_TAIL.pack(*position, *orientation_xyzw, *pose_covariance, *linear, *angular, *twist_covariance))
    return ENCAPSULATION + bytes(buf)


def encode_navsatfix(
    stamp_ns: int,
    frame_id: str,
    latitude_deg: float,
    longitude_deg: float,
    altitude_m: float,
    status: int = 0,
    service: int = 1,
    position_covariance: Sequence[float] = _ZERO9,
    position_covariance_type: int = 0,
) -> bytes:
    """CDR of sensor_msgs/msg/NavSatFix (status/service as NavSatStatus constants, altitude m above WGS84)."""
    buf = _header(stamp_ns, frame_id)
    buf.extend(struct.pack("<b", status))
    _pad(buf, 2)
    buf.extend(struct.pack("<H", service))
    _pad(buf, 8)
    buf.extend(struct.pack("<12d", latitude_deg, longitude_deg, altitude_m, *position_covariance))
    buf.extend(struct.pack("<B", position_covariance_type))
    return ENCAPSULATION + bytes(buf)


def encode_uint8_multiarray(data: bytes) -> bytes:
    """CDR of std_msgs/msg/UInt8MultiArray with an empty layout (no dims, data_offset 0)."""
    return ENCAPSULATION + struct.pack("<III", 0, 0, len(data)) + bytes(data)


def encode_clock(clock_ns: int) -> bytes:
    """CDR of rosgraph_msgs/msg/Clock."""
    sec, nsec = _stamp(clock_ns)
    return ENCAPSULATION + struct.pack("<iI", sec, nsec)


def encode_float64(value: float) -> bytes:
    """CDR of std_msgs/msg/Float64."""
    return ENCAPSULATION + struct.pack("<d", value)


def odometry_layout(frame_id: str, child_frame_id: str) -> tuple[bytes, int, int]:
    """(prefix-after-stamp template, offset of the 85 doubles, total size) for fixed frame strings."""
    buf = bytearray(8)  # stamp placeholder
    fid = frame_id.encode() + b"\x00"
    buf.extend(struct.pack("<I", len(fid)) + fid)
    _string(buf, child_frame_id)
    _pad(buf, 8)
    return bytes(buf), 4 + len(buf), 4 + len(buf) + 85 * 8


def _stamped_rows(template: bytes, stamp_ns: np.ndarray) -> np.ndarray:
    """``template`` repeated per stamp, (N, size) uint8, with each row's header stamp (bytes 4-12)
    set; the stamp is the first field of every stamped type here."""
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64).reshape(-1)
    n = stamp_ns.shape[0]
    out = np.empty((n, len(template)), dtype=np.uint8)
    out[:] = np.frombuffer(template, dtype=np.uint8)
    sec, nsec = np.divmod(stamp_ns, 1_000_000_000)
    if n and (sec.min() < -(2**31) or sec.max() >= 2**31):
        raise BagError("stamp does not fit builtin_interfaces/Time")
    st = np.empty((n, 2), dtype="<i4")
    st[:, 0] = sec
    st[:, 1] = nsec.astype(np.uint32).view(np.int32)
    out[:, 4:12] = st.view(np.uint8).reshape(n, 8)
    return out


def encode_clock_batch(clock_ns: np.ndarray) -> np.ndarray:
    """Vectorised :func:`encode_clock`: (N, 12) uint8, row i = the CDR of message i."""
    return _stamped_rows(encode_clock(0), clock_ns)


def encode_navsatfix_batch(stamp_ns: np.ndarray, frame_id: str, latitude_deg: np.ndarray,
                           longitude_deg: np.ndarray, altitude_m: np.ndarray) -> np.ndarray:
    """Vectorised :func:`encode_navsatfix` (default status, service and zero covariance):
    (N, size) uint8; lat/lon deg, altitude m above WGS84, each (N,)."""
    return encode_navsatfix_group(stamp_ns, [frame_id], np.asarray(latitude_deg, float)[None],
                                  np.asarray(longitude_deg, float)[None], np.asarray(altitude_m, float)[None])[0]


def encode_odometry_batch(
    stamp_ns: np.ndarray,
    frame_id: str,
    child_frame_id: str,
    position: np.ndarray,
    orientation_xyzw: np.ndarray | None = None,
    linear: np.ndarray | None = None,
    angular: np.ndarray | None = None,
) -> np.ndarray:
    """Vectorised Odometry CDR: returns a (N, size) uint8 array, row i = the CDR of message i.

    stamp_ns (N,) int ns; position (N,3) m; orientation_xyzw (N,4) (default identity); linear (N,3) m/s;
    angular (N,3) rad/s. Covariances are zero.
    """
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    n = stamp_ns.shape[0]
    prefix, doff, size = odometry_layout(frame_id, child_frame_id)
    out = np.zeros((n, size), dtype=np.uint8)
    out[:, :4] = np.frombuffer(ENCAPSULATION, dtype=np.uint8)
    out[:, 4:doff] = np.frombuffer(prefix, dtype=np.uint8)
    sec, nsec = np.divmod(stamp_ns, 1_000_000_000)
    st = np.empty((n, 2), dtype="<i4")
    st[:, 0] = sec
    st[:, 1] = nsec.astype(np.uint32).view(np.int32)
    out[:, 4:12] = st.view(np.uint8).reshape(n, 8)
    d = np.zeros((n, 85), dtype="<f8")
    d[:, 0:3] = position
    if orientation_xyzw is None:
        d[:, 6] = 1.0
    else:
        d[:, 3:7] = orientation_xyzw
    if linear is not None:
        d[:, 43:46] = linear
    if angular is not None:
        d[:, 46:49] = angular
    out[:, doff:] = d.view(np.uint8).reshape(n, 85 * 8)
    return out


def same_length_groups(names: Sequence[str]) -> list[list[int]]:
    """Indices of ``names`` grouped by encoded length, first-seen order: strings of one length
    give one CDR layout, so each group encodes in one vectorised call."""
    groups: dict[int, list[int]] = {}
    for i, name in enumerate(names):
        groups.setdefault(len(name.encode()), []).append(i)
    return list(groups.values())


def odometry_size(frame_id: str, child_frame_id: str) -> int:
    """Bytes of one Odometry CDR with these frame ids."""
    return odometry_layout(frame_id, child_frame_id)[2]


def encode_odometry_group(stamp_ns: np.ndarray, frame_id: str, child_frame_ids: Sequence[str], position: np.ndarray,
                          orientation_xyzw: np.ndarray | None = None, linear: np.ndarray | None = None,
                          angular: np.ndarray | None = None, out: np.ndarray | None = None) -> np.ndarray:
    """:func:`encode_odometry_batch` for V vehicles at once: (V, N, size) uint8.  The child frame
    ids must all have the same length (same layout); arrays are (V, N, 3) / (V, N, 4).  ``out``:
    a (V, N, size) uint8 array or view to encode into (e.g. the message slots of a chunk block,
    saving a copy of the whole batch)."""
    stamp_ns = np.asarray(stamp_ns, dtype=np.int64)
    n, v = stamp_ns.shape[0], len(child_frame_ids)
    layouts = [odometry_layout(frame_id, c) for c in child_frame_ids]
    _, doff, size = layouts[0]
    if any(lay[1:] != (doff, size) for lay in layouts):
        raise BagError("encode_odometry_group needs child frame ids of one length")
    if out is None:
        out = np.empty((v, n, size), dtype=np.uint8)
    elif out.shape != (v, n, size) or out.dtype != np.uint8:
        raise BagError(f"out must be ({v}, {n}, {size}) uint8, got {out.shape} {out.dtype}")
    out[:, :, :4] = np.frombuffer(ENCAPSULATION, dtype=np.uint8)
    prefixes = np.frombuffer(b"".join(lay[0] for lay in layouts), dtype=np.uint8).reshape(v, doff - 4)
    out[:, :, 4:doff] = prefixes[:, None, :]
    out[:, :, 4:12] = _stamped_rows(b"\x00" * 12, stamp_ns)[None, :, 4:12]
    d = np.zeros((v, n, 85), dtype="<f8")
    d[..., 0:3] = position
    if orientation_xyzw is None:
        d[..., 6] = 1.0
    else:
        d[..., 3:7] = orientation_xyzw
    if linear is not None:
        d[..., 43:46] = linear
    if angular is not None:
        d[..., 46:49] = angular
    out[:, :, doff:] = d.view(np.uint8).reshape(v, n, 85 * 8)
    return out


def encode_navsatfix_group(stamp_ns: np.ndarray, frame_ids: Sequence[str], latitude_deg: np.ndarray,
                           longitude_deg: np.ndarray, altitude_m: np.ndarray) -> np.ndarray:
    """:func:`encode_navsatfix_batch` for V vehicles at once: (V, N, size) uint8; frame ids of
    one length; lat/lon/alt (V, N)."""
    templates = [encode_navsatfix(0, f, 0.0, 0.0, 0.0) for f in frame_ids]
    size = len(templates[0])
    if any(len(x) != size for x in templates):
        raise BagError("encode_navsatfix_group needs frame ids of one length")
    v, n = len(frame_ids), int(np.asarray(stamp_ns).shape[0])
    out = np.empty((v, n, size), dtype=np.uint8)
    out[:] = np.frombuffer(b"".join(templates), dtype=np.uint8).reshape(v, 1, size)
    out[:, :, 4:12] = _stamped_rows(b"\x00" * 12, stamp_ns)[None, :, 4:12]
    d = np.empty((v, n, 3), dtype="<f8")
    d[..., 0], d[..., 1], d[..., 2] = latitude_deg, longitude_deg, altitude_m
    at = size - 1 - 12 * 8
    out[:, :, at:at + 24] = d.view(np.uint8).reshape(v, n, 24)
    return out


def encode_string(text: str) -> bytes:
    """CDR of std_msgs/msg/String."""
    b = text.encode() + b"\x00"
    return ENCAPSULATION + struct.pack("<I", len(b)) + b


def decode_string(data: bytes | bytearray | memoryview, errors: str = "replace") -> str | None:
    """Text of a std_msgs/msg/String CDR (little endian; its NUL dropped); None if ``data`` is
    not one (shorter than its header, or not little-endian CDR).  ``errors`` as for
    ``bytes.decode``."""
    if len(data) < 8 or data[1] != 1:
        return None
    (n,) = struct.unpack_from("<I", data, 4)
    return bytes(data[8:8 + n]).rstrip(b"\x00").decode("utf-8", errors=errors)


def encode_setpoint(stamp_ns: int, frame_id: str, position: Sequence[float],
                    orientation_xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
                    velocity: Sequence[float] | None = None) -> bytes:
    """CDR of trajectory_msgs/msg/MultiDOFJointTrajectory holding one point: one transform
    (ENU position m, ENU orientation) and, if given, one twist (ENU velocity m/s); no joint
    names, no accelerations, time_from_start 0.  This is the vehicle-interface setpoint."""
    buf = _header(stamp_ns, frame_id)
    _pad(buf, 4)
    buf.extend(struct.pack("<II", 0, 1))          # joint_names: 0, points: 1
    buf.extend(struct.pack("<I", 1))              # transforms: 1
    _pad(buf, 8)
    buf.extend(struct.pack("<7d", *position, *orientation_xyzw))
    if velocity is None:
        buf.extend(struct.pack("<I", 0))
    else:
        buf.extend(struct.pack("<I", 1))
        _pad(buf, 8)
        buf.extend(struct.pack("<6d", *velocity, 0.0, 0.0, 0.0))
    buf.extend(struct.pack("<I", 0))              # accelerations: 0
    buf.extend(struct.pack("<iI", 0, 0))          # time_from_start
    return ENCAPSULATION + bytes(buf)


def _field_offset(template: bytes, sentinel: tuple[float, ...]) -> int:
    """Byte offset of the packed doubles ``sentinel`` in ``template`` (exactly one match)."""
    key = struct.pack(f"<{len(sentinel)}d", *sentinel)
    at = template.find(key)
    if at < 0 or template.find(key, at + 1) >= 0:  # pragma: no cover - sentinels are unique
        raise BagError("cannot locate a field in the CDR template")
    return at


def encode_setpoint_batch(stamp_ns: int, frame_id: str, position: np.ndarray, orientation_xyzw: np.ndarray,
                          velocity: np.ndarray | None = None) -> np.ndarray:
    """Vectorised :func:`encode_setpoint` for k setpoints of one instant: (k, size) uint8.
    ``position`` (k, 3) m, ``orientation_xyzw`` (k, 4), ``velocity`` (k, 3) m/s or None."""
    pos = np.asarray(position, dtype=np.float64).reshape(-1, 3)
    k = pos.shape[0]
    p_s, v_s = (1.25e301, 2.25e301, 3.25e301, 4.25e301, 5.25e301, 6.25e301, 7.25e301), (8.25e301, 9.25e301, 1.75e302)
    template = encode_setpoint(stamp_ns, frame_id, p_s[:3], p_s[3:], None if velocity is None else v_s)
    out = np.empty((k, len(template)), dtype=np.uint8)
    out[:] = np.frombuffer(template, dtype=np.uint8)
    at = _field_offset(template, p_s)
    d = np.empty((k, 7), dtype="<f8")
    d[:, :3] = pos
    d[:, 3:] = np.asarray(orientation_xyzw, dtype=np.float64).reshape(k, 4)
    out[:, at:at + 56] = d.view(np.uint8).reshape(k, 56)
    if velocity is not None:
        at = _field_offset(template, v_s)
        out[:, at:at + 24] = np.ascontiguousarray(velocity, dtype="<f8").reshape(k, 3).view(np.uint8).reshape(k, 24)
    return out

