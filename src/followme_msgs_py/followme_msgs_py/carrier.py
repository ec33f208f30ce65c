"""The ROS carrier of FollowMe frames: std_msgs/msg/UInt8MultiArray, which every ROS machine has.

The frame bytes go in ``data``; ``layout`` stays empty.  ``from_ros`` raises
:class:`followme_msgs_py.codec.DecodeError` for anything that is not a valid frame.
"""
from __future__ import annotations

import struct

from rclpy.serialization import deserialize_message
from std_msgs.msg import UInt8MultiArray

from followme_core.messages import Message

from .codec import DecodeError, decode, encode

CARRIER_TYPE = "std_msgs/msg/UInt8MultiArray"
_CDR_LE = b"\x00\x01\x00\x00"


def to_ros(msg: Message, tag: bytes = b"") -> UInt8MultiArray:
    """Wrap a FollowMe message in its ROS carrier."""
    out = UInt8MultiArray()
    out.data = encode(msg, tag)
    return out


def from_ros(ros_msg: UInt8MultiArray) -> Message:
    """Unwrap and decode a carrier; DecodeError for anything but a valid frame."""
    try:
        data = bytes(ros_msg.data)
    except Exception:
        raise DecodeError("carrier has no byte payload") from None
    return decode(data)


def carrier_payload(cdr: bytes) -> bytes:
    """Frame bytes inside a serialized carrier (fast path for little-endian CDR with an empty layout)."""
    if len(cdr) >= 16 and cdr[:4] == _CDR_LE:
        ndims, _offset, n = struct.unpack_from("<III", cdr, 4)
        if ndims == 0 and 16 + n <= len(cdr):
            return bytes(cdr[16:16 + n])
    return bytes(deserialize_message(cdr, UInt8MultiArray).data)
