"""The swarm's transforms (``/tf``, ``/tf_static``) as tf2_msgs/msg/TFMessage, built in one place.

Frames follow REP-105 with a per-vehicle prefix: ``map`` (local ENU, REP-103) → ``uav{id}/base_link``
(the pose of the vehicle's ``odom``: ENU position m, ENU yaw = π/2 − compass heading), and the
static ``uav{id}/base_link`` → ``uav{id}/gps`` (identity: the vehicle model puts the GPS at the body
origin; ``fix`` messages carry ``uav{id}/gps``).

The encoders write CDR (little endian, as :mod:`followme_msgs_py.bag.cdr`): a bag records it and a
publisher sends it as it is.  The ROS wheels this workspace installs have no tf2_msgs, so its
definition and type hash ship in ``data/share/tf2_msgs`` (for bag schemas) and
:func:`tf_publishers` publishes only where tf2_msgs is installed (a full ROS install).
"""
from __future__ import annotations

import struct
from collections.abc import Sequence
from typing import Any

import numpy as np

from followme_core.headings import compass_to_quaternion

from . import topics
from .bag.cdr import ENCAPSULATION, _pad, _stamped_rows, _string

MAP_FRAME = "map"
TF_TYPE = topics.TYPES[topics.TF]
_IDENTITY = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0)


def base_link(uav_id: int) -> str:
    """``uav{id}/base_link``: the body frame of a vehicle."""
    return f"uav{int(uav_id)}/base_link"


def gps_frame(uav_id: int) -> str:
    """``uav{id}/gps``: the frame of a vehicle's NavSatFix."""
    return f"uav{int(uav_id)}/gps"


def _layout(parents: Sequence[str], children: Sequence[str]) -> tuple[bytes, np.ndarray, np.ndarray]:
    """(CDR template, byte offsets of each transform's stamp, byte offsets of its 7 doubles)."""
    buf = bytearray(struct.pack("<I", len(children)))
    stamps, doubles = [], []
    for parent, child in zip(parents, children):
        _pad(buf, 4)
        stamps.append(len(buf))
        buf.extend(b"\x00" * 8)
        _string(buf, parent)
        _string(buf, child)
        _pad(buf, 8)
        doubles.append(len(buf))
        buf.extend(struct.pack("<7d", *_IDENTITY))
    n = len(ENCAPSULATION)
    return ENCAPSULATION + bytes(buf), np.asarray(stamps, np.int64) + n, np.asarray(doubles, np.int64) + n


def encode_tf_batch(stamp_ns: np.ndarray, parents: Sequence[str], children: Sequence[str],
                    translation: np.ndarray, rotation_xyzw: np.ndarray) -> np.ndarray:
    """T TFMessages of the same K transforms: (T, size) uint8, row t = the CDR of message t.

    ``stamp_ns`` (T,) ns, every transform of a message stamped alike; ``translation`` (T, K, 3) m
    and ``rotation_xyzw`` (T, K, 4): the pose of ``children[k]`` in ``parents[k]``."""
    template, at_stamp, at_data = _layout(parents, children)
    stamp_ns = np.asarray(stamp_ns, np.int64).reshape(-1)
    t, k = stamp_ns.shape[0], len(children)
    out = np.empty((t, len(template)), np.uint8)
    out[:] = np.frombuffer(template, np.uint8)
    if k == 0:
        return out
    st = _stamped_rows(b"\x00" * 12, stamp_ns)[:, 4:12]  # (T, 8): sec, nanosec
    out[:, at_stamp[:, None] + np.arange(8)] = st[:, None, :]
    vals = np.empty((t, k, 7), "<f8")
    vals[..., :3] = np.asarray(translation, float).reshape(t, k, 3)
    vals[..., 3:] = np.asarray(rotation_xyzw, float).reshape(t, k, 4)
    out[:, at_data[:, None] + np.arange(56)] = vals.view(np.uint8).reshape(t, k, 56)
    return out


def vehicle_tf_batch(stamp_ns: np.ndarray, uav_ids: Sequence[int], position: np.ndarray,
                     heading: np.ndarray) -> np.ndarray:
    """``/tf`` messages ``map`` → ``uav{id}/base_link`` for T instants: (T, size) uint8.
    ``position`` (T, N, 3) ENU m; ``heading`` (T, N) compass rad (0 = north, clockwise)."""
    ids = list(uav_ids)
    return encode_tf_batch(stamp_ns, [MAP_FRAME] * len(ids), [base_link(i) for i in ids], position,
                           compass_to_quaternion(heading))


def vehicle_tf(stamp_ns: int, uav_ids: Sequence[int], position: np.ndarray, heading: np.ndarray) -> bytes:
    """One ``/tf`` message for every vehicle of ``uav_ids``: ``position`` (N, 3) ENU m, ``heading``
    (N,) compass rad."""
    pos = np.asarray(position, float)[None]
    return vehicle_tf_batch(np.array([stamp_ns]), uav_ids, pos, np.asarray(heading, float)[None])[0].tobytes()


def vehicle_pose_tf(stamp_ns: int, uav_id: int, position: Sequence[float], quat_xyzw: Sequence[float]) -> bytes:
    """One ``/tf`` message ``map`` → ``uav{id}/base_link`` with a full attitude: ``position`` ENU m,
    ``quat_xyzw`` the ENU/FLU orientation (as the vehicle's Odometry)."""
    return encode_tf_batch(np.array([stamp_ns]), [MAP_FRAME], [base_link(uav_id)],
                           np.asarray(position, float).reshape(1, 1, 3),
                           np.asarray(quat_xyzw, float).reshape(1, 1, 4))[0].tobytes()


def static_tf(uav_ids: Sequence[int], stamp_ns: int = 0) -> bytes:
    """The ``/tf_static`` message: ``uav{id}/base_link`` → ``uav{id}/gps`` (identity) for each id."""
    ids = list(uav_ids)
    k = len(ids)
    rot = np.zeros((1, k, 4))
    rot[..., 3] = 1.0
    return encode_tf_batch(np.array([stamp_ns]), [base_link(i) for i in ids], [gps_frame(i) for i in ids],
                           np.zeros((1, k, 3)), rot)[0].tobytes()


def tf_message_class() -> Any | None:
    """tf2_msgs' TFMessage class where tf2_msgs is installed, else None."""
    try:
        # lazy: tf2_msgs is optional (not in every ROS install)
        from tf2_msgs.msg import TFMessage  # type: ignore[import-not-found]
    except ImportError:
        return None
    return TFMessage


def tf_publishers(node: Any) -> tuple[Any, Any] | None:
    """(``/tf`` publisher, ``/tf_static`` publisher) on ``node`` with tf2's QoS, or None where
    tf2_msgs is not installed (the bag still gets the transforms through the recording path)."""
    cls = tf_message_class()
    if cls is None:
        return None
    from . import qos  # lazy: qos loads rclpy; the bag path writes transforms without it

    return node.create_publisher(cls, topics.TF, qos.TF_QOS), node.create_publisher(cls, topics.TF_STATIC,
                                                                                     qos.TF_STATIC_QOS)
