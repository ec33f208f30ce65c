"""The ROS side of the MAVLink bridge: the FollowMe vehicle interface for one autopilot.

Two ways to run it:

* per process: ``bridge --ros-args -p connection:=tcp:127.0.0.1:5760 -p uav_id:=1 ...`` (entry
  point :func:`main`, node :class:`BridgeNode`);
* in process (the launcher): ``MavlinkBridge(node, BridgeConfig(...), "tcp:127.0.0.1:5770")`` on any
  rclpy Node (several bridges may share one node and executor; each uses absolute
  ``/uav{id}/…`` topics), and ``bridge.close()`` when done.

Topics (absolute, ``/uav{id}/``): publishes odom, fix, rc, vehicle_status; subscribes setpoint,
cmd/arm, cmd/takeoff, cmd/land, cmd/mode, and ``/followme/origin`` (latched) when no origin
parameter is given.  A setpoint's yaw is used when its quaternion is non-zero (an all-zero
quaternion means "no yaw"); its velocity when ``velocities`` is non-empty.
"""
from __future__ import annotations

import json
import math
import sys
import time
from collections.abc import Callable
from typing import Any

import rclpy
from geometry_msgs.msg import Quaternion  # noqa: F401  (import check early)
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import Joy, NavSatFix, NavSatStatus
from std_msgs.msg import Bool, Empty, Float64, String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from followme_core.headings import quaternion_to_enu_yaw
from followme_msgs_py import tf, topics
from followme_msgs_py.command_services import VehicleCommands, create_command_services
from followme_msgs_py.env import ensure_localhost_discovery
from followme_msgs_py.qos import COMMAND_QOS, ORIGIN_QOS, SETPOINT_QOS, STATE_QOS
from followme_msgs_py.ros_runtime import Param, declare_parameters, log_text

from .autopilots import make_core
from .common import DEFAULT_STREAMS, BridgeConfig, Fix, Log, Odom, Rc, Send, Status
from .connection import MavlinkLink
from .stamps import SampleStamps, TickedClock


def _status_qos():
    # reliable + transient local offers to every kind of subscriber, and late joiners get the last one
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def yaw_of_quaternion(x: float, y: float, z: float, w: float) -> float | None:
    """ENU yaw of a quaternion, or None for the all-zero "no yaw" quaternion."""
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if n < 0.5 or not math.isfinite(n):
        return None
    return float(quaternion_to_enu_yaw(x, y, z, w))


class MavlinkBridge:
    """One autopilot's bridge attached to an existing rclpy node.

    Args:
        node: any rclpy Node (its clock stamps the messages, its logger gets the log lines).
        cfg: the bridge configuration.
        link: a pymavlink URL (see :mod:`.connection`) or an open :class:`MavlinkLink`.
        poll_period_s: how often the link is read and the state machine ticked.
        clock: monotonic seconds for link supervision (default wall ``time.monotonic``; the
            autopilot runs in real time whatever ROS time does).
    """

    def __init__(self, node: Any, cfg: BridgeConfig, link: str | MavlinkLink, poll_period_s: float = 0.01,
                 clock: Callable[[], float] = time.monotonic, source_system: int = 255,
                 takeoff_altitude_m: float = 20.0) -> None:
        self.node = node
        self.cfg = cfg
        self.core = make_core(cfg)
        self.clock = clock
        self.link = link if isinstance(link, MavlinkLink) else MavlinkLink(link, source_system=source_system)
        self._own_link = not isinstance(link, MavlinkLink)
        self.last_status: dict | None = None
        self.stamps = SampleStamps()   # odometry stamped with the sample's own (autopilot) time
        self.ros_time = TickedClock()  # the ROS time between /clock ticks, read at every poll
        uid = int(cfg.uav_id)
        t = lambda name: topics.uav_topic(uid, name)  # noqa: E731
        self._Odometry, self._NavSatFix, self._Joy, self._String = Odometry, NavSatFix, Joy, String
        self.pub_odom = node.create_publisher(Odometry, t(topics.ODOM), STATE_QOS)
        self.pub_fix = node.create_publisher(NavSatFix, t(topics.FIX), STATE_QOS)
        self.pub_rc = node.create_publisher(Joy, t(topics.RC), STATE_QOS)
        self.pub_status = node.create_publisher(String, t(topics.VEHICLE_STATUS), _status_qos())
        self._subs = [
            node.create_subscription(MultiDOFJointTrajectory, t(topics.SETPOINT), self._on_setpoint, SETPOINT_QOS),
            node.create_subscription(Bool, t(topics.CMD_ARM), lambda m: self._run(self.core.arm, bool(m.data)),
                                     COMMAND_QOS),
            node.create_subscription(Float64, t(topics.CMD_TAKEOFF),
                                     lambda m: self._run(self.core.takeoff, float(m.data)), COMMAND_QOS),
            node.create_subscription(Empty, t(topics.CMD_LAND), lambda m: self._run(self.core.land), COMMAND_QOS),
            node.create_subscription(String, t(topics.CMD_MODE), lambda m: self._run(self.core.set_mode, m.data),
                                     COMMAND_QOS),
            node.create_subscription(String, t(topics.CMD_PARAMS), self._on_params, COMMAND_QOS),
        ]
        self._subs += create_command_services(node, uid, VehicleCommands(
            arm=lambda on: self._run(self.core.arm, on), land=lambda: self._run(self.core.land),
            takeoff=lambda: self._run(self.core.takeoff, float(takeoff_altitude_m)),
            mode=lambda name: self._run(self.core.set_mode, name)))  # None: sent (vehicle_status tells)
        if cfg.origin is None:
            self._subs.append(node.create_subscription(NavSatFix, topics.ORIGIN, self._on_origin, ORIGIN_QOS))

        # the link is read on the wall clock: before any /clock exists, and however fast sim time runs
        self._timer = node.create_timer(poll_period_s, self.spin_once, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._frame_id = tf.MAP_FRAME
        self._child = tf.base_link(uid)
        # /tf and /tf_static (DDS only where tf2_msgs is installed); tap(topic, log_time_ns, cdr), if
        # set, gets the same bytes (a launcher's recorder)
        self._tf_pubs = tf.tf_publishers(node)
        self._tf_static_sent = False
        self.tap: Callable[[str, int, bytes], None] | None = None

    def _on_params(self, msg: Any) -> None:
        """cmd/params: a JSON object {ArduCopter 4.x name: value} (the governor's bounds) → PARAM_SET,
        under the names the autopilot's firmware gives them (``BridgeCore.set_params``)."""
        try:
            values = {str(k): float(v) for k, v in json.loads(msg.data).items()}
        except (ValueError, TypeError, AttributeError):
            self.node.get_logger().warning(f"cmd/params is not a JSON object of numbers: {str(msg.data)[:80]!r}")
            return
        self._run(self.core.set_params, values)

    # ------------------------------------------------------------------ plumbing
    def _run(self, fn: Callable, *args: Any) -> None:
        self._execute(fn(self.clock(), *args))

    def run(self, fn: Callable, *args: Any) -> None:
        """Call a core command (``fn(now, *args)``, e.g. ``core.set_params``) and carry out its actions."""
        self._run(fn, *args)

    def spin_once(self) -> None:
        """Read the link, feed the state machine, tick it, carry out the actions."""
        now = self.clock()
        self.ros_time.observe(self.node.get_clock().now().nanoseconds, time.monotonic_ns())
        actions = []
        for msg in self.link.poll():
            actions += self.core.handle(msg, now)
        actions += self.core.tick(now)
        self._execute(actions)

    def _execute(self, actions: list) -> None:
        for a in actions:
            if isinstance(a, Send):
                self.link.send(a.msg)
            elif isinstance(a, Odom):
                self._publish_odom(a)
            elif isinstance(a, Fix):
                self._publish_fix(a)
            elif isinstance(a, Rc):
                m = self._Joy()
                m.header.stamp = self.node.get_clock().now().to_msg()
                m.axes = [float(x) for x in a.axes]
                m.buttons = [int(b) for b in a.buttons]
                self.pub_rc.publish(m)
            elif isinstance(a, Status):
                self.last_status = a.fields
                self.pub_status.publish(self._String(data=json.dumps(a.fields, sort_keys=True)))
            elif isinstance(a, Log):
                log_text(self.node.get_logger(), a.level, a.text)

    def _publish_odom(self, a: Odom) -> None:
        ros_now = self.ros_time.now_ns(self.node.get_clock().now().nanoseconds, time.monotonic_ns())
        t = self.stamps.stamp_ns(a.boot_s, ros_now)
        if t is None:   # a repeated sample, or no ROS time yet: no odometry with a made-up time
            self.core.stats["unstamped_samples"] += 1
            return
        m = self._Odometry()
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(t, 1_000_000_000)
        m.header.frame_id = self._frame_id
        m.child_frame_id = self._child
        p, v, q, w = a.pos_enu, a.vel_enu, a.quat_xyzw, a.ang_vel_flu
        m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z = p
        (m.pose.pose.orientation.x, m.pose.pose.orientation.y, m.pose.pose.orientation.z,
         m.pose.pose.orientation.w) = q
        m.twist.twist.linear.x, m.twist.twist.linear.y, m.twist.twist.linear.z = v
        m.twist.twist.angular.x, m.twist.twist.angular.y, m.twist.twist.angular.z = w
        self.pub_odom.publish(m)
        self._publish_tf(m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec, p, q)

    def _publish_tf(self, stamp_ns: int, pos: tuple, quat: tuple) -> None:
        out = [(topics.TF, tf.vehicle_pose_tf(stamp_ns, self.cfg.uav_id, pos, quat))]
        if not self._tf_static_sent:
            self._tf_static_sent = True
            out.insert(0, (topics.TF_STATIC, tf.static_tf([self.cfg.uav_id], stamp_ns)))
        for topic, data in out:
            if self._tf_pubs is not None:
                self._tf_pubs[topic == topics.TF_STATIC].publish(data)
            if self.tap is not None:
                self.tap(topic, stamp_ns, data)

    def _publish_fix(self, a: Fix) -> None:
        m = self._NavSatFix()
        m.header.stamp = self.node.get_clock().now().to_msg()
        m.header.frame_id = self._child
        m.status.status = NavSatStatus.STATUS_FIX if a.ok else NavSatStatus.STATUS_NO_FIX
        m.status.service = NavSatStatus.SERVICE_GPS
        m.latitude, m.longitude, m.altitude = a.lat_deg, a.lon_deg, a.alt_m
        m.position_covariance_type = self._NavSatFix.COVARIANCE_TYPE_UNKNOWN
        self.pub_fix.publish(m)

    def _on_setpoint(self, msg: Any) -> None:
        if not msg.points or not msg.points[0].transforms:
            self.core.stats["setpoints_invalid"] += 1
            return
        pt = msg.points[0]
        tr = pt.transforms[0]
        pos = (tr.translation.x, tr.translation.y, tr.translation.z)
        r = tr.rotation
        yaw = yaw_of_quaternion(r.x, r.y, r.z, r.w)
        vel = None
        if pt.velocities:
            lv = pt.velocities[0].linear
            vel = (lv.x, lv.y, lv.z)
        self._run(self.core.setpoint, pos, vel, yaw)

    def _on_origin(self, msg: Any) -> None:
        if all(math.isfinite(x) for x in (msg.latitude, msg.longitude, msg.altitude)):
            self._run(lambda now, *a: self.core.set_origin(*a), msg.latitude, msg.longitude, msg.altitude)

    def close(self) -> None:
        """Stop the timer, drop the subscriptions and publishers, close the link."""
        try:
            self.node.destroy_timer(self._timer)
            for s in self._subs:
                self.node.destroy_subscription(s)
            for p in (self.pub_odom, self.pub_fix, self.pub_rc, self.pub_status):
                self.node.destroy_publisher(p)
        finally:
            if self._own_link:
                self.link.close()


# ---------------------------------------------------------------------------------- parameters

PARAMETERS: tuple[Param, ...] = (
    Param("connection", "tcp:127.0.0.1:5760", "pymavlink URL: udpin:[HOST]:PORT, udpout:HOST:PORT, "
          "tcp:HOST:PORT, tcpin:[HOST]:PORT or a serial device /dev/ttyACM0:BAUD (host defaults to 127.0.0.1)"),
    Param("uav_id", 1, "FollowMe UAV id: topics under /uav{id}/"),
    Param("target_system", 0, "autopilot MAVLink system id (MAV_SYSID on ArduPilot 4.7, SYSID_THISMAV before); "
          "0 = uav_id"),
    Param("target_component", 1, "autopilot component id (1); 0 = take it from the heartbeat"),
    Param("source_system", 255, "our MAVLink system id (255: ArduPilot's default MAV_GCS_SYSID / SYSID_MYGCS)"),
    Param("autopilot", "ardupilot", "ardupilot (Copter, GUIDED) or px4 (OFFBOARD)"),
    Param("heartbeat_timeout_s", 3.0, "no autopilot HEARTBEAT for this long: link_ok false (VehicleFault)"),
    Param("heartbeat_period_s", 1.0, "period of our own companion-computer HEARTBEAT, s"),
    Param("arm_retry_s", 2.0, "arming (and the mode request) is retried this often while pre-arm checks fail, s"),
    Param("arm_timeout_s", 60.0, "give up arming after this long, s"),
    Param("command_retry_s", 1.0, "an unacknowledged command is resent after this long, s"),
    Param("command_attempts", 5, "attempts per command"),
    Param("origin", [0.0], "mission origin [lat deg, lon deg, alt m]; leave [0.0] to take it from /followme/origin"),
    Param("home_alt_m", 0.0, "the vehicle's home height above the mission origin, m"),
    Param("setpoint_rate_hz", 10.0, "PX4: OFFBOARD setpoint stream rate, Hz (> 2)"),
    Param("firmware_profile", "", "the autopilot's firmware profile (arducopter-4.7, arducopter-3.5): the names "
          "cmd/params' ArduCopter 4.x parameters go by on it; empty: 4.x names"),
    Param("poll_period_s", 0.01, "link poll period, s"),
) + tuple(Param(f"rate_hz.{name.lower()}", hz, f"{name} stream rate requested with MAV_CMD_SET_MESSAGE_INTERVAL, Hz "
                                        "(0 = leave the autopilot's own rate)")
                  for name, hz in DEFAULT_STREAMS.items())


def config_from_parameters(get: Callable[[str], Any]) -> tuple[BridgeConfig, str, float, int]:
    """(config, connection URL, poll period, source system) from a parameter getter."""
    uid = int(get("uav_id"))
    origin = [float(x) for x in get("origin")]
    rates = {name: float(get(f"rate_hz.{name.lower()}")) for name in DEFAULT_STREAMS}
    cfg = BridgeConfig(
        uav_id=uid, target_system=int(get("target_system")) or uid, target_component=int(get("target_component")),
        autopilot=str(get("autopilot")).strip().lower(),
        stream_rates_hz={k: v for k, v in rates.items() if v > 0},
        heartbeat_timeout_s=float(get("heartbeat_timeout_s")), heartbeat_period_s=float(get("heartbeat_period_s")),
        arm_retry_s=float(get("arm_retry_s")), arm_timeout_s=float(get("arm_timeout_s")),
        command_retry_s=float(get("command_retry_s")), command_attempts=int(get("command_attempts")),
        origin=tuple(origin) if len(origin) == 3 else None, home_alt_m=float(get("home_alt_m")),
        setpoint_rate_hz=float(get("setpoint_rate_hz")), firmware_profile=str(get("firmware_profile")).strip())
    return cfg, str(get("connection")), float(get("poll_period_s")), int(get("source_system"))


_NODE_CLASS: Any = None


def _node_class():
    global _NODE_CLASS
    if _NODE_CLASS is not None:
        return _NODE_CLASS

    class BridgeNode(Node):
        """Per-process bridge node: declares the parameters (see :data:`PARAMETERS`) and runs one
        :class:`MavlinkBridge`.  Takes the usual rclpy Node keyword arguments (``context``,
        ``parameter_overrides``, ``namespace`` …)."""

        def __init__(self, node_name: str = "mavlink_bridge", **kwargs: Any) -> None:
            super().__init__(node_name, **kwargs)
            values = declare_parameters(self, PARAMETERS)
            cfg, url, period, src = config_from_parameters(values.__getitem__)
            self.get_logger().info(f"bridge uav{cfg.uav_id} ({cfg.autopilot}, system {cfg.target_system}) "
                                   f"on {url}")
            self.bridge = MavlinkBridge(self, cfg, url, poll_period_s=period, source_system=src)

        def destroy_node(self) -> None:
            try:
                self.bridge.close()
            finally:
                super().destroy_node()

    _NODE_CLASS = BridgeNode
    return BridgeNode


def __getattr__(name: str) -> Any:
    if name == "BridgeNode":
        return _node_class()
    raise AttributeError(name)


def main(argv: list[str] | None = None) -> int:
    ensure_localhost_discovery()

    rclpy.init(args=argv if argv is not None else sys.argv)
    node = None
    try:
        node = _node_class()()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
