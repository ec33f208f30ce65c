"""ROS message conversions of the vehicle interface (see :mod:`followme_msgs_py.topics`) ↔ core types.

Conventions, named explicitly at every crossing:

* positions and velocities: ENU metres / m/s in frame ``map`` on both sides (no conversion);
* headings: the core uses **compass** radians (0 = north, clockwise); ROS quaternions and
  ``twist.angular.z`` use **ENU yaw** (0 = east, counter-clockwise): ``enu_yaw = π/2 − compass``
  and ``enu_yaw_rate = −compass_rate`` (the conversions are :mod:`followme_core.headings`);
* setpoints: ``transforms[0]`` = position + ENU yaw quaternion; the all-zero quaternion
  (0, 0, 0, 0) means *no yaw target* (``Setpoint.yaw is None``); ``velocities[0].linear`` = ENU
  velocity feed-forward, no velocities = position only.

Hot paths work on serialized CDR (``raw=True`` subscriptions, ``publish(bytes)``) with the
hand-written encoders of :mod:`followme_msgs_py.bag.cdr`; the ``*_msg`` helpers build rclpy
messages for everything else.
"""
from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from geometry_msgs.msg import Transform, Twist
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import NavSatFix, NavSatStatus
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from followme_core.control import Setpoint
from followme_core.headings import (
    compass_rate_to_enu,
    compass_to_quaternion,
    enu_rate_to_compass,
    quaternion_to_compass,
)
from followme_core.protocol import Event, VehicleReady, VehicleState
from followme_msgs_py.bag.cdr import encode_odometry_batch, encode_setpoint

MAP_FRAME = "map"
NO_YAW_QUATERNION = (0.0, 0.0, 0.0, 0.0)


def child_frame(uav_id: int) -> str:
    return f"uav{int(uav_id)}/base_link"


def gps_frame(uav_id: int) -> str:
    return f"uav{int(uav_id)}/gps"


def ns_of(t: float) -> int:
    """Seconds → integer nanoseconds."""
    return int(round(float(t) * 1e9))


# --- odometry ----------------------------------------------------------------------------------
def odometry_cdr_batch(stamp_s: float, ids, pos, vel, compass_heading, compass_rate) -> list[bytes]:
    """Odometry CDR for several vehicles at one time: ``ids`` (k,), pos/vel (k, 3) ENU, headings
    (k,) compass rad, rates (k,) compass rad/s.  Child frame ``uav{id}/base_link`` is per vehicle, so
    vehicles are grouped by the length of their child frame (same layout per group)."""
    ids = np.asarray(ids, dtype=np.int64)
    pos = np.asarray(pos, float)
    vel = np.asarray(vel, float)
    quat = compass_to_quaternion(np.asarray(compass_heading, float).reshape(len(ids)))
    ang = np.zeros((len(ids), 3))
    ang[:, 2] = compass_rate_to_enu(np.asarray(compass_rate, float).reshape(len(ids)))
    out: list[bytes] = [b""] * len(ids)
    stamps = np.full(len(ids), ns_of(stamp_s), dtype=np.int64)
    digits = np.array([len(str(int(i))) for i in ids])
    for nd in np.unique(digits):
        sel = np.flatnonzero(digits == nd)
        rows = encode_odometry_batch(stamps[sel], MAP_FRAME, "uav" + "0" * int(nd) + "/base_link", pos[sel],
                                     quat[sel], vel[sel], ang[sel])
        # patch the child frame's digits (same length, so the layout is unchanged)
        off = 4 + 8 + 4 + len(MAP_FRAME) + 1
        off += (-off + 4) % 4  # alignment before the child string length (relative to the payload start)
        for r, k in zip(rows, sel):
            b = bytearray(r.tobytes())
            d = str(int(ids[k])).encode()
            start = off + 4 + 3
            b[start:start + len(d)] = d
            out[k] = bytes(b)
    return out


_ODOM_TAIL_FMT = struct.Struct("<7d")
_TWIST_AT = 43  # doubles after the pose: pose(7) + cov(36) → twist.linear at 43


@dataclass(frozen=True)
class Odom:
    """A decoded Odometry: stamp s, ENU position/velocity, compass heading and compass yaw rate."""

    stamp: float
    position: np.ndarray
    velocity: np.ndarray
    heading: float
    yaw_rate: float


def parse_odometry_cdr(data: bytes) -> Odom:
    """Decode the fields of a serialized nav_msgs/msg/Odometry (little-endian CDR) that the protocol
    uses.  Raises ValueError for anything that is not one (wrong encoding, truncated)."""
    try:
        return _parse_odometry_cdr(data)
    except struct.error as exc:
        raise ValueError(f"truncated Odometry CDR: {exc}") from None


def _parse_odometry_cdr(data: bytes) -> Odom:
    if len(data) < 16 or data[1] != 1:
        raise ValueError("not little-endian CDR Odometry")
    sec, nsec, l1 = struct.unpack_from("<iII", data, 4)
    p = 4 + 12 + l1                                   # after frame_id
    p += (-(p - 4)) % 4
    (l2,) = struct.unpack_from("<I", data, p)
    p += 4 + l2
    p += (-(p - 4)) % 8
    px, py, pz, qx, qy, qz, qw = _ODOM_TAIL_FMT.unpack_from(data, p)
    vx, vy, vz, _wx, _wy, wz = struct.unpack_from("<6d", data, p + _TWIST_AT * 8)
    return Odom(stamp=sec + nsec * 1e-9, position=np.array([px, py, pz]), velocity=np.array([vx, vy, vz]),
                heading=quaternion_to_compass(qx, qy, qz, qw), yaw_rate=enu_rate_to_compass(wz))


def odometry_msg(stamp_s: float, uav_id: int, pos, vel, compass_heading: float, compass_rate: float):
    """An rclpy nav_msgs/msg/Odometry (ENU, frame ``map``, child ``uav{id}/base_link``)."""
    m = Odometry()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns_of(stamp_s), 1_000_000_000)
    m.header.frame_id = MAP_FRAME
    m.child_frame_id = child_frame(uav_id)
    m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = (float(v) for v in pos)
    q = compass_to_quaternion(compass_heading).tolist()
    o = m.pose.pose.orientation
    o.x, o.y, o.z, o.w = q
    m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = (float(v) for v in vel)
    m.twist.twist.angular.z = compass_rate_to_enu(compass_rate)
    return m


def odom_from_msg(m) -> Odom:
    """rclpy Odometry → :class:`Odom`."""
    p, o, v = m.pose.pose.position, m.pose.pose.orientation, m.twist.twist.linear
    return Odom(stamp=m.header.stamp.sec + m.header.stamp.nanosec * 1e-9, position=np.array([p.x, p.y, p.z]),
                velocity=np.array([v.x, v.y, v.z]), heading=quaternion_to_compass(o.x, o.y, o.z, o.w),
                yaw_rate=enu_rate_to_compass(m.twist.twist.angular.z))


SAMPLE_STAMP_WINDOW_S = (1.0, 0.2)  # an odometry stamp this far (s) before / after the receive time is its sample time


def vehicle_state(now: float, odom: Odom, status: VehicleStatus | None) -> VehicleState:
    """Core VehicleState event from the latest odometry and status, at the odometry's own sample
    time (its header stamp): a master's Coordinates then carry when its position was true, not
    when its node read it.  A stamp outside :data:`SAMPLE_STAMP_WINDOW_S` of the receive time
    ``now`` (s; another clock, or none) gives way to ``now``."""
    landed = True if status is None else status.landed
    armed = False if status is None else status.armed
    early, late = SAMPLE_STAMP_WINDOW_S
    at = odom.stamp if now - early <= odom.stamp <= now + late else now
    return VehicleState(now=at, position=odom.position, velocity=odom.velocity, heading=odom.heading,
                        yaw_rate=odom.yaw_rate, landed=landed, armed=armed)


def odometry_events(data: bytes, now: float, ready_sent: bool, status: VehicleStatus | None,
                    logger: Any) -> list[Event]:
    """The protocol events of one odometry message (raw CDR): VehicleReady before the first
    VehicleState, then the VehicleState.  A malformed message is logged and gives none."""
    try:
        odom = parse_odometry_cdr(data)
    except (ValueError, IndexError) as exc:
        logger.warning(f"bad odometry: {exc}")
        return []
    events: list[Event] = [] if ready_sent else [VehicleReady(now=now)]
    events.append(vehicle_state(now, odom, status))
    return events


# --- vehicle status ------------------------------------------------------------------------------
@dataclass(frozen=True)
class VehicleStatus:
    """``vehicle_status`` JSON: mode name, armed, landed, link_ok."""

    mode: str = "STABILIZE"
    armed: bool = False
    landed: bool = True
    link_ok: bool = True

    def to_json(self) -> str:
        return json.dumps({"mode": self.mode, "armed": bool(self.armed), "landed": bool(self.landed),
                           "link_ok": bool(self.link_ok)}, separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> VehicleStatus:
        d = json.loads(text)
        return cls(mode=str(d.get("mode", "")), armed=bool(d.get("armed", False)),
                   landed=bool(d.get("landed", True)), link_ok=bool(d.get("link_ok", True)))


# --- setpoints -----------------------------------------------------------------------------------
def setpoint_cdr(stamp_s: float, sp: Setpoint) -> bytes:
    """Serialized MultiDOFJointTrajectory of a core Setpoint (see the module doc)."""
    q = NO_YAW_QUATERNION if sp.yaw is None else tuple(compass_to_quaternion(sp.yaw).tolist())
    vel = None if sp.velocity is None else tuple(float(v) for v in sp.velocity)
    return encode_setpoint(ns_of(stamp_s), MAP_FRAME, tuple(float(x) for x in sp.position), q, vel)


def setpoint_msg(stamp_s: float, sp: Setpoint):
    """rclpy trajectory_msgs/msg/MultiDOFJointTrajectory of a core Setpoint."""
    m = MultiDOFJointTrajectory()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns_of(stamp_s), 1_000_000_000)
    m.header.frame_id = MAP_FRAME
    pt = MultiDOFJointTrajectoryPoint()
    tf = Transform()
    tf.translation.x, tf.translation.y, tf.translation.z = (float(v) for v in sp.position)
    q = NO_YAW_QUATERNION if sp.yaw is None else compass_to_quaternion(sp.yaw).tolist()
    tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w = q
    pt.transforms = [tf]
    if sp.velocity is not None:
        tw = Twist()
        tw.linear.x, tw.linear.y, tw.linear.z = (float(v) for v in sp.velocity)
        pt.velocities = [tw]
    m.points = [pt]
    return m


def setpoint_from_msg(m) -> Setpoint:
    """MultiDOFJointTrajectory (first point) → core Setpoint; ValueError if it holds no transform."""
    if not m.points or not m.points[0].transforms:
        raise ValueError("setpoint without a transform")
    pt = m.points[0]
    t = pt.transforms[0]
    r = t.rotation
    vel = None
    if pt.velocities:
        v = pt.velocities[0].linear
        vel = (v.x, v.y, v.z)
    return _setpoint((t.translation.x, t.translation.y, t.translation.z), (r.x, r.y, r.z, r.w), vel)


def _setpoint(pos, quat, vel) -> Setpoint:
    pos = np.array(pos, float)
    x, y, z, w = quat
    norm = x * x + y * y + z * z + w * w
    yaw = None if norm < 1e-12 else quaternion_to_compass(x, y, z, w)
    vel = None if vel is None else np.array(vel, float)
    if not np.all(np.isfinite(pos)) or (vel is not None and not np.all(np.isfinite(vel))):
        raise ValueError("setpoint with non-finite values")
    return Setpoint(position=pos, yaw=yaw, velocity=vel)


_U32 = struct.Struct("<I")


def parse_setpoint_cdr(data: bytes) -> Setpoint:
    """Serialized MultiDOFJointTrajectory → core Setpoint, reading only the first point's first
    transform and velocity (what :func:`setpoint_from_msg` reads); ValueError as it raises it.
    Not little-endian CDR: deserialised the general way."""
    if len(data) < 8 or data[1] != 1:
        return setpoint_from_msg(deserialize_message(bytes(data), MultiDOFJointTrajectory))
    b = memoryview(data)[4:]  # CDR alignment is relative to the end of the encapsulation header
    try:
        p = 8                                            # header.stamp
        p += 4 + _U32.unpack_from(b, p)[0]               # header.frame_id
        p += -p % 4
        (nj,) = _U32.unpack_from(b, p)                   # joint_names
        p += 4
        for _ in range(nj):
            p += -p % 4
            p += 4 + _U32.unpack_from(b, p)[0]
        p += -p % 4
        (npts,) = _U32.unpack_from(b, p)
        p += 4
        if npts == 0:
            raise ValueError("setpoint without a transform")
        (nt,) = _U32.unpack_from(b, p)                   # points[0].transforms
        p += 4
        if nt == 0:
            raise ValueError("setpoint without a transform")
        p += -p % 8
        tx = _ODOM_TAIL_FMT.unpack_from(b, p)            # translation xyz + rotation xyzw
        p += 56 * nt
        (nv,) = _U32.unpack_from(b, p)                   # points[0].velocities
        p += 4
        vel = None
        if nv:
            p += -p % 8
            vel = struct.unpack_from("<3d", b, p)
    except struct.error:
        raise ValueError("truncated setpoint") from None
    return _setpoint(tx[:3], tx[3:], vel)


# --- NavSatFix -----------------------------------------------------------------------------------
def navsatfix_msg(stamp_s: float, frame_id: str, lat: float, lon: float, alt: float):
    m = NavSatFix()
    m.header.stamp.sec, m.header.stamp.nanosec = divmod(ns_of(stamp_s), 1_000_000_000)
    m.header.frame_id = frame_id
    m.status.status = NavSatStatus.STATUS_FIX
    m.status.service = NavSatStatus.SERVICE_GPS
    m.latitude, m.longitude, m.altitude = float(lat), float(lon), float(alt)
    return m
