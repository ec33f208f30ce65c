"""The sim node (``followme_sim sim``): one :class:`followme_sim.world.World` behind the vehicle
interface of every UAV, the radio medium between them, and the ``/clock``.

Time: the world steps ``mission.dt_s`` at a time; every ``clock_period_s`` of sim time (a *tick*,
a whole number of steps) the node publishes ``/clock``, and when due the vehicles' ``odom``
(``odom_rate_hz``, default the mission's record rate), ``fix`` (``fix_rate_hz``) and ``vehicle_status``
(on change, and every ``status_period_s``).  ``rtf`` paces ticks against the wall clock (0: as fast as
possible: a zero-period wall timer, so every message already queued is handled between ticks).
The sim node is the clock source and itself runs on wall time.

Per vehicle ``/uav{i}`` (i = 0 master, 1..N−1 slaves):

* pub ``odom`` (ENU, frame ``map``, child ``uav{i}/base_link``, ENU yaw = π/2 − compass) and the
  same pose of every vehicle in one ``/tf`` message (``/tf_static``: ``uav{i}/base_link`` → ``uav{i}/gps``,
  once; :mod:`followme_msgs_py.tf`),
  ``fix`` (WGS84 via MissionFrame), ``vehicle_status`` (JSON mode/armed/landed/link_ok),
  ``protocol_rx`` (what the radio delivered to i);
* services ``arm``, ``takeoff``, ``land``, ``mode/<name>`` (std_srvs; followme_msgs_py.command_services),
  up to ``COMMAND_SERVICES_UP_TO`` vehicles;
* sub ``setpoint``, ``cmd/arm``, ``cmd/takeoff``, ``cmd/land``, ``cmd/mode`` and ``protocol_tx``:
  every frame i transmits goes through ``World.transmit`` (loss and delay of the channel model for
  the current positions; the master (0) broadcasts, a slave's uplink is addressed to the master) and
  comes out on the receivers' ``protocol_rx`` when due (checked after
  every step; with the vehicles elsewhere on a paced clock, also between ticks, at the wall time
  since the last one: :meth:`SimNode.medium_time`).  Malformed frames are carried like any other:
  receivers count and drop them.

Pilot: the master's pilot starts when ``/uav0/fm_state`` reaches ``taking_off``.  At sim time
``mission.duration_s`` (counted from the mission start; default: when the whole trace has been flown,
:meth:`Mission.pilot_end_s`) the sim switches the master's vehicle to LAND — the pilot lands — and its
``vehicle_status`` mode LAND is what tells the master node to send Land (``land_on_vehicle_land``).
Also latched ``/followme/origin`` (NavSatFix of the mission origin).

Start-up: ticks begin once ``/clock`` has ``wait_subscribers`` subscribers and every
``/uav{i}/protocol_tx`` has a publisher (but the mission's late slaves'; or after
``wait_timeout_s`` wall seconds).

Parameters: :data:`PARAMETERS`, turned into a :class:`SimConfig`.

MAVLink (``mavlink`` parameter, ``followme_sim sim --mavlink``): every vehicle is served as an
ArduCopter-like MAVLink 2 endpoint (:class:`followme_sim.mavlink_endpoint.MavlinkEndpoints`, TCP
``127.0.0.1:mavlink_base_port + mavlink_port_step * i``, system id ``mavlink_sysid_base + i``),
polled after every world step, and the sim publishes no vehicle interface (odom, fix,
vehicle_status, setpoint, cmd/*): the MAVLink bridges do.  It stays the radio medium and the
``/clock``, and (``pilot``, default on) replays the pilot into the master's RC.  (An armed vehicle
in LOITER on the ground lifts off when its throttle passes mid-stick: the vehicle model does it.)
``vehicle_interface:=false`` without ``mavlink``: the vehicles are elsewhere (SITL):
only the radio medium and ``/clock``, with the radio's positions taken from ``/uav{i}/odom``.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.clock import Clock as RclpyClock
from rclpy.clock import ClockType
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import NavSatFix
from std_msgs.msg import Bool, Empty, Float64, String, UInt8MultiArray
from trajectory_msgs.msg import MultiDOFJointTrajectory

from followme_core.messages import MsgType
from followme_msgs_py import qos, tf, topics
from followme_msgs_py.bag.cdr import encode_clock, encode_navsatfix, encode_string, encode_uint8_multiarray
from followme_msgs_py.carrier import carrier_payload
from followme_msgs_py.codec import frame_type
from followme_msgs_py.command_services import VehicleCommands, create_command_services
from followme_msgs_py.ros_runtime import Param, declare_parameters, node_main, overrides
from followme_msgs_py.vehicle_io import odometry_cdr_batch, parse_odometry_cdr, parse_setpoint_cdr

from .mavlink_endpoint import MavlinkEndpoints
from .mission import Mission
from .vehicle import Mode
from .world import World

MODE_NAMES = {int(m): m.name for m in Mode}
# command services (arm, takeoff, land, mode/*) per vehicle up to this swarm size: 8 services are 16
# DDS endpoints a vehicle, and bring-up grows with the endpoints already in the graph
COMMAND_SERVICES_UP_TO = 50


@dataclass(frozen=True)
class SimConfig:
    """The sim node's settings: the flight (``mission``), the pacing (``rtf``: real-time factor of
    ``/clock``, 0 as fast as possible; ``clock_period_s`` of sim time per tick), the publication
    rates (``odom_rate_hz`` 0: the mission's record rate; ``fix_rate_hz``; ``status_period_s``), the
    start (``wait_subscribers`` on /clock, ``wait_timeout_s`` wall s), ``max_time_s`` (0: never
    stop), and which vehicle interface it serves (``vehicle_interface``, ``mavlink`` endpoints)."""

    mission: Mission = field(default_factory=Mission)
    rtf: float = 0.0
    clock_period_s: float = 0.1
    odom_rate_hz: float = 0.0
    fix_rate_hz: float = 1.0
    status_period_s: float = 1.0
    wait_subscribers: int = 0
    wait_timeout_s: float = 60.0
    max_time_s: float = 0.0
    mavlink: bool = False
    mavlink_base_port: int = 5760
    mavlink_port_step: int = 10
    mavlink_transport: str = "tcp"
    mavlink_host: str = "127.0.0.1"
    mavlink_sysid_base: int = 1
    vehicle_interface: bool = True
    pilot: bool = True

    def __post_init__(self) -> None:
        for name in ("rtf", "odom_rate_hz", "fix_rate_hz", "max_time_s", "wait_timeout_s"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"sim: {name} must be ≥ 0, got {getattr(self, name)}")
        for name in ("clock_period_s", "status_period_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"sim: {name} must be > 0, got {getattr(self, name)}")
        if self.mavlink_transport not in ("tcp", "udp"):
            raise ValueError(f"sim: mavlink_transport must be tcp or udp, got {self.mavlink_transport!r}")


_D = SimConfig()
PARAMETERS: tuple[Param, ...] = (
    Param("mission", "", "the flight as Mission JSON (followme_sim.mission.Mission.to_json)"),
    Param("rtf", _D.rtf, "real-time factor of /clock; 0 = as fast as possible"),
    Param("clock_period_s", _D.clock_period_s, "sim time between /clock messages (a tick, rounded to whole steps), s"),
    Param("odom_rate_hz", _D.odom_rate_hz, "odometry rate, Hz of sim time (0: the mission's record rate)"),
    Param("fix_rate_hz", _D.fix_rate_hz, "NavSatFix rate, Hz of sim time"),
    Param("status_period_s", _D.status_period_s, "vehicle_status is republished this often, s"),
    Param("wait_subscribers", _D.wait_subscribers, "start once /clock has this many subscribers"),
    Param("wait_timeout_s", _D.wait_timeout_s,
          "start anyway after waiting this many wall seconds (from the first spin; 0: at once)"),
    Param("max_time_s", _D.max_time_s, "stop stepping at this sim time, s (0: never)"),
    Param("mavlink", _D.mavlink, "serve every vehicle as a MAVLink 2 endpoint (ArduCopter-like) instead of the ROS "
          "vehicle interface; bridges publish that"),
    Param("mavlink_base_port", _D.mavlink_base_port, "MAVLink: vehicle i listens on base + step * i (0: free ports)"),
    Param("mavlink_port_step", _D.mavlink_port_step, "MAVLink: port step between vehicles"),
    Param("mavlink_transport", _D.mavlink_transport, "MAVLink: tcp (a server per vehicle) or udp"),
    Param("mavlink_host", _D.mavlink_host, "MAVLink: address the endpoints bind to"),
    Param("mavlink_sysid_base", _D.mavlink_sysid_base, "MAVLink: vehicle i is system sysid_base + i"),
    Param("vehicle_interface", _D.vehicle_interface, "publish the ROS vehicle interface of every vehicle (off with "
          "mavlink; off alone: only the radio medium and /clock, radio positions from /uav{i}/odom)"),
    Param("pilot", _D.pilot, "fly the master from the mission's pilot once its fm_state is taking_off (off: it is "
          "flown from outside, e.g. RC override)"),
)


def sim_config(values: dict[str, Any]) -> SimConfig:
    """The SimConfig of the declared values of :data:`PARAMETERS` (``mission``: Mission JSON)."""
    kw = {p.name: values[p.name] for p in PARAMETERS if p.name != "mission"}
    kinds = {f.name: type(getattr(_D, f.name)) for f in fields(SimConfig) if f.name != "mission"}
    return SimConfig(mission=Mission.from_dict(json.loads(values["mission"])),
                     **{k: kinds[k](v) for k, v in kw.items()})


class SimNode(Node):
    def __init__(self, *, mission: Mission | None = None, node_name: str = "sim", interface_node=None,
                 **kwargs) -> None:
        """``interface_node(i)``: the node that holds vehicle i's endpoints (None or no callable: this
        one); a launcher can spread a large swarm's vehicle interfaces over several nodes and contexts."""
        super().__init__(node_name, **kwargs)
        self._iface = lambda i: (interface_node(i) if interface_node is not None else None) or self
        values = declare_parameters(self, PARAMETERS, {"mission": (mission or Mission()).to_json()})
        self.config = cfg = sim_config(values)
        self.mission = m = cfg.mission
        self.rtf = cfg.rtf
        self._wait_subs = cfg.wait_subscribers
        self._wait_timeout = cfg.wait_timeout_s
        self.max_time = cfg.max_time_s
        self.mavlink = cfg.mavlink
        self.vehicle_interface = cfg.vehicle_interface and not cfg.mavlink
        self.pilot_enabled = cfg.pilot
        self.world = World(m)
        w = self.world
        n = m.uavs
        self.n = n
        self.steps_per_tick = max(1, int(round(cfg.clock_period_s / m.dt_s)))
        self.tick_s = self.steps_per_tick * m.dt_s
        self._odom_every = 1.0 / (cfg.odom_rate_hz or m.record_rate_hz)
        self._fix_every = 1.0 / cfg.fix_rate_hz if cfg.fix_rate_hz > 0 else np.inf
        self._status_every = cfg.status_period_s
        self._next_odom = self._next_fix = self._next_status = 0.0
        self._last_status = np.full((3, n), -1, np.int64)  # (mode, armed, landed) last sent
        self._pending_takeoff: dict[int, float] = {}
        self.collisions = []
        self._services: list = []
        self.pilot_started_at: float | None = None
        self.pilot_ended_at: float | None = None
        self.finished = False
        self.started = False
        self._wall0: float | None = None
        self._sim_wall0 = 0.0
        self._tick_wall = 0.0   # wall time of the last tick (monotonic s)
        self._wall = time.monotonic
        # real vehicles elsewhere (SITL, hardware) live in continuous time: on a paced clock the
        # radio carries their frames between ticks, so a frame sent just after a tick is not held
        # for the next one (a whole tick of age added to every Coordinates otherwise)
        self.continuous_radio = not self.vehicle_interface and not self.mavlink and self.rtf > 0
        self.ticks = 0
        self._to_master = np.array([0])
        self.pilot_length_s = float(m.duration_s if m.duration_s is not None else self.world.pilot.duration_s)

        self._clock = self.create_publisher(Clock, topics.CLOCK, qos.CLOCK_QOS)
        self._origin = self.create_publisher(NavSatFix, topics.ORIGIN, qos.ORIGIN_QOS)
        lat, lon, alt = m.origin
        self._origin.publish(encode_navsatfix(0, "map", float(lat), float(lon), float(alt), status=0, service=1))
        self._odom, self._fix, self._status, self._rx = [], [], [], []
        # in-process recording hook: tap(topic, log_time_ns, cdr) is called with every odom / fix /
        # protocol_rx published and every protocol_tx / setpoint received, at the sim time it happens
        # (run_ros sets it to the recorder's write_tapped: no DDS hop and no subscription for the bag)
        self.tap = None
        self._odom_topics = [topics.uav_topic(i, topics.ODOM) for i in range(n)]
        self._fix_topics = [topics.uav_topic(i, topics.FIX) for i in range(n)]
        self._rx_topics = [topics.uav_topic(i, topics.PROTOCOL_RX) for i in range(n)]
        self._tx_topics = [topics.uav_topic(i, topics.PROTOCOL_TX) for i in range(n)]
        self._sp_topics = [topics.uav_topic(i, topics.SETPOINT) for i in range(n)]
        self.endpoints = None
        if self.mavlink:
            self.endpoints = MavlinkEndpoints(w, transport=cfg.mavlink_transport, host=cfg.mavlink_host,
                                              base_port=cfg.mavlink_base_port, port_step=cfg.mavlink_port_step,
                                              sysid_base=cfg.mavlink_sysid_base)
            self.get_logger().info("MAVLink vehicles on " + ", ".join(self.endpoints.url(k) for k in range(n)))
        for i in range(n):
            u = topics.ns(i)
            nd = self._iface(i)
            self._rx.append(nd.create_publisher(UInt8MultiArray, f"{u}/{topics.PROTOCOL_RX}", qos.PROTOCOL_QOS))
            nd.create_subscription(UInt8MultiArray, f"{u}/{topics.PROTOCOL_TX}",
                                   lambda d, i=i: self._on_tx(i, d), qos.PROTOCOL_QOS, raw=True)
            if not self.vehicle_interface:
                if not self.mavlink:  # vehicles elsewhere: the radio needs their positions
                    nd.create_subscription(Odometry, f"{u}/{topics.ODOM}", lambda d, i=i: self._on_odom(i, d),
                                           qos.STATE_QOS, raw=True)
                continue
            self._odom.append(nd.create_publisher(Odometry, f"{u}/{topics.ODOM}", qos.STATE_QOS))
            self._fix.append(nd.create_publisher(NavSatFix, f"{u}/{topics.FIX}", qos.STATE_QOS))
            self._status.append(nd.create_publisher(String, f"{u}/{topics.VEHICLE_STATUS}", qos.STATE_QOS))
            nd.create_subscription(MultiDOFJointTrajectory, f"{u}/{topics.SETPOINT}",
                                   lambda data, i=i: self._on_setpoint(i, data), qos.SETPOINT_QOS, raw=True)
            nd.create_subscription(Bool, f"{u}/{topics.CMD_ARM}", lambda msg, i=i: self._on_arm(i, msg),
                                   qos.COMMAND_QOS)
            nd.create_subscription(Float64, f"{u}/{topics.CMD_TAKEOFF}",
                                   lambda msg, i=i: self._on_takeoff(i, msg), qos.COMMAND_QOS)
            nd.create_subscription(Empty, f"{u}/{topics.CMD_LAND}", lambda _m, i=i: w.land(i), qos.COMMAND_QOS)
            nd.create_subscription(String, f"{u}/{topics.CMD_MODE}", lambda msg, i=i: self._on_mode(i, msg),
                                   qos.COMMAND_QOS)
            if n <= COMMAND_SERVICES_UP_TO:
                self._services += create_command_services(nd, i, self._commands(i))
        # /tf and /tf_static of every vehicle (DDS only where tf2_msgs is installed; the bag via tap)
        self._tf_pubs = tf.tf_publishers(self) if self.vehicle_interface else None
        self.create_subscription(String, topics.uav_topic(0, topics.FM_STATE), self._on_master_state, qos.FM_STATE_QOS)
        self.create_subscription(String, topics.uav_topic(0, topics.CMD_PARAMS), self._on_params, qos.COMMAND_QOS)
        # A zero-period wall timer in both modes: every message already queued is handled between two
        # calls.  (Finite-period timers next to many sim-time timers stalled the EventsExecutor here.)
        self._timer = self.create_timer(0.0, self._on_timer, clock=_wall_clock())
        self._publish_clock()

    # --- stepping ---------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return self.world.time

    def _ready_to_start(self) -> bool:
        if self._wall0 is None:  # the wait starts when the executor first runs this node (not at creation:
            self._wall0 = time.monotonic()  # creating the other nodes of a big swarm may take longer)
        if time.monotonic() - self._wall0 > self._wait_timeout:
            self.get_logger().warning("starting although not every node is up (wait_timeout_s)")
            return True
        if self._clock.get_subscription_count() < self._wait_subs:
            return False
        late = dict(self.mission.late_slaves)  # their nodes start after the flight has
        return all(self._iface(i).count_publishers(topics.uav_topic(i, topics.PROTOCOL_TX)) > 0
                   for i in range(self.n) if i not in late)

    def medium_time(self) -> float:
        """The radio's time now, s: the sim time, and on a :attr:`continuous_radio` the time between
        ticks too (the last tick plus the paced wall time since, never past the next tick)."""
        if not (self.continuous_radio and self.started):
            return self.world.time
        return self.world.time + min(max(self._wall() - self._tick_wall, 0.0) * self.rtf, self.tick_s)

    def _on_timer(self) -> None:
        if self.finished:
            return
        if not self.started:
            if not self._ready_to_start():
                time.sleep(0.001)
                if self._wall() - self._sim_wall0 > 0.2:
                    self._sim_wall0 = self._wall()
                    self._publish_clock()
                return
            self.started = True
            self._sim_wall0 = self._tick_wall = self._wall()
            if self.vehicle_interface:
                self._publish_status(force=True)
                self._publish_tf_static()
                self._publish_odom()
        if self.rtf <= 0:
            self.tick()
            return
        target = self.rtf * (self._wall() - self._sim_wall0)
        if self.world.time + self.tick_s > target + 1e-9:
            if self.continuous_radio:
                self._deliver(self.medium_time())
            time.sleep(min(0.001, (self.world.time + self.tick_s - target) / self.rtf))  # paced: yield the CPU
            return
        for _ in range(5):
            if self.world.time + self.tick_s > target + 1e-9 or self.finished:
                break
            self.tick()

    def tick(self) -> None:
        """Advance one tick (``steps_per_tick`` world steps) and publish what is due."""
        w = self.world
        m = self.mission
        for _ in range(self.steps_per_tick):
            for i in list(self._pending_takeoff):
                if w.model.armed[i]:
                    w.takeoff(i, self._pending_takeoff.pop(i))
            new = w.step()
            if self.endpoints is not None:
                self.endpoints.poll()
            if new:
                self.collisions.extend(new)
                if m.stop_on_collision:
                    self.finished = True
            self._deliver(w.time)
            if self.pilot_started_at is not None and self.pilot_ended_at is None:
                if w.time + 1e-9 >= m.pilot_end_s(self.pilot_started_at, self.world.pilot.duration_s):
                    self.pilot_ended_at = w.time
                    w.land(0)  # the pilot lands the master: its LAND mode tells the master node
                    self.get_logger().info(f"pilot trace ended at {w.time:.1f} s: master lands")
        self.ticks += 1
        self._tick_wall = self._wall()
        t = w.time
        self._publish_clock()
        if not self.vehicle_interface:
            if self.max_time and t >= self.max_time:
                self.finished = True
            return
        if t + 1e-9 >= self._next_odom:
            self._next_odom = max(self._next_odom + self._odom_every, t - 0.5 * self._odom_every)
            self._publish_odom()
        if t + 1e-9 >= self._next_fix:
            self._next_fix = t + self._fix_every
            self._publish_fix()
        self._publish_status(force=t + 1e-9 >= self._next_status)
        if self.max_time and t >= self.max_time:
            self.finished = True

    def _deliver(self, now: float) -> None:
        """Publish every frame the radio has due by ``now`` (s) on its receiver's ``protocol_rx``."""
        tap = self.tap
        for rx, _tx, frame in self.world.deliveries(now):
            data = encode_uint8_multiarray(frame)
            self._rx[rx].publish(data)
            if tap is not None:
                tap(self._rx_topics[rx], int(round(now * 1e9)), data)

    def close(self) -> None:
        """Close the MAVLink endpoints (if any)."""
        if self.endpoints is not None:
            self.endpoints.close()
            self.endpoints = None

    # --- publishing -------------------------------------------------------------------------
    def _publish_clock(self) -> None:
        self._clock.publish(encode_clock(int(round(self.world.time * 1e9))))

    def _publish_odom(self) -> None:
        mdl = self.world.model
        pos, heading = mdl.measured_pos(), self.world.heading()
        rows = odometry_cdr_batch(self.world.time, np.arange(self.n), pos, mdl.vel, heading, mdl.yaw_rate)
        for pub, data in zip(self._odom, rows):
            pub.publish(data)
        tn = int(round(self.world.time * 1e9))
        tf_data = tf.vehicle_tf(tn, range(self.n), pos, heading)
        if self._tf_pubs is not None:
            self._tf_pubs[0].publish(tf_data)
        if self.tap is not None:
            tap = self.tap
            for topic, data in zip(self._odom_topics, rows):
                tap(topic, tn, data)
            tap(topics.TF, tn, tf_data)

    def _publish_tf_static(self) -> None:
        tn = int(round(self.world.time * 1e9))
        data = tf.static_tf(range(self.n), tn)
        if self._tf_pubs is not None:
            self._tf_pubs[1].publish(data)
        if self.tap is not None:
            self.tap(topics.TF_STATIC, tn, data)

    def _publish_fix(self) -> None:
        lat, lon, alt = self.world.frame.enu_to_wgs84(self.world.model.measured_pos())
        tn = int(round(self.world.time * 1e9))
        tap = self.tap
        for i, pub in enumerate(self._fix):
            data = encode_navsatfix(tn, f"uav{i}/gps", float(lat[i]), float(lon[i]), float(alt[i]))
            pub.publish(data)
            if tap is not None:
                tap(self._fix_topics[i], tn, data)

    def _publish_status(self, force: bool = False) -> None:
        mdl = self.world.model
        if force:
            self._next_status = self.world.time + self._status_every
        # the JSON only changes with (mode, armed, landed): compare those, build text for the changed
        cur = np.stack([np.asarray(mdl.mode, np.int64), np.asarray(mdl.armed, np.int64),
                        np.asarray(mdl.landed, np.int64)])
        which = range(self.n) if force else np.flatnonzero((cur != self._last_status).any(axis=0)).tolist()
        self._last_status = cur
        if not len(which):
            return
        modes, armed, landed = mdl.mode.tolist(), mdl.armed.tolist(), mdl.landed.tolist()
        for i in which:
            text = json.dumps({"mode": MODE_NAMES.get(modes[i], str(modes[i])), "armed": armed[i],
                               "landed": landed[i], "link_ok": True}, separators=(",", ":"))
            self._status[i].publish(encode_string(text))

    # --- commands ---------------------------------------------------------------------------
    def _on_tx(self, sender: int, data: bytes) -> None:
        now = self.medium_time()
        if self.tap is not None:
            self.tap(self._tx_topics[sender], int(round(now * 1e9)), data)
        try:
            frame = carrier_payload(data)
        except Exception:  # not even a carrier: nothing to put on the air
            return
        # the master broadcasts; a slave's uplink is addressed to the master, but its Status is for
        # everyone (as the batch engine does)
        everyone = sender == 0 or frame_type(frame) is MsgType.STATUS
        self.world.transmit(sender, frame, None if everyone else self._to_master, now=now)

    def _on_setpoint(self, i: int, data: bytes) -> None:
        if self.tap is not None:
            self.tap(self._sp_topics[i], int(round(self.world.time * 1e9)), data)
        try:
            sp = parse_setpoint_cdr(data)
        except ValueError as exc:
            self.get_logger().warning(f"uav{i}: bad setpoint ignored: {exc}")
            return
        mdl = self.world.model
        if mdl.mode[i] == Mode.BRAKE and mdl.armed[i]:
            mdl.set_mode(i, Mode.GUIDED)  # a new target after a hold resumes GUIDED, as the MAVLink bridge does
        self.world.goto(i, sp)

    def _on_arm(self, i: int, msg) -> None:
        if msg.data:
            self.world.arm(i)
        else:
            self.world.model.disarm(i)

    def _on_takeoff(self, i: int, msg) -> None:
        if self.world.model.armed[i]:
            self.world.takeoff(i, float(msg.data))
        else:  # arm and takeoff travel on different topics: take off once armed
            self._pending_takeoff[i] = float(msg.data)

    def _on_params(self, msg) -> None:
        """The master's autopilot parameters (the governor's LOITER bounds), as PARAM_SET."""
        try:
            params = {str(k): float(v) for k, v in json.loads(msg.data).items()}
        except (ValueError, TypeError, AttributeError):
            self.get_logger().warning(f"uav0: cmd/params is not a JSON object of numbers: {msg.data[:80]!r}")
            return
        self.world.limit_pilot(0, params)

    def _on_mode(self, i: int, msg) -> None:
        refused = self._set_mode(i, msg.data)
        if refused:
            self.get_logger().warning(f"uav{i}: {refused}")

    def _set_mode(self, i: int, text: str) -> str | None:
        name = text.strip().upper()
        w = self.world
        if name == "BRAKE":
            w.hold(i)
        elif name == "RTL":
            w.rtl(i)
        elif name == "LAND":
            w.land(i)
        elif name in Mode.__members__:
            w.model.set_mode(i, Mode[name])
        else:
            return f"unknown mode {text!r}"
        return None

    def _commands(self, i: int) -> VehicleCommands:
        """Vehicle i's command services (followme_msgs_py.command_services)."""
        w = self.world

        def arm(on: bool) -> str | None:
            if not on:
                w.model.disarm(i)
                return None
            w.arm(i)
            return None if w.model.armed[i] else "the vehicle refused to arm"

        def takeoff() -> str | None:
            if not w.model.armed[i]:
                return "not armed: call arm first"
            w.takeoff(i, float(self.mission.altitude_m))
            return None

        def land() -> str | None:
            w.land(i)
            return None

        return VehicleCommands(arm=arm, takeoff=takeoff, land=land, mode=lambda name: self._set_mode(i, name))

    def _on_odom(self, i: int, data: bytes) -> None:
        try:
            odom = parse_odometry_cdr(data)
        except (ValueError, IndexError):  # malformed (e.g. truncated) CDR: ignored
            return
        self.world.model.pos[i] = odom.position

    def _on_master_state(self, msg) -> None:
        if not self.pilot_enabled:
            return
        if msg.data == "taking_off" and self.pilot_started_at is None:
            self.pilot_started_at = self.world.time
            self.world.start_pilot()
            self.get_logger().info(f"pilot starts at {self.world.time:.1f} s")


def _wall_clock() -> RclpyClock:
    return RclpyClock(clock_type=ClockType.STEADY_TIME)


def cli_overrides(argv: list[str]) -> tuple[dict, list[str]]:
    """``followme_sim sim`` options before ``--ros-args`` → (parameter values, the other args).

    ``--mavlink`` serves the vehicles over MAVLink (parameter ``mavlink``); ``--mavlink-base-port``,
    ``--mavlink-transport`` and ``--no-pilot`` set ``mavlink_base_port``, ``mavlink_transport`` and
    ``pilot:=false``.
    """
    cut = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    p = argparse.ArgumentParser(prog="followme_sim sim", add_help=True)
    p.add_argument("--mavlink", action="store_true", help="serve every vehicle as a MAVLink 2 endpoint")
    p.add_argument("--mavlink-base-port", type=int, default=None, help="vehicle i on port BASE + 10 i (default 5760)")
    p.add_argument("--mavlink-transport", choices=("tcp", "udp"), default=None)
    p.add_argument("--no-pilot", action="store_true", help="do not fly the master (it is flown over MAVLink)")
    args, rest = p.parse_known_args(argv[1:cut])
    values: dict = {}
    if args.mavlink:
        values["mavlink"] = True
    if args.mavlink_base_port is not None:
        values["mavlink_base_port"] = args.mavlink_base_port
    if args.mavlink_transport is not None:
        values["mavlink_transport"] = args.mavlink_transport
    if args.no_pilot:
        values["pilot"] = False
    return values, argv[:1] + rest + argv[cut:]


def main(argv=None) -> int:
    values, args = cli_overrides(list(sys.argv if argv is None else argv))
    extra = overrides(values)
    return node_main(lambda **kw: SimNode(**kw, parameter_overrides=extra), args)


if __name__ == "__main__":
    raise SystemExit(main())
