"""FollowMe protocol messages, their versioned binary codec, the ROS carrier and the QoS profiles.

Importing this package does not import rclpy; ``carrier`` and ``qos`` do.
"""
from .codec import DecodeError, EncodeError, decode, decode_frame, encode
from .messages import Coordinates, Hello, Land, Message, MsgType, Ready, TakeOff

__version__ = "0.1.0"
__all__ = ["Coordinates", "DecodeError", "EncodeError", "Hello", "Land", "Message", "MsgType", "Ready",
           "TakeOff", "decode", "decode_frame", "encode"]
