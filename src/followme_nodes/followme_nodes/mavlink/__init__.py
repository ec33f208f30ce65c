"""MAVLink bridge: one real (or SITL, or simulated) autopilot presented as the FollowMe vehicle interface.

Layers, from pure to I/O:

* :mod:`.common`, :mod:`.ardupilot`, :mod:`.px4`: the bridge logic as state machines; :mod:`.autopilots`
  chooses one (the base knows no subclass); :mod:`.params` sets and reads back parameters;
  :mod:`.stamps` puts the autopilot's sample times on the ROS clock.  Events in
  (a decoded MAVLink message + the time, a command from ROS, a clock tick), actions out
  (:class:`~.common.Send` a MAVLink message, publish odometry/fix/rc/status, write a log line).
  No sockets, no ROS: unit tests drive them with a fake link.
* :mod:`.connection`: pymavlink URL handling with loopback defaults, and a non-blocking link.
* :mod:`.bridge_node`: the thin rclpy layer (:class:`~.bridge_node.MavlinkBridge` attaches to any
  node; :class:`~.bridge_node.BridgeNode` is the per-process node; ``main`` the entry point).
"""
from .autopilots import make_core
from .common import BridgeConfig

__all__ = ["BridgeConfig", "make_core"]
