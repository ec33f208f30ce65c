"""FollowMe protocol messages, their versioned binary codec, the ROS carrier and the QoS profiles.

Importing this package does not import rclpy; ``carrier`` and ``qos`` do.
"""
from followme_core.messages import Coordinates, Hello, Land, Message, MsgType, Ready, TakeOff

from .codec import DecodeError, EncodeError, decode, decode_frame, encode

__version__ = "0.1.0"
__all__ = ["Coordinates", "DecodeError", "EncodeError", "Hello", "Land", "Message", "MsgType", "Ready",
           "TakeOff", "decode", "decode_frame", "encode"]
