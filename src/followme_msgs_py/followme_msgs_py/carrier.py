"""The ROS carrier of FollowMe frames: std_msgs/msg/UInt8MultiArray, which every ROS machine has.

The frame bytes go in ``data``; ``layout`` stays empty.  ``from_ros`` raises
:class:`followme_msgs_py.codec.DecodeError` for anything that is not a valid frame.
"""
from __future__ import annotations

from std_msgs.msg import UInt8MultiArray

from .codec import DecodeError, decode, encode
from .messages import Message

CARRIER_TYPE = "std_msgs/msg/UInt8MultiArray"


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
